//! VSI-Bench scoring, exactly as its evaluation code does it.
//!
//! - Prediction normalisation: the first space-separated word, trailing '.' stripped,
//!   surrounding whitespace trimmed (`pred.split(' ')[0].rstrip('.').strip()`).
//! - Multiple choice: case-insensitive equality with the option letter.
//! - Numeric: Mean Relative Accuracy, the fraction of thresholds t in 0.50, 0.55, ..., 0.95
//!   with |pred − gt| / gt ≤ 1 − t; an unparseable prediction scores 0.
//! - Aggregation: mean per question type (×100); the three relative-direction levels are
//!   averaged into one task, `object_rel_direction`; overall = mean of the (up to 8) tasks.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::format::Question;
use crate::questions::NUMERIC_TYPES;

/// The merged relative-direction task.
pub const REL_DIRECTION_TASK: &str = "object_rel_direction";
pub const REL_DIRECTION_LEVELS: [&str; 3] = [
    "object_rel_direction_easy",
    "object_rel_direction_medium",
    "object_rel_direction_hard",
];

/// VSI-Bench's answer normalisation.
pub fn first_word(prediction: &str) -> &str {
    prediction
        .split(' ')
        .next()
        .unwrap_or("")
        .trim_end_matches('.')
        .trim()
}

/// 1 when the normalised prediction equals the option letter (case-insensitive), else 0.
pub fn exact_match(prediction: &str, letter: &str) -> f64 {
    if first_word(prediction).to_lowercase() == letter.trim().to_lowercase() {
        1.0
    } else {
        0.0
    }
}

/// The ten MRA thresholds 0.50, 0.55, ..., 0.95, bit-for-bit as VSI-Bench's
/// `np.linspace(0.5, 0.95, 10)` computes them (`i * step + 0.5`, last = 0.95), so that
/// boundary cases round the same way (e.g. |12 − 10| / 10 = 0.2 fails t = 0.8 because
/// 1 − 0.8 = 0.19999999999999996 in binary floating point: VSI-Bench scores it 0.6).
pub fn mra_thresholds() -> [f64; 10] {
    let step = (0.95 - 0.5) / 9.0;
    let mut t = [0.0; 10];
    for (i, x) in t.iter_mut().enumerate() {
        *x = i as f64 * step + 0.5;
    }
    t[9] = 0.95;
    t
}

/// Mean Relative Accuracy of a numeric prediction against `gt` (0 when unparseable).
pub fn mean_relative_accuracy(prediction: &str, gt: f64) -> f64 {
    match first_word(prediction).parse::<f64>() {
        Ok(p) => mra_value(p, gt),
        Err(_) => 0.0,
    }
}

/// MRA of a number: the fraction of thresholds t with |pred − gt| / gt ≤ 1 − t.
pub fn mra_value(pred: f64, gt: f64) -> f64 {
    if !(pred.is_finite() && gt.is_finite()) || gt == 0.0 {
        return 0.0;
    }
    let rel = (pred - gt).abs() / gt;
    let hits = mra_thresholds().iter().filter(|t| rel <= 1.0 - **t).count();
    hits as f64 / 10.0
}

/// Whether a question type is scored numerically.
pub fn is_numeric(question_type: &str) -> bool {
    NUMERIC_TYPES.contains(&question_type)
}

/// Score in 0..=1 of one prediction for one question.
pub fn score_question(q: &Question, prediction: &str) -> f64 {
    if is_numeric(&q.question_type) {
        match q.ground_truth.trim().parse::<f64>() {
            Ok(gt) => mean_relative_accuracy(prediction, gt),
            Err(_) => 0.0,
        }
    } else {
        exact_match(prediction, &q.ground_truth)
    }
}

/// One scored question, as written to results.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuestionResult {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_name: Option<String>,
    pub question_type: String,
    pub question: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<Vec<String>>,
    pub ground_truth: String,
    pub prediction: String,
    /// 0..=1.
    pub score: f64,
    /// Seconds the graph took for this question, when measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
}

impl QuestionResult {
    pub fn new(q: &Question, prediction: impl Into<String>) -> QuestionResult {
        let prediction = prediction.into();
        QuestionResult {
            id: q.id.clone(),
            scene_name: q.scene_name.clone(),
            question_type: q.question_type.clone(),
            question: q.question.clone(),
            options: q.options.clone(),
            ground_truth: q.ground_truth.clone(),
            score: score_question(q, &prediction),
            prediction,
            seconds: None,
        }
    }
}

/// Aggregated scores, 0..=100.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Per task (relative-direction levels merged into `object_rel_direction`).
    pub tasks: BTreeMap<String, f64>,
    /// Mean of the tasks.
    pub overall: f64,
    /// The three relative-direction levels separately.
    pub rel_direction_levels: BTreeMap<String, f64>,
    /// Questions per question type.
    pub counts: BTreeMap<String, usize>,
}

/// VSI-Bench aggregation of scored questions.
pub fn aggregate(results: &[QuestionResult]) -> Scores {
    let mut sums: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    for r in results {
        let e = sums.entry(r.question_type.clone()).or_insert((0.0, 0));
        e.0 += r.score;
        e.1 += 1;
    }
    let mut tasks = BTreeMap::new();
    let mut levels = BTreeMap::new();
    let mut counts = BTreeMap::new();
    for (t, (s, n)) in &sums {
        counts.insert(t.clone(), *n);
        let mean = 100.0 * s / *n as f64;
        if REL_DIRECTION_LEVELS.contains(&t.as_str()) {
            levels.insert(t.clone(), mean);
        } else {
            tasks.insert(t.clone(), mean);
        }
    }
    if !levels.is_empty() {
        let m = levels.values().sum::<f64>() / levels.len() as f64;
        tasks.insert(REL_DIRECTION_TASK.to_string(), m);
    }
    let overall = if tasks.is_empty() {
        0.0
    } else {
        tasks.values().sum::<f64>() / tasks.len() as f64
    };
    Scores {
        tasks,
        overall,
        rel_direction_levels: levels,
        counts,
    }
}

/// Columns of the paper's Table 1, then room size and route planning, which the paper
/// leaves out (it uses 6 of VSI-Bench's 8 tasks): (header, task).
pub const TABLE_COLUMNS: [(&str, &str); 8] = [
    ("A.D.", "object_abs_distance"),
    ("O.S.", "object_size_estimation"),
    ("R.Dt.", "object_rel_distance"),
    ("R.Dr.", REL_DIRECTION_TASK),
    ("O.C.", "object_counting"),
    ("Ap.Or.", "obj_appearance_order"),
    ("R.Sz.", "room_size_estimation"),
    ("R.P.", "route_planning"),
];

/// A text table in the layout of the paper's Table 1: one row per method. `Avg` is the
/// mean of the paper's six tasks (A.D. .. Ap.Or.), as in the paper; `R.Sz.` and `R.P.`
/// follow, and `All` is VSI-Bench's overall over the tasks present. Missing tasks print `-`.
pub fn format_table(rows: &[(String, Scores)]) -> String {
    let name_w = rows.iter().map(|r| r.0.len()).max().unwrap_or(6).max(6);
    let mut s = String::new();
    let _ = write!(s, "{:<name_w$}", "Method");
    for (h, _) in &TABLE_COLUMNS[..6] {
        let _ = write!(s, " {h:>7}");
    }
    let _ = write!(s, " {:>7} |", "Avg");
    for (h, _) in &TABLE_COLUMNS[6..] {
        let _ = write!(s, " {h:>7}");
    }
    let _ = writeln!(s, " {:>7}", "All");
    for (name, sc) in rows {
        let _ = write!(s, "{name:<name_w$}");
        let cell = |t: &str| {
            sc.tasks
                .get(t)
                .map_or("-".to_string(), |v| format!("{v:.1}"))
        };
        for (_, t) in &TABLE_COLUMNS[..6] {
            let _ = write!(s, " {:>7}", cell(t));
        }
        let six: Vec<f64> = TABLE_COLUMNS[..6]
            .iter()
            .filter_map(|(_, t)| sc.tasks.get(*t).copied())
            .collect();
        let avg = if six.is_empty() {
            "-".to_string()
        } else {
            format!("{:.1}", six.iter().sum::<f64>() / six.len() as f64)
        };
        let _ = write!(s, " {avg:>7} |");
        for (_, t) in &TABLE_COLUMNS[6..] {
            let _ = write!(s, " {:>7}", cell(t));
        }
        let _ = writeln!(s, " {:>7.1}", sc.overall);
    }
    s
}

/// `results.json`: `{"questions": [...], "tasks": {...}, "overall": x, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultsFile {
    pub questions: Vec<QuestionResult>,
    pub tasks: BTreeMap<String, f64>,
    pub overall: f64,
    pub rel_direction_levels: BTreeMap<String, f64>,
    pub counts: BTreeMap<String, usize>,
}

/// Aggregates and writes `results.json`; returns the scores.
pub fn write_results(path: &Path, results: &[QuestionResult]) -> Result<Scores> {
    let scores = aggregate(results);
    let file = ResultsFile {
        questions: results.to_vec(),
        tasks: scores.tasks.clone(),
        overall: scores.overall,
        rel_direction_levels: scores.rel_direction_levels.clone(),
        counts: scores.counts.clone(),
    };
    crate::writer::write_json(path, &file)?;
    Ok(scores)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(t: &str, gt: &str, mc: bool) -> Question {
        Question {
            id: format!("{t}-{gt}"),
            scene_name: None,
            question_type: t.into(),
            question: String::new(),
            options: mc.then(|| vec!["A. x".into(), "B. y".into(), "C. z".into()]),
            ground_truth: gt.into(),
        }
    }

    #[test]
    fn mra_hand_values() {
        // gt 10: relative errors and the thresholds they pass.
        assert_eq!(mean_relative_accuracy("10", 10.0), 1.0);
        assert_eq!(mean_relative_accuracy("10.5 meters", 10.0), 1.0); // 0.05 <= 1 - 0.95
        assert_eq!(mean_relative_accuracy("9", 10.0), 0.9); // 0.1: all but t = 0.95
        assert_eq!(mean_relative_accuracy("11.", 10.0), 0.9);
        assert_eq!(mean_relative_accuracy("12", 10.0), 0.6); // float boundary, as VSI-Bench
        assert_eq!(mean_relative_accuracy("13", 10.0), 0.5); // 0.3: t = 0.5 .. 0.7
        assert_eq!(mean_relative_accuracy("15", 10.0), 0.1); // 0.5: only t = 0.5
        assert_eq!(mean_relative_accuracy("16", 10.0), 0.0);
        assert_eq!(mean_relative_accuracy("2.2", 2.0), 0.9);
        // Unparseable predictions score 0.
        assert_eq!(mean_relative_accuracy("about 10", 10.0), 0.0);
        assert_eq!(mean_relative_accuracy("ten", 10.0), 0.0);
        assert_eq!(mean_relative_accuracy("", 10.0), 0.0);
        assert_eq!(mean_relative_accuracy("nan", 10.0), 0.0);
        assert_eq!(mean_relative_accuracy("inf", 10.0), 0.0);
        let t = mra_thresholds();
        assert_eq!(t.len(), 10);
        assert!((t[0] - 0.5).abs() < 1e-12 && t[9] == 0.95);
    }

    #[test]
    fn exact_match_first_word() {
        assert_eq!(exact_match("A", "A"), 1.0);
        assert_eq!(exact_match("a.", "A"), 1.0);
        assert_eq!(exact_match("B. table", "B"), 1.0);
        assert_eq!(exact_match("B.. because", "B"), 1.0);
        assert_eq!(exact_match("The answer is B", "B"), 0.0);
        assert_eq!(exact_match("C", "B"), 0.0);
        assert_eq!(exact_match("", "B"), 0.0);
        assert_eq!(exact_match("Btable", "B"), 0.0);
        assert_eq!(first_word("left. It is"), "left");
    }

    #[test]
    fn aggregation_merges_direction_levels() {
        let mut rs = vec![
            QuestionResult::new(&q("object_counting", "4", false), "4"), // 1.0
            QuestionResult::new(&q("object_counting", "4", false), "5"), // rel 0.25: t = 0.50 .. 0.75 -> 0.6
            QuestionResult::new(&q("object_rel_direction_easy", "A", true), "A"),
            QuestionResult::new(&q("object_rel_direction_medium", "B", true), "A"),
            QuestionResult::new(&q("object_rel_direction_hard", "C", true), "c"),
            QuestionResult::new(&q("object_rel_direction_hard", "C", true), "D"),
            QuestionResult::new(&q("route_planning", "B", true), "B. Turn Left"),
        ];
        assert_eq!(rs[1].score, 0.6);
        let s = aggregate(&rs);
        assert!((s.tasks["object_counting"] - 80.0).abs() < 1e-9);
        // Levels: easy 100, medium 0, hard 50 -> 50.
        assert!((s.tasks[REL_DIRECTION_TASK] - 50.0).abs() < 1e-9);
        assert!(!s.tasks.contains_key("object_rel_direction_easy"));
        assert_eq!(s.rel_direction_levels.len(), 3);
        assert!((s.tasks["route_planning"] - 100.0).abs() < 1e-9);
        assert!((s.overall - (80.0 + 50.0 + 100.0) / 3.0).abs() < 1e-9);
        assert_eq!(s.counts["object_rel_direction_hard"], 2);
        let table = format_table(&[("oracle".into(), s.clone())]);
        assert!(table.contains("A.D.") && table.contains("Ap.Or.") && table.contains("R.P."));
        let row = table.lines().nth(1).unwrap();
        assert!(row.starts_with("oracle"));
        // O.C. 80.0 and R.Dr. 50.0; Avg of the six present = (50 + 80) / 2.
        assert!(row.contains("80.0") && row.contains("65.0"));
        // results.json round trip.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.json");
        rs.truncate(7);
        let written = write_results(&path, &rs).unwrap();
        let back: ResultsFile =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back.questions.len(), 7);
        assert_eq!(back.tasks, written.tasks);
        assert_eq!(back.overall, written.overall);
    }
}
