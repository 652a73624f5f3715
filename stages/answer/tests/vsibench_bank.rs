//! The geometric answerer on ground-truth memories of all bundled VSI-Bench layouts, with
//! the question generator of sm-scene: at least 95% on every multiple-choice type and an
//! MRA of at least 0.95 on every numeric type, scored with VSI-Bench's metrics.

use std::collections::BTreeMap;
use std::path::PathBuf;

use sm_answer::{Answerer, Ask, GeometricAnswerer, Parsed};
use sm_memory::{vsibench, Memory};
use sm_scene::score::{is_numeric, score_question};
use sm_scene::{generate_questions, Question};

fn meta_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/vsibench/arkitscenes_meta_info_val.json")
}

/// Per question type: (sum of scores, count, unknown answers).
fn run_bank(scenes: &[(String, Memory)]) -> BTreeMap<String, (f64, usize, usize)> {
    let mut per_type: BTreeMap<String, (f64, usize, usize)> = BTreeMap::new();
    let mut failures: Vec<String> = Vec::new();
    for (id, memory) in scenes {
        let questions: Vec<Question> = generate_questions(memory, id, 7);
        for q in &questions {
            let ask = Ask {
                question: q.question.clone(),
                options: q.options.clone().unwrap_or_default(),
            };
            let out = GeometricAnswerer.answer(memory, &ask);
            let prediction = match &out.parsed {
                Parsed::Number(v) => format!("{v}"),
                _ => out.raw.clone(),
            };
            let score = score_question(q, &prediction);
            let e = per_type
                .entry(q.question_type.clone())
                .or_insert((0.0, 0, 0));
            e.0 += score;
            e.1 += 1;
            if out.parsed == Parsed::Unknown {
                e.2 += 1;
            }
            if score < 0.5 && failures.len() < 10 {
                failures.push(format!(
                    "{id} {}: {:?} -> {} (gt {})",
                    q.question_type, q.question, out.raw, q.ground_truth
                ));
            }
        }
    }
    for f in &failures {
        eprintln!("miss: {f}");
    }
    per_type
}

fn check(per_type: &BTreeMap<String, (f64, usize, usize)>, expected_types: &[&str]) {
    let summary: BTreeMap<&str, serde_json::Value> = per_type
        .iter()
        .map(|(t, (s, n, u))| {
            (
                t.as_str(),
                serde_json::json!({"score": s / *n as f64, "n": n, "unknown": u}),
            )
        })
        .collect();
    println!("{}", serde_json::to_string(&summary).unwrap_or_default());
    for t in expected_types {
        let (s, n, _) = per_type.get(*t).copied().unwrap_or((0.0, 0, 0));
        assert!(n >= 10, "{t}: only {n} questions generated");
        let mean = s / n as f64;
        let metric = if is_numeric(t) { "MRA" } else { "accuracy" };
        assert!(mean >= 0.95, "{t}: {metric} {mean:.3} over {n} questions");
    }
}

#[test]
fn ground_truth_memories_score_at_least_95_percent() {
    let scenes = vsibench::load(meta_path()).unwrap();
    let per_type = run_bank(&scenes);
    check(
        &per_type,
        &[
            "object_counting",
            "object_size_estimation",
            "room_size_estimation",
            "object_abs_distance",
            "object_rel_distance",
            "object_rel_direction_easy",
            "object_rel_direction_medium",
            "object_rel_direction_hard",
            "route_planning",
        ],
    );
}

#[test]
fn appearance_order_from_first_seen_frames() {
    // Layouts have no video: give every object a distinct first-seen frame (a fixed
    // permutation of its index) so that the generator asks appearance-order questions.
    let mut scenes = vsibench::load(meta_path()).unwrap();
    for (_, m) in &mut scenes {
        let n = m.objects.len() as u64;
        for (i, o) in m.objects.iter_mut().enumerate() {
            let k = (i as u64 * 7 + 3) % n.max(1);
            o.first_seen_frame = Some(10 * k);
            o.frames_seen = vec![10 * k];
        }
    }
    let per_type = run_bank(&scenes);
    check(&per_type, &["obj_appearance_order"]);
}
