//! Every question type's ground truth on a hand-built layout, against hand computations and
//! an independent re-computation of every generated question.

use std::collections::BTreeMap;

use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent};
use sm_scene::questions::{generate_questions_with, QuestionOptions, QUESTION_TYPES};
use sm_scene::Question;

/// (label, centre, size, first_seen); all boxes axis-aligned so distances are easy by hand.
const OBJECTS: [(&str, [f64; 3], [f64; 3], u64); 8] = [
    ("sofa", [0.0, 0.0, 0.4], [2.0, 1.0, 0.8], 0),
    ("tv", [0.0, 3.0, 1.0], [1.0, 0.1, 0.6], 10),
    ("table", [3.0, 2.0, 0.35], [1.0, 1.0, 0.7], 20),
    ("bed", [-3.0, 2.0, 0.3], [2.0, 1.6, 0.6], 30),
    ("fireplace", [0.0, -2.2, 0.6], [1.5, 0.5, 1.2], 40),
    ("washer", [2.5, -1.5, 0.45], [0.6, 0.6, 0.9], 50),
    ("chair", [1.6, 0.0, 0.45], [0.5, 0.5, 0.9], 5),
    ("chair", [-1.6, -1.2, 0.45], [0.5, 0.5, 0.9], 60),
];

fn layout() -> Memory {
    let mut m = Memory::new("test");
    for (i, (label, c, s, seen)) in OBJECTS.iter().enumerate() {
        m.objects.push(MemoryObject {
            id: i as u32 + 1,
            label: label.to_string(),
            colour: [0, 0, 0],
            bbox: OrientedBox {
                centre: *c,
                size: *s,
                yaw: 0.0,
            },
            point_count: 0,
            frames_seen: vec![*seen],
            first_seen_frame: Some(*seen),
        });
    }
    m.room = Some(RoomExtent {
        min: [-4.5, -3.0, 0.0],
        max: [4.5, 3.5, 2.6],
        floor_area_m2: Some(48.0),
    });
    m
}

fn questions() -> Vec<Question> {
    generate_questions_with(
        &layout(),
        "hand",
        11,
        &QuestionOptions {
            max_per_type: usize::MAX,
        },
    )
}

fn of_type<'a>(qs: &'a [Question], t: &str) -> Vec<&'a Question> {
    qs.iter().filter(|q| q.question_type == t).collect()
}

/// The option text the ground-truth letter points at.
fn answer_text(q: &Question) -> String {
    let options = q.options.as_ref().expect("multiple choice");
    let prefix = format!("{}. ", q.ground_truth);
    options
        .iter()
        .find_map(|o| o.strip_prefix(&prefix))
        .expect("letter among the options")
        .to_string()
}

fn between<'a>(text: &'a str, start: &str, end: &str) -> &'a str {
    let s = text.find(start).expect("start marker") + start.len();
    let e = text[s..].find(end).expect("end marker") + s;
    &text[s..e]
}

/// Closest-point distance of two axis-aligned boxes.
fn aabb_distance(a: &(&str, [f64; 3], [f64; 3], u64), b: &(&str, [f64; 3], [f64; 3], u64)) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let gap = ((a.1[k] - b.1[k]).abs() - (a.2[k] + b.2[k]) / 2.0).max(0.0);
        s += gap * gap;
    }
    f64::sqrt(s)
}

fn objects_named(name: &str) -> Vec<&'static (&'static str, [f64; 3], [f64; 3], u64)> {
    OBJECTS.iter().filter(|o| o.0 == name).collect()
}

fn unique(name: &str) -> &'static (&'static str, [f64; 3], [f64; 3], u64) {
    let v = objects_named(name);
    assert_eq!(v.len(), 1, "{name} must be unique");
    v[0]
}

/// Signed angle (degrees, counter-clockwise = left) of `q` for a viewer at `p` facing `o`.
fn angle(p: [f64; 3], o: [f64; 3], q: [f64; 3]) -> f64 {
    let f = [o[0] - p[0], o[1] - p[1]];
    let d = [q[0] - p[0], q[1] - p[1]];
    let cross = f[0] * d[1] - f[1] * d[0];
    let dot = f[0] * d[0] + f[1] * d[1];
    cross.atan2(dot).to_degrees()
}

#[test]
fn every_type_is_generated() {
    let qs = questions();
    for t in QUESTION_TYPES {
        assert!(!of_type(&qs, t).is_empty(), "no {t} question");
    }
    // Ids are unique.
    let mut ids: Vec<&str> = qs.iter().map(|q| q.id.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), qs.len());
}

#[test]
fn counting_size_and_room_match_hand_values() {
    let qs = questions();
    let counting = of_type(&qs, "object_counting");
    // Only chairs have several instances.
    assert_eq!(counting.len(), 1);
    assert_eq!(counting[0].question, "How many chair(s) are in this room?");
    assert_eq!(counting[0].ground_truth, "2");
    assert!(counting[0].options.is_none());

    let sizes: BTreeMap<String, String> = of_type(&qs, "object_size_estimation")
        .iter()
        .map(|q| {
            (
                between(&q.question, "height) of the ", ", measured").to_string(),
                q.ground_truth.clone(),
            )
        })
        .collect();
    let expected: BTreeMap<String, String> = [
        ("bed", "200"),
        ("fireplace", "150"),
        ("sofa", "200"),
        ("table", "100"),
        ("tv", "100"),
        ("washer", "90"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    assert_eq!(sizes, expected, "chair is not unique and must be skipped");

    let room = of_type(&qs, "room_size_estimation");
    assert_eq!(room.len(), 1);
    assert_eq!(room[0].ground_truth, "48.00");
    assert_eq!(
        room[0].question,
        "What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space."
    );
}

#[test]
fn abs_distance_matches_closest_points() {
    let qs = questions();
    let abs = of_type(&qs, "object_abs_distance");
    let mut seen_sofa_tv = false;
    for q in &abs {
        let a = between(&q.question, "between the ", " and the ");
        let b = between(&q.question, " and the ", " (in meters)");
        let d = aabb_distance(unique(a), unique(b));
        assert_eq!(q.ground_truth, format!("{d:.2}"), "{}", q.question);
        if (a, b) == ("sofa", "tv") || (a, b) == ("tv", "sofa") {
            // y gap 2.95 - 0.5, x and z ranges overlap.
            assert_eq!(q.ground_truth, "2.45");
            seen_sofa_tv = true;
        }
        assert!(q.question.starts_with("Measuring from the closest point of each object, what is the direct distance between the "));
    }
    assert!(seen_sofa_tv);
}

#[test]
fn rel_distance_answers_the_closest_category() {
    let qs = questions();
    let rel = of_type(&qs, "object_rel_distance");
    assert!(!rel.is_empty());
    for q in &rel {
        let target = unique(between(&q.question, "is the closest to the ", "?"));
        let choices: Vec<&str> = between(&q.question, "which of these objects (", ")")
            .split(", ")
            .collect();
        assert_eq!(choices.len(), 4);
        let dist = |name: &str| {
            objects_named(name)
                .iter()
                .map(|o| aabb_distance(target, o))
                .fold(f64::INFINITY, f64::min)
        };
        let best = choices
            .iter()
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            .unwrap();
        assert_eq!(answer_text(q), *best, "{}", q.question);
        // Options follow the order in which the question lists the choices.
        let opts = q.options.as_ref().unwrap();
        let lettered: Vec<String> = choices
            .iter()
            .zip(["A", "B", "C", "D"])
            .map(|(c, l)| format!("{l}. {c}"))
            .collect();
        assert_eq!(opts, &lettered);
    }
    // Chair (0.35 m from the sofa) wins whenever it is offered for the sofa.
    let sofa_chair: Vec<_> = rel
        .iter()
        .filter(|q| q.question.ends_with("closest to the sofa?") && q.question.contains("chair"))
        .collect();
    for q in sofa_chair {
        assert_eq!(answer_text(q), "chair");
    }
}

#[test]
fn rel_direction_levels_follow_vsibench_conventions() {
    let qs = questions();
    let parse = |q: &Question| {
        let p = between(&q.question, "standing by the ", " and facing");
        let o = between(&q.question, "facing the ", ", is the ");
        let rest = &q.question[q.question.find(", is the ").unwrap() + 9..];
        let qn = &rest[..rest.find(" to ").unwrap()];
        (
            unique(p).1,
            unique(o).1,
            unique(qn).1,
            (p.to_string(), o.to_string(), qn.to_string()),
        )
    };
    let mut fixed = 0;
    for q in of_type(&qs, "object_rel_direction_easy") {
        let (p, o, qq, names) = parse(q);
        let a = angle(p, o, qq);
        let want = if a > 0.0 { "left" } else { "right" };
        assert_eq!(answer_text(q), want, "{}", q.question);
        assert_eq!(q.options.as_ref().unwrap().len(), 2);
        if names == ("sofa".into(), "tv".into(), "table".into()) {
            assert_eq!(answer_text(q), "right");
            fixed += 1;
        }
    }
    for q in of_type(&qs, "object_rel_direction_medium") {
        let (p, o, qq, names) = parse(q);
        let a = angle(p, o, qq);
        let want = if a.abs() >= 135.0 {
            "back"
        } else if a > 0.0 {
            "left"
        } else {
            "right"
        };
        assert_eq!(answer_text(q), want, "{}", q.question);
        assert_eq!(q.options.as_ref().unwrap().len(), 3);
        if names == ("sofa".into(), "fireplace".into(), "tv".into()) {
            assert_eq!(answer_text(q), "back");
            fixed += 1;
        }
    }
    for q in of_type(&qs, "object_rel_direction_hard") {
        let (p, o, qq, names) = parse(q);
        let a = angle(p, o, qq);
        let front = a.abs() < 90.0;
        let want = match (front, a > 0.0) {
            (true, true) => "front-left",
            (true, false) => "front-right",
            (false, true) => "back-left",
            (false, false) => "back-right",
        };
        assert_eq!(answer_text(q), want, "{}", q.question);
        assert_eq!(q.options.as_ref().unwrap().len(), 4);
        if names == ("sofa".into(), "tv".into(), "washer".into()) {
            assert_eq!(answer_text(q), "back-right");
            fixed += 1;
        }
    }
    assert_eq!(fixed, 3, "the hand-checked triples must be generated");
    // (VSI-Bench asks 3 of the 6 orders of a triple: (P,O,Q), (P,Q,O), (O,P,Q).) tv and
    // fireplace are 4.9 m apart, tv and washer 4.49 m: inside VSI-Bench's 5 m.
}

#[test]
fn appearance_order_follows_first_sightings() {
    let qs = questions();
    let first = |name: &str| objects_named(name).iter().map(|o| o.3).min().unwrap();
    let app = of_type(&qs, "obj_appearance_order");
    assert!(!app.is_empty());
    for q in app {
        let listed: Vec<&str> = between(&q.question, "in the video: ", "?")
            .split(", ")
            .collect();
        assert_eq!(listed.len(), 4);
        let mut sorted = listed.clone();
        sorted.sort_by_key(|n| first(n));
        assert_eq!(answer_text(q), sorted.join(", "), "{}", q.question);
        // Chair first appears at frame 5 (its first instance), not 60.
        if listed.contains(&"chair") && listed.contains(&"tv") {
            let s = answer_text(q);
            assert!(s.find("chair").unwrap() < s.find("tv").unwrap());
        }
    }
}

#[test]
fn route_turns_follow_the_heading() {
    let qs = questions();
    let routes = of_type(&qs, "route_planning");
    assert!(!routes.is_empty());
    for q in routes {
        let start = between(&q.question, "beginning at the ", " facing");
        let mut names = vec![start.to_string()];
        for part in q.question.split("Go forward until the ").skip(1) {
            let end = part.find([' ', '.']).unwrap_or(part.len());
            names.push(part[..end].to_string());
        }
        assert_eq!(between(&q.question, " facing the ", ". You want"), names[1]);
        let pos: Vec<[f64; 3]> = names.iter().map(|n| unique(n).1).collect();
        let mut turns = Vec::new();
        for k in 1..pos.len() - 1 {
            // At waypoint k, heading = pos[k] - pos[k-1]; turn towards pos[k+1].
            let ahead = [
                2.0 * pos[k][0] - pos[k - 1][0],
                2.0 * pos[k][1] - pos[k - 1][1],
                0.0,
            ];
            let a = angle(pos[k], ahead, pos[k + 1]);
            turns.push(if a.abs() >= 135.0 {
                "Turn Back"
            } else if a > 0.0 {
                "Turn Left"
            } else {
                "Turn Right"
            });
        }
        assert_eq!(answer_text(q), turns.join(", "), "{}", q.question);
        assert!(q
            .question
            .ends_with("You have reached the final destination."));
    }
}
