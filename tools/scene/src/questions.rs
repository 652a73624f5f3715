//! VSI-Bench questions with ground truth computed from a memory.
//!
//! Templates are VSI-Bench's exact wording (data/PROVENANCE.md). Geometry and relation
//! conventions come from sm-memory (`geometry::box_distance`, `relations::*`,
//! `geometry::floor_area_m2`) so that the generator and every answerer agree. Ambiguous
//! questions are skipped as VSI-Bench's generators do: categories with several instances
//! where the template needs a unique one, near-ties in distance, relations within 10° of a
//! decision boundary or whose answer changes for more than one footprint corner of the
//! queried object, and appearance orders whose first appearances are too close in time.
//! When the memory records when objects were seen (a rendered scene), only objects that the
//! video shows are asked about.

use std::collections::BTreeMap;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_memory::geometry::{box_distance, floor_area_m2, P2};
use sm_memory::labels::normalise;
use sm_memory::relations::{self, Judged, RouteStep};
use sm_memory::{Memory, MemoryObject};

use crate::format::Question;

/// The ten VSI-Bench question types.
pub const QUESTION_TYPES: [&str; 10] = [
    "object_counting",
    "object_size_estimation",
    "room_size_estimation",
    "object_abs_distance",
    "object_rel_distance",
    "object_rel_direction_easy",
    "object_rel_direction_medium",
    "object_rel_direction_hard",
    "obj_appearance_order",
    "route_planning",
];

/// Numeric-answer types (scored by Mean Relative Accuracy); the rest are multiple choice.
pub const NUMERIC_TYPES: [&str; 4] = [
    "object_counting",
    "object_size_estimation",
    "room_size_estimation",
    "object_abs_distance",
];

/// Skip relations closer than this to a decision boundary (VSI-Bench's 10°).
pub const ANGLE_MARGIN_DEG: f64 = 10.0;
/// VSI-Bench's direction questions need the three objects 0.3–5 m apart.
pub const DIRECTION_MIN_DIST: f64 = 0.3;
pub const DIRECTION_MAX_DIST: f64 = 5.0;
/// Closest-object answers must beat the runner-up by this much (metres and fraction).
pub const REL_DISTANCE_GAP_M: f64 = 0.15;
pub const REL_DISTANCE_GAP_FRACTION: f64 = 0.1;
/// Absolute distances below this are near-contacts whose relative error is ill-defined.
pub const ABS_DISTANCE_MIN_M: f64 = 0.2;
/// First appearances of an appearance-order question must be this many frames apart.
pub const APPEARANCE_MIN_GAP: u64 = 2;

/// Generator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuestionOptions {
    /// Most questions per type (sampled), so one large scene does not dominate.
    pub max_per_type: usize,
}

impl Default for QuestionOptions {
    fn default() -> Self {
        QuestionOptions { max_per_type: 8 }
    }
}

const LETTERS: [&str; 4] = ["A", "B", "C", "D"];

struct Category<'a> {
    name: String,
    objects: Vec<&'a MemoryObject>,
}

impl Category<'_> {
    fn unique(&self) -> Option<&MemoryObject> {
        (self.objects.len() == 1).then(|| self.objects[0])
    }

    fn first_seen(&self) -> Option<u64> {
        self.objects.iter().filter_map(|o| o.first_seen_frame).min()
    }
}

struct Gen<'a> {
    scene: &'a str,
    rng: ChaCha8Rng,
    out: Vec<Question>,
    counter: BTreeMap<&'static str, usize>,
    max: usize,
}

impl Gen<'_> {
    fn push(
        &mut self,
        qtype: &'static str,
        question: String,
        options: Option<Vec<String>>,
        gt: String,
    ) {
        let n = self.counter.entry(qtype).or_insert(0);
        self.out.push(Question {
            id: format!("{}-{}-{}", self.scene, qtype, n),
            scene_name: Some(self.scene.to_string()),
            question_type: qtype.to_string(),
            question,
            options,
            ground_truth: gt,
        });
        *n += 1;
    }

    /// Shuffles `choices` (which contain `answer`) into lettered options.
    fn multiple_choice(
        &mut self,
        mut choices: Vec<String>,
        answer: &str,
    ) -> Option<(Vec<String>, String)> {
        choices.shuffle(&mut self.rng);
        lettered(choices, answer)
    }

    fn sample<T>(&mut self, mut items: Vec<T>, n: usize) -> Vec<T> {
        items.shuffle(&mut self.rng);
        items.truncate(n);
        items
    }
}

/// Letters `choices` in their order: (options, letter of `answer`).
fn lettered(choices: Vec<String>, answer: &str) -> Option<(Vec<String>, String)> {
    let pos = choices.iter().position(|c| c == answer)?;
    let options = choices
        .iter()
        .zip(LETTERS)
        .map(|(c, l)| format!("{l}. {c}"))
        .collect();
    Some((options, LETTERS.get(pos)?.to_string()))
}

/// All questions for one scene. `seed` makes option order and sampling deterministic.
pub fn generate_questions(memory: &Memory, scene: &str, seed: u64) -> Vec<Question> {
    generate_questions_with(memory, scene, seed, &QuestionOptions::default())
}

/// [`generate_questions`] with explicit settings.
pub fn generate_questions_with(
    memory: &Memory,
    scene: &str,
    seed: u64,
    opts: &QuestionOptions,
) -> Vec<Question> {
    let tracked = memory.objects.iter().any(|o| o.first_seen_frame.is_some());
    // Categories in a stable (sorted) order.
    let mut by_name: BTreeMap<String, Vec<&MemoryObject>> = BTreeMap::new();
    for o in &memory.objects {
        by_name.entry(normalise(&o.label)).or_default().push(o);
    }
    let all: Vec<Category> = by_name
        .into_iter()
        .map(|(name, objects)| Category { name, objects })
        .collect();
    // A category is askable when the video shows every instance of it.
    let shown = |c: &Category| !tracked || c.objects.iter().all(|o| o.first_seen_frame.is_some());
    let cats: Vec<&Category> = all.iter().filter(|c| shown(c)).collect();
    let uniques: Vec<(&str, &MemoryObject)> = cats
        .iter()
        .filter_map(|c| c.unique().map(|o| (c.name.as_str(), o)))
        .collect();

    let mut g = Gen {
        scene,
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x9e57_0000_0000_0001),
        out: Vec::new(),
        counter: BTreeMap::new(),
        max: opts.max_per_type,
    };

    // object_counting: categories with several instances.
    let counted: Vec<&&Category> = cats.iter().filter(|c| c.objects.len() >= 2).collect();
    for c in g.sample(counted, g.max) {
        g.push(
            "object_counting",
            format!("How many {}(s) are in this room?", c.name),
            None,
            c.objects.len().to_string(),
        );
    }

    // object_size_estimation: unique categories.
    for (name, o) in g.sample(uniques.clone(), g.max) {
        let cm = o.bbox.longest_dimension_cm().round();
        if cm > 0.0 {
            g.push(
                "object_size_estimation",
                format!("What is the length of the longest dimension (length, width, or height) of the {name}, measured in centimeters?"),
                None,
                format!("{cm:.0}"),
            );
        }
    }

    // room_size_estimation.
    if let Some(area) = floor_area_m2(memory).filter(|a| *a > 0.0) {
        g.push(
            "room_size_estimation",
            "What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space.".into(),
            None,
            format!("{area:.2}"),
        );
    }

    // object_abs_distance: pairs of unique categories.
    let mut pairs = Vec::new();
    for i in 0..uniques.len() {
        for j in i + 1..uniques.len() {
            let d = box_distance(&uniques[i].1.bbox, &uniques[j].1.bbox);
            if d >= ABS_DISTANCE_MIN_M {
                pairs.push((uniques[i].0, uniques[j].0, d));
            }
        }
    }
    for (a, b, d) in g.sample(pairs, g.max) {
        g.push(
            "object_abs_distance",
            format!("Measuring from the closest point of each object, what is the direct distance between the {a} and the {b} (in meters)?"),
            None,
            format!("{d:.2}"),
        );
    }

    rel_distance(&mut g, &cats, &uniques);
    rel_direction(&mut g, &uniques);
    if tracked {
        appearance_order(&mut g, &cats);
    }
    route_planning(&mut g, &uniques);
    g.out
}

/// Closest-point distance from `target` to the nearest instance of `cat`.
fn category_distance(target: &MemoryObject, cat: &Category) -> f64 {
    cat.objects
        .iter()
        .map(|o| box_distance(&target.bbox, &o.bbox))
        .fold(f64::INFINITY, f64::min)
}

fn rel_distance(g: &mut Gen, cats: &[&Category], uniques: &[(&str, &MemoryObject)]) {
    let mut candidates = Vec::new();
    for &(tname, target) in uniques {
        let others: Vec<&&Category> = cats.iter().filter(|c| c.name != tname).collect();
        if others.len() < 4 {
            continue;
        }
        // Up to three random choice sets per target.
        for _ in 0..3 {
            let mut pick: Vec<&&Category> = others.clone();
            pick.shuffle(&mut g.rng);
            pick.truncate(4);
            let mut ds: Vec<(f64, &str)> = pick
                .iter()
                .map(|c| (category_distance(target, c), c.name.as_str()))
                .collect();
            ds.sort_by(|a, b| a.0.total_cmp(&b.0));
            let gap = ds[1].0 - ds[0].0;
            if gap < REL_DISTANCE_GAP_M || gap < REL_DISTANCE_GAP_FRACTION * ds[1].0 {
                continue;
            }
            let names: Vec<String> = pick.iter().map(|c| c.name.clone()).collect();
            let key = {
                let mut k = names.clone();
                k.sort();
                (tname.to_string(), k)
            };
            candidates.push((key, tname.to_string(), names, ds[0].1.to_string()));
        }
    }
    candidates.sort_by(|a, b| a.0.cmp(&b.0));
    candidates.dedup_by(|a, b| a.0 == b.0);
    for (_, tname, names, answer) in g.sample(candidates, g.max) {
        let q = format!(
            "Measuring from the closest point of each object, which of these objects ({}, {}, {}, {}) is the closest to the {tname}?",
            names[0], names[1], names[2], names[3]
        );
        // Options in the order the question lists them, as VSI-Bench does.
        if let Some((options, gt)) = lettered(names, &answer) {
            g.push("object_rel_distance", q, Some(options), gt);
        }
    }
}

fn xy(o: &MemoryObject) -> P2 {
    relations::position(o)
}

/// The relation at Q's centre, provided it is clear of the boundaries and holds for at least
/// three of Q's four footprint corners (VSI-Bench: at most two of eight box vertices may
/// disagree).
fn robust<T: PartialEq + Copy>(
    q: &MemoryObject,
    judge: impl Fn(P2) -> Result<Judged<T>, relations::RelationError>,
) -> Option<T> {
    let centre = judge(xy(q)).ok()?;
    if centre.margin_deg < ANGLE_MARGIN_DEG {
        return None;
    }
    let mut disagree = 0;
    for c in q.bbox.footprint() {
        match judge(c) {
            Ok(j) if j.value == centre.value => {}
            _ => disagree += 1,
        }
    }
    (disagree <= 1).then_some(centre.value)
}

fn rel_direction(g: &mut Gen, uniques: &[(&str, &MemoryObject)]) {
    let mut triples = Vec::new();
    let n = uniques.len();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let t = [uniques[i], uniques[j], uniques[k]];
                let ok = [(0, 1), (0, 2), (1, 2)].iter().all(|&(a, b)| {
                    let d = box_distance(&t[a].1.bbox, &t[b].1.bbox);
                    (DIRECTION_MIN_DIST..=DIRECTION_MAX_DIST).contains(&d)
                });
                if ok {
                    triples.push(t);
                }
            }
        }
    }
    let mut easy = Vec::new();
    let mut medium = Vec::new();
    let mut hard = Vec::new();
    for t in &triples {
        for (p, o, q) in [(t[0], t[1], t[2]), (t[0], t[2], t[1]), (t[1], t[0], t[2])] {
            let (pp, op) = (xy(p.1), xy(o.1));
            if let Some(v) = robust(q.1, |c| relations::rel_direction_easy(pp, op, c)) {
                easy.push((p.0, o.0, q.0, v.as_str()));
            }
            if let Some(v) = robust(q.1, |c| relations::rel_direction_medium(pp, op, c)) {
                medium.push((p.0, o.0, q.0, v.as_str()));
            }
            if let Some(v) = robust(q.1, |c| relations::rel_direction_hard(pp, op, c)) {
                hard.push((p.0, o.0, q.0, v.as_str()));
            }
        }
    }
    for (p, o, q, v) in g.sample(easy, g.max) {
        let text = format!("If I am standing by the {p} and facing the {o}, is the {q} to the left or the right of the {o}?");
        let choices = relations::Side::ALL
            .iter()
            .map(|s| s.as_str().to_string())
            .collect();
        if let Some((options, gt)) = g.multiple_choice(choices, v) {
            g.push("object_rel_direction_easy", text, Some(options), gt);
        }
    }
    for (p, o, q, v) in g.sample(medium, g.max) {
        let text = format!("If I am standing by the {p} and facing the {o}, is the {q} to my left, right, or back? An object is to my back if I would have to turn at least 135 degrees in order to face it.");
        let choices = relations::Direction::ALL
            .iter()
            .map(|s| s.as_str().to_string())
            .collect();
        if let Some((options, gt)) = g.multiple_choice(choices, v) {
            g.push("object_rel_direction_medium", text, Some(options), gt);
        }
    }
    for (p, o, q, v) in g.sample(hard, g.max) {
        let text = format!("If I am standing by the {p} and facing the {o}, is the {q} to my front-left, front-right, back-left, or back-right? The directions refer to the quadrants of a Cartesian plane (if I am standing at the origin and facing along the positive y-axis).");
        let choices = relations::Quadrant::ALL
            .iter()
            .map(|s| s.as_str().to_string())
            .collect();
        if let Some((options, gt)) = g.multiple_choice(choices, v) {
            g.push("object_rel_direction_hard", text, Some(options), gt);
        }
    }
}

fn appearance_order(g: &mut Gen, cats: &[&Category]) {
    let seen: Vec<(&str, u64)> = cats
        .iter()
        .filter_map(|c| c.first_seen().map(|f| (c.name.as_str(), f)))
        .collect();
    if seen.len() < 4 {
        return;
    }
    let mut made = std::collections::BTreeSet::new();
    let want = g.max.div_ceil(2);
    for _ in 0..want.saturating_mul(4).min(400) {
        if made.len() >= want {
            break;
        }
        let mut pick = seen.clone();
        pick.shuffle(&mut g.rng);
        pick.truncate(4);
        let mut ordered = pick.clone();
        ordered.sort_by_key(|p| p.1);
        if ordered
            .windows(2)
            .any(|w| w[1].1 < w[0].1 + APPEARANCE_MIN_GAP)
        {
            continue;
        }
        let answer: Vec<&str> = ordered.iter().map(|p| p.0).collect();
        if !made.insert(answer.join(",")) {
            continue;
        }
        // Distractors: three other permutations.
        let mut choices = vec![answer.join(", ")];
        let mut guard = 0;
        while choices.len() < 4 && guard < 100 {
            guard += 1;
            let mut perm = answer.clone();
            perm.shuffle(&mut g.rng);
            let s = perm.join(", ");
            if !choices.contains(&s) {
                choices.push(s);
            }
        }
        let listed: Vec<&str> = pick.iter().map(|p| p.0).collect();
        let text = format!(
            "What will be the first-time appearance order of the following categories in the video: {}, {}, {}, {}?",
            listed[0], listed[1], listed[2], listed[3]
        );
        let answer_text = choices[0].clone();
        if let Some((options, gt)) = g.multiple_choice(choices, &answer_text) {
            g.push("obj_appearance_order", text, Some(options), gt);
        }
    }
}

fn title_case(s: &str) -> String {
    s.split(' ')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map_or(String::new(), |f| f.to_uppercase().chain(c).collect())
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn route_planning(g: &mut Gen, uniques: &[(&str, &MemoryObject)]) {
    if uniques.len() < 3 {
        return;
    }
    let mut made = 0;
    let want = g.max.div_ceil(2);
    for _ in 0..want.saturating_mul(6).min(600) {
        if made >= want {
            break;
        }
        let extra = if uniques.len() >= 4 {
            g.rng.random_range(0..=1)
        } else {
            0
        };
        let mut pick = uniques.to_vec();
        pick.shuffle(&mut g.rng);
        pick.truncate(3 + extra);
        // start, facing (= first waypoint), [waypoint], destination.
        let legs_ok = pick
            .windows(2)
            .all(|w| box_distance(&w[0].1.bbox, &w[1].1.bbox) >= DIRECTION_MIN_DIST);
        if !legs_ok {
            continue;
        }
        let mut steps = vec![RouteStep::GoTo(xy(pick[1].1))];
        for w in &pick[2..] {
            steps.push(RouteStep::Turn);
            steps.push(RouteStep::GoTo(xy(w.1)));
        }
        let Ok(turns) = relations::route_turns(xy(pick[0].1), xy(pick[1].1), &steps) else {
            continue;
        };
        if turns.iter().any(|t| t.margin_deg < ANGLE_MARGIN_DEG) {
            continue;
        }
        let names: Vec<&str> = pick.iter().map(|p| p.0).collect();
        let mut actions = Vec::new();
        let mut k = 1;
        actions.push(format!("{k}. Go forward until the {}", names[1]));
        for w in &names[2..] {
            k += 1;
            actions.push(format!("{k}. [please fill in]"));
            k += 1;
            actions.push(format!("{k}. Go forward until the {w}"));
        }
        let actions_text = format!(
            "{}. You have reached the final destination.",
            actions.join(" ")
        );
        let answer: Vec<String> = turns.iter().map(|t| title_case(t.value.as_str())).collect();
        let answer_text = answer.join(", ");
        // Distractors: other turn sequences of the same length.
        let all_turns: Vec<String> = relations::Turn::ALL
            .iter()
            .map(|t| title_case(t.as_str()))
            .collect();
        let mut seqs: Vec<String> = vec![String::new()];
        for _ in 0..turns.len() {
            seqs = seqs
                .iter()
                .flat_map(|s| {
                    all_turns.iter().map(move |t| {
                        if s.is_empty() {
                            t.clone()
                        } else {
                            format!("{s}, {t}")
                        }
                    })
                })
                .collect();
        }
        let mut choices: Vec<String> = seqs.into_iter().filter(|s| *s != answer_text).collect();
        choices.shuffle(&mut g.rng);
        choices.truncate(3);
        choices.push(answer_text.clone());
        let text = format!(
            "You are a robot beginning at the {} facing the {}. You want to navigate to the {}. You will perform the following actions (Note: for each [please fill in], choose either 'turn back,' 'turn left,' or 'turn right.'): {actions_text}",
            names[0],
            names[1],
            names[names.len() - 1]
        );
        if g.out.iter().any(|q| q.question == text) {
            continue;
        }
        if let Some((options, gt)) = g.multiple_choice(choices, &answer_text) {
            g.push("route_planning", text, Some(options), gt);
            made += 1;
        }
    }
}

/// Questions for a rendered scene directory from its ground truth (`gt/memory.json`, or
/// the memory rebuilt from `gt/` when that file is missing), named after the scene.
pub fn questions_for_scene(dir: &std::path::Path, seed: u64) -> crate::Result<Vec<Question>> {
    let scene = crate::SceneDir::open(dir)?;
    let memory = match scene.gt_memory()? {
        Some(m) => m,
        None => crate::memory_from_scene_gt(dir)?,
    };
    Ok(generate_questions(&memory, &scene.name(), seed))
}
