//! Latency of `answer.geometric` and of the BEV prompt on the bundled VSI-Bench layouts,
//! printed as JSON: `cargo run -p sm-bench --example geometric_answers [--release]`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use sm_answer::{Answerer, Ask, GeometricAnswerer};
use sm_bev::{render_prompt, BevOptions, PromptFormat};

fn main() -> ExitCode {
    let meta = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../data/vsibench/arkitscenes_meta_info_val.json")
        });
    let scenes = match sm_memory::vsibench::load(&meta) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut answer_ms = Vec::new();
    let mut render_ms = Vec::new();
    for (id, memory) in &scenes {
        for q in sm_scene::generate_questions(memory, id, 7) {
            let ask = Ask {
                question: q.question.clone(),
                options: q.options.clone().unwrap_or_default(),
            };
            answer_ms.push(GeometricAnswerer.answer(memory, &ask).ms);
        }
        let t0 = Instant::now();
        if render_prompt(memory, PromptFormat::BevText, &BevOptions::default(), &[]).is_ok() {
            render_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let stats = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len().max(1);
        serde_json::json!({
            "n": v.len(),
            "mean_ms": v.iter().sum::<f64>() / n as f64,
            "p50_ms": v.get(v.len() / 2).copied().unwrap_or(0.0),
            "max_ms": v.last().copied().unwrap_or(0.0),
        })
    };
    let profile = if cfg!(debug_assertions) {
        "dev"
    } else {
        "release"
    };
    println!(
        "{}",
        serde_json::json!({
            "profile": profile,
            "scenes": scenes.len(),
            "answer_geometric": stats(&mut answer_ms),
            "render_bev_text_640": stats(&mut render_ms),
        })
    );
    ExitCode::SUCCESS
}
