//! Grounding with the real all-MiniLM-L6-v2 encoder over COCO-80 (needs the ONNX Runtime
//! library: tools/fetch-onnxruntime.sh).

use sm_grounding::*;
use sm_messages::{Detection, Detections};

fn mapper(prior: &[(&str, &str)]) -> LabelMapper<MiniLm> {
    let dir = MiniLm::models_dir().expect("models folder");
    let labels = read_labels(&dir.join("coco80_labels.txt")).expect("coco80 labels");
    LabelMapper::new(MiniLm::load().expect("MiniLM loads"), labels, prior).expect("mapper")
}

fn frame(index: u64, labels: &[&str]) -> Detections {
    Detections {
        index,
        detections: labels
            .iter()
            .map(|l| Detection {
                bbox: [0.0; 4],
                label: l.to_string(),
                score: 0.8,
            })
            .collect(),
        source: "detect.test".into(),
    }
}

#[test]
fn embeddings_are_unit_and_meaningful() {
    let mut m = MiniLm::load().unwrap();
    let v = m.embed(&["sofa", "couch", "toothbrush"]).unwrap();
    assert_eq!(v[0].len(), MINILM_DIM);
    for x in &v {
        let n: f64 = x.iter().map(|a| (*a as f64).powi(2)).sum();
        assert!((n - 1.0).abs() < 1e-4);
    }
    assert!(cosine(&v[0], &v[1]) > cosine(&v[0], &v[2]) + 0.2);
    // Batching does not change the vector (padding is masked out of the mean).
    let alone = m.embed(&["couch"]).unwrap();
    assert!(cosine(&alone[0], &v[1]) > 0.9999);
}

#[test]
fn synonyms_map_through_the_embedding() {
    // No prior at all: the embedding alone must do the work.
    let mut m = mapper(&[]);
    for (phrase, label) in [
        ("sofa", "couch"),
        ("TV", "tv"),
        ("television", "tv"),
        ("fridge", "refrigerator"),
        ("armchair", "chair"),
        ("mobile phone", "cell phone"),
        ("notebook computer", "laptop"),
        ("coffee mug", "cup"),
        ("chairs", "chair"),
    ] {
        let got = m.best_label(phrase).unwrap();
        assert_eq!(got.label, label, "{phrase}: {got:?}");
    }
}

#[test]
fn prior_helps_but_embedding_ranks() {
    let mut m = mapper(SYNONYM_PRIOR);
    let table = m.best_label("table").unwrap();
    assert_eq!(table.label, "dining table", "{table:?}");
    let sofa = m.best_label("sofa").unwrap();
    assert_eq!(sofa.label, "couch");
    assert_eq!(sofa.via, MatchVia::Embedding);
    // A word far from every label scores low.
    let far = m.best_label("philosophy").unwrap();
    assert!(far.similarity < sofa.similarity);
}

#[test]
fn targets_ranked_before_cues() {
    let mut g = LexicalGrounder::new(mapper(SYNONYM_PRIOR), LexicalParams::default());
    let sampled = [
        frame(3, &["laptop", "keyboard", "mouse"]),
        frame(40, &["dining table", "chair", "cup"]),
        frame(77, &["tv", "remote"]),
    ];
    let r = g
        .ground("grab the cup beside the laptop", &sampled)
        .unwrap();
    let targets: Vec<&str> = r
        .grounding
        .targets
        .iter()
        .map(|t| t.label.as_str())
        .collect();
    assert_eq!(targets, vec!["cup", "laptop"]);
    assert!(!r.grounding.cues.is_empty());
    let min_target = r
        .grounding
        .targets
        .iter()
        .map(|t| t.weight)
        .fold(f64::MAX, f64::min);
    for c in &r.grounding.cues {
        assert!(
            !targets.contains(&c.label.as_str()),
            "cue {} is a target",
            c.label
        );
        assert!(c.weight < min_target, "cue {} outranks a target", c.label);
    }
    let ranked: Vec<&str> = ranked_labels(&r.grounding)
        .iter()
        .map(|l| l.label.as_str())
        .collect();
    assert_eq!(&ranked[..2], &["cup", "laptop"]);
    // Cues are ordered by relevance: desk objects beside the laptop before the tv remote.
    let pos = |l: &str| r.grounding.cues.iter().position(|c| c.label == l);
    assert!(
        pos("keyboard").unwrap() < pos("remote").unwrap_or(usize::MAX),
        "{:?}",
        r.grounding.cues
    );
}

#[test]
fn templates_ground_to_vocabulary() {
    let mut g = LexicalGrounder::new(mapper(SYNONYM_PRIOR), LexicalParams::default());
    let r = g
        .ground(
            "If I am standing by the sofa and facing the tv, is the table to the left or the right of the tv?",
            &[frame(0, &["couch", "potted plant"])],
        )
        .unwrap();
    assert_eq!(r.kind, QuestionKind::RelDirectionEasy);
    let targets: Vec<&str> = r
        .grounding
        .targets
        .iter()
        .map(|t| t.label.as_str())
        .collect();
    // The couch was seen in the sampled frame, so it ranks first; then question order.
    assert_eq!(targets, vec!["couch", "dining table", "tv"]);
    assert_eq!(r.grounding.targets[0].phrase, "sofa");
    let counting = g.ground("How many sofa(s) are in this room?", &[]).unwrap();
    assert_eq!(counting.grounding.targets[0].label, "couch");
    // COCO-80 has no bathtub: better no target than a wrong one (toilet).
    let bath = g
        .ground("How many bathtub(s) are in this room?", &[])
        .unwrap();
    assert!(
        bath.grounding.targets.is_empty(),
        "{:?}",
        bath.grounding.targets
    );
    assert_eq!(bath.unmapped, vec!["bathtub".to_string()]);
    // Free form: the verb is not an object.
    let free = g.ground("please grab my coffee mug", &[]).unwrap();
    let labels: Vec<&str> = free
        .grounding
        .targets
        .iter()
        .map(|t| t.label.as_str())
        .collect();
    assert_eq!(labels, vec!["cup"]);
    let room = g
        .ground("What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space.", &[frame(0, &["bed", "chair"])])
        .unwrap();
    assert!(room.grounding.targets.is_empty());
    assert_eq!(room.grounding.cues.len(), 2, "{:?}", room.grounding.cues);
}

#[test]
fn every_question_of_a_batch_query_contributes_targets() {
    // One memory built for a batch of questions (smrun eval's per-scene mode): the
    // objects of every question are targets, not only the first template's.
    let mut g = LexicalGrounder::new(mapper(SYNONYM_PRIOR), LexicalParams::default());
    let q = "What is the length of the longest dimension (length, width, or height) of the bed, \
             measured in centimeters?\nHow many chair(s) are in this room?\n\
             What is the size of this room (in square meters)? If multiple rooms are shown, \
             estimate the size of the combined space.";
    let sampled = [frame(0, &["tv", "chair"]), frame(9, &["potted plant"])];
    let r = g.ground(q, &sampled).unwrap();
    assert_eq!(r.kind, QuestionKind::Multiple);
    let targets: Vec<&str> = r
        .grounding
        .targets
        .iter()
        .map(|t| t.label.as_str())
        .collect();
    // The chair was seen in a sampled frame, so it ranks first; then question order.
    assert_eq!(targets, vec!["chair", "bed"]);
    // The room-size question makes every other visible object a cue.
    let cues: Vec<&str> = r.grounding.cues.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(cues.len(), 2, "{cues:?}");
    assert!(
        cues.contains(&"tv") && cues.contains(&"potted plant"),
        "{cues:?}"
    );
    // The same questions one by one give the same targets.
    let one = g
        .ground("How many chair(s) are in this room?", &sampled)
        .unwrap();
    assert_eq!(one.kind, QuestionKind::ObjectCounting);
    assert_eq!(one.grounding.targets[0].label, "chair");
}

#[test]
fn vlm_reply_is_mapped_and_validated() {
    let mut m = mapper(SYNONYM_PRIOR);
    let reply = "Sure! ```json\n{\"targets\": [{\"object\": \"sofa\", \"weight\": 0.9}, \"TV\"], \"cues\": [{\"object\": \"coffee table\", \"weight\": 0.6}, {\"name\": \"lamp\"}]}\n```";
    let g = vlm_grounding(reply, &mut m, 0.3).unwrap();
    let targets: Vec<&str> = g.targets.iter().map(|t| t.label.as_str()).collect();
    assert_eq!(targets, vec!["couch", "tv"]);
    assert!(g.cues.iter().all(|c| c.weight < g.targets[1].weight));
    assert!(g.cues.iter().any(|c| c.phrase == "coffee table"));

    for (bad, why) in [
        ("I think the sofa matters.", "no JSON object"),
        ("{\"targets\": [\"sofa\",]}", "invalid JSON"),
        ("{\"cues\": [\"lamp\"]}", "missing \"targets\""),
        ("{\"targets\": \"sofa\"}", "not a list"),
        ("{\"targets\": [{\"weight\": 0.5}]}", "no \"object\""),
        (
            "{\"targets\": [{\"object\": \"sofa\", \"weight\": 3}]}",
            "outside [0, 1]",
        ),
        (
            "{\"targets\": [{\"object\": \"sofa\", \"weight\": \"high\"}]}",
            "not a number",
        ),
        ("{\"targets\": [42]}", "expected a name"),
    ] {
        let err = vlm_grounding(bad, &mut m, 0.3).unwrap_err().to_string();
        assert!(err.contains(why), "{bad:?} gave {err:?}");
    }
    let prompt = vlm_prompt("How many chair(s) are in this room?", m.labels(), 4);
    assert!(prompt.contains("dining table") && prompt.contains("\"targets\""));
}
