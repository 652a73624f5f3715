//! Prints how phrases map onto COCO-80 with and without the synonym prior, as JSON:
//! `cargo run -p sm-grounding --example map_vocab -- sofa table stool ...`.

use sm_grounding::{read_labels, LabelMapper, MiniLm, SYNONYM_PRIOR};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let phrases: Vec<String> = std::env::args().skip(1).collect();
    let dir = MiniLm::models_dir()?;
    let labels = read_labels(&dir.join("coco80_labels.txt"))?;
    let mut plain = LabelMapper::new(MiniLm::load()?, labels.clone(), &[])?;
    let mut prior = LabelMapper::new(MiniLm::load()?, labels, SYNONYM_PRIOR)?;
    let mut rows = Vec::new();
    for p in &phrases {
        let a = plain.best_label(p)?;
        let b = prior.best_label(p)?;
        rows.push(serde_json::json!({
            "phrase": p,
            "embedding_only": {"label": a.label, "cosine": a.similarity, "runner_up": a.runner_up},
            "with_prior": {"label": b.label, "score": b.score},
        }));
    }
    println!("{}", serde_json::to_string_pretty(&rows)?);
    Ok(())
}
