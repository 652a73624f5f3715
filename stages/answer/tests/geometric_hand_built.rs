//! The geometric answerer on a hand-built memory whose answers were worked out by hand
//! (the numbers in the comments).

use sm_answer::{Answerer, Ask, GeometricAnswerer, Parsed};
use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent};

fn obj(id: u32, label: &str, centre: [f64; 3], size: [f64; 3], first: u64) -> MemoryObject {
    MemoryObject {
        id,
        label: label.into(),
        colour: sm_memory::colour::palette(16)[id as usize],
        bbox: OrientedBox {
            centre,
            size,
            yaw: 0.0,
        },
        point_count: 100,
        frames_seen: vec![first, first + 3],
        first_seen_frame: Some(first),
    }
}

/// Axis-aligned layout (x right, y up, z up):
/// bed x∈[-1,1] y∈[-0.8,0.8] z∈[0,0.6]; sofa x∈[4.55,5.45] y∈[-1,1] z∈[0,0.8];
/// tv x∈[4.95,5.05] y∈[3.5,4.5] z∈[0.9,1.5]; chairs at (0,4) and (1,4), 0.5 m square;
/// table x∈[1.9,3.1] y∈[1.6,2.4] z∈[0,0.75]; toilet at (-2,-0.5).
fn memory() -> Memory {
    let mut m = Memory::new("ground_truth");
    m.objects = vec![
        obj(0, "bed", [0.0, 0.0, 0.3], [2.0, 1.6, 0.6], 10),
        obj(1, "sofa", [5.0, 0.0, 0.4], [0.9, 2.0, 0.8], 40),
        obj(2, "tv", [5.0, 4.0, 1.2], [0.1, 1.0, 0.6], 25),
        obj(3, "chair", [0.0, 4.0, 0.45], [0.5, 0.5, 0.9], 60),
        obj(4, "chair", [1.0, 4.0, 0.45], [0.5, 0.5, 0.9], 5),
        obj(5, "table", [2.5, 2.0, 0.375], [1.2, 0.8, 0.75], 80),
        obj(6, "toilet", [-2.0, -0.5, 0.4], [0.4, 0.6, 0.8], 100),
    ];
    m.room = Some(RoomExtent {
        min: [-3.0, -2.0, 0.0],
        max: [7.0, 5.0, 2.5],
        floor_area_m2: Some(30.0),
    });
    m
}

fn ask(q: &str, options: &[&str]) -> Parsed {
    let out = GeometricAnswerer.answer(&memory(), &Ask::new(q, options));
    assert_eq!(out.backend, "answer.geometric");
    assert!(out.ms >= 0.0);
    out.parsed
}

fn num(q: &str) -> f64 {
    match ask(q, &[]) {
        Parsed::Number(v) => v,
        other => panic!("{q}: {other:?}"),
    }
}

const LR: [&str; 2] = ["A. left", "B. right"];
const LRB: [&str; 3] = ["A. left", "B. right", "C. back"];
const QUAD: [&str; 4] = [
    "A. front-left",
    "B. front-right",
    "C. back-left",
    "D. back-right",
];

fn dir(p: &str, o: &str, q: &str, level: &str) -> String {
    let tail = match level {
        "easy" => format!("to the left or the right of the {o}?"),
        "medium" => "to my left, right, or back? An object is to my back if I would have to turn at least 135 degrees in order to face it.".to_string(),
        _ => "to my front-left, front-right, back-left, or back-right? The directions refer to the quadrants of a Cartesian plane (if I am standing at the origin and facing along the positive y-axis).".to_string(),
    };
    format!("If I am standing by the {p} and facing the {o}, is the {q} {tail}")
}

#[test]
fn numeric_questions() {
    assert_eq!(num("How many chair(s) are in this room?"), 2.0);
    assert_eq!(num("How many tv(s) are in this room?"), 1.0);
    let size = num("What is the length of the longest dimension (length, width, or height) of the bed, measured in centimeters?");
    assert!((size - 200.0).abs() < 1e-9);
    let room = num("What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space.");
    assert_eq!(room, 30.0);
    // Bed to sofa: x gap 4.55 - 1 = 3.55.
    let d = num("Measuring from the closest point of each object, what is the direct distance between the bed and the sofa (in meters)?");
    assert!((d - 3.55).abs() < 1e-9, "{d}");
    // Sofa to tv: y gap 2.5, z gap 0.1 → sqrt(6.26).
    let d = num("Measuring from the closest point of each object, what is the direct distance between the sofa and the tv (in meters)?");
    assert!((d - 6.26f64.sqrt()).abs() < 1e-9, "{d}");
}

#[test]
fn relative_distance_takes_the_closest_instance() {
    // table–bed 1.204, table–sofa 1.569, table–tv 2.158, table–chair (nearer chair) 1.498.
    let q = "Measuring from the closest point of each object, which of these objects (sofa, tv, bed, chair) is the closest to the table?";
    assert_eq!(
        ask(q, &["A. sofa", "B. tv", "C. bed", "D. chair"]),
        Parsed::Letter('C')
    );
}

#[test]
fn directions_easy() {
    // Bed (0,0) facing sofa (+x): tv (5,4) at +38.7° → left.
    assert_eq!(
        ask(&dir("bed", "sofa", "tv", "easy"), &LR),
        Parsed::Letter('A')
    );
    // Table (2.5,2) facing sofa: bed at -102.7° → right.
    assert_eq!(
        ask(&dir("table", "sofa", "bed", "easy"), &LR),
        Parsed::Letter('B')
    );
}

#[test]
fn directions_medium() {
    // Bed facing table (38.7°): toilet (-2,-0.5) at +155.4° → back (≥ 135°).
    assert_eq!(
        ask(&dir("bed", "table", "toilet", "medium"), &LRB),
        Parsed::Letter('C')
    );
    // Table facing sofa: bed at -102.7° → right (< 135°).
    assert_eq!(
        ask(&dir("table", "sofa", "bed", "medium"), &LRB),
        Parsed::Letter('B')
    );
    // Sofa facing tv (+y): table (2.5,2) at +51.3° → left.
    assert_eq!(
        ask(&dir("sofa", "tv", "table", "medium"), &LRB),
        Parsed::Letter('A')
    );
}

#[test]
fn directions_hard() {
    assert_eq!(
        ask(&dir("bed", "sofa", "table", "hard"), &QUAD),
        Parsed::Letter('A')
    );
    assert_eq!(
        ask(&dir("sofa", "bed", "table", "hard"), &QUAD),
        Parsed::Letter('B')
    );
    assert_eq!(
        ask(&dir("bed", "table", "toilet", "hard"), &QUAD),
        Parsed::Letter('C')
    );
    assert_eq!(
        ask(&dir("table", "sofa", "bed", "hard"), &QUAD),
        Parsed::Letter('D')
    );
}

#[test]
fn appearance_order_uses_first_seen_frames() {
    // chair 5 (the second chair), bed 10, tv 25, table 80.
    let q = "What will be the first-time appearance order of the following categories in the video: bed, tv, chair, table?";
    let o = [
        "A. bed, tv, chair, table",
        "B. chair, bed, tv, table",
        "C. tv, chair, bed, table",
        "D. chair, tv, bed, table",
    ];
    assert_eq!(ask(q, &o), Parsed::Letter('B'));
}

#[test]
fn appearance_order_takes_the_nearest_option_when_none_is_exact() {
    // chair 5, bed 10, tv 25, sofa 40: no option has that order. B swaps bed and chair
    // (5 frames apart), C swaps tv and sofa (15 apart), D swaps chair and sofa (35 apart,
    // and everything between): B is nearest.
    let q = "What will be the first-time appearance order of the following categories in the video: bed, tv, chair, sofa?";
    let o = [
        "A. sofa, tv, bed, chair",
        "B. bed, chair, tv, sofa",
        "C. chair, bed, sofa, tv",
        "D. sofa, bed, tv, chair",
    ];
    assert_eq!(ask(q, &o), Parsed::Letter('B'));
}

#[test]
fn a_fragment_with_more_points_but_fewer_views_does_not_stand_for_its_category() {
    let q = "What is the length of the longest dimension (length, width, or height) of the bed, measured in centimeters?";
    let mut m = memory();
    let mut fragment = obj(7, "bed", [0.9, 0.7, 0.3], [0.3, 0.15, 0.3], 12);
    fragment.point_count = 5000;
    m.objects.push(fragment);
    m.objects[0].frames_seen = vec![10, 11, 14, 20, 31];
    let out = GeometricAnswerer.answer(&m, &Ask::new(q, &[]));
    assert_eq!(out.parsed, Parsed::Number(200.0));
    // With the views even, the points decide.
    m.objects[0].frames_seen = vec![10, 13];
    let out = GeometricAnswerer.answer(&m, &Ask::new(q, &[]));
    assert_eq!(out.parsed, Parsed::Number(30.0));
}

#[test]
fn route_planning_turns() {
    // tv (5,4) facing sofa (5,0): heading -y. At the sofa, the bed (0,0) is at -90° → turn
    // right; heading -x. At the bed, the table (2.5,2) is at -141.3° → turn back.
    let q = "You are a robot beginning at the tv facing the sofa. You want to navigate to the table. You will perform the following actions (Note: for each [please fill in], choose either 'turn back,' 'turn left,' or 'turn right.'): 1. Go forward until the sofa. 2. [please fill in] 3. Go forward until the bed. 4. [please fill in] 5. Go forward until the table. You have reached the final destination.";
    let o = [
        "A. Turn Left, Turn Back",
        "B. Turn Right, Turn Back",
        "C. Turn Right, Turn Left",
        "D. Turn Back, Turn Right",
    ];
    assert_eq!(ask(q, &o), Parsed::Letter('B'));
}

#[test]
fn failures_are_explicit_unknowns() {
    let out = GeometricAnswerer.answer(
        &memory(),
        &Ask::new("What is the length of the longest dimension (length, width, or height) of the lamp, measured in centimeters?", &[]),
    );
    assert_eq!(out.parsed, Parsed::Unknown);
    assert!(out.error.as_deref().unwrap_or("").contains("lamp"));
    assert!(out.raw.starts_with("unknown"));
    let out = GeometricAnswerer.answer(&memory(), &Ask::new("Why is the sky blue?", &[]));
    assert_eq!(out.parsed, Parsed::Unknown);
    assert!(out.error.is_some());
    // No first-seen frames: appearance order cannot be answered.
    let mut m = memory();
    for o in &mut m.objects {
        o.first_seen_frame = None;
    }
    let out = GeometricAnswerer.answer(
        &m,
        &Ask::new(
            "What will be the first-time appearance order of the following categories in the video: bed, tv, chair, table?",
            &["A. bed, tv, chair, table"],
        ),
    );
    assert_eq!(out.parsed, Parsed::Unknown);
    let j = out.to_json();
    assert!(j["answer"].is_null());
}
