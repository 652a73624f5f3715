//! `bench sampler` on rendered scenes with the oracle detector:
//! `cargo run --release -p sm-sampler --example bench_scenes -- [--min-pixels N]
//! [--fraction F] [--seeds N] [--w-target W] [--w-cue W] [--targets-only] SCENE_DIR...` prints the JSON report.
//!
//! Per question: the lexical grounder (MiniLM over the scene's own label vocabulary, which is
//! what the oracle detects) grounds the question with the oracle detections of 4 random
//! frames; then every sampler runs on that grounding.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use sm_grounding::{LabelMapper, LexicalGrounder, LexicalParams, MiniLm};
use sm_sampler::{bench_sampler, load_scene, BenchConfig, BenchScene, Detector, OracleDetector};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = BenchConfig::default();
    let mut dirs: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--min-pixels" => cfg.min_pixels = args.next().ok_or("--min-pixels N")?.parse()?,
            "--fraction" => cfg.scored_fraction = Some(args.next().ok_or("--fraction F")?.parse()?),
            "--seeds" => cfg.seeds = (0..args.next().ok_or("--seeds N")?.parse::<u64>()?).collect(),
            "--w-target" => cfg.params.w_target = args.next().ok_or("--w-target W")?.parse()?,
            "--w-cue" => cfg.params.w_cue = args.next().ok_or("--w-cue W")?.parse()?,
            "--targets-only" => std::env::set_var("SM_BENCH_TARGETS_ONLY", "1"),
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    let targets_only = std::env::var("SM_BENCH_TARGETS_ONLY").is_ok();
    let mut scenes = Vec::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut used = 0usize;
    for dir in &dirs {
        if !dir.join("gt/visibility.json").exists() {
            eprintln!("skipping {} (no gt/visibility.json)", dir.display());
            continue;
        }
        used += 1;
        let scene = load_scene(dir, cfg.params.window, 8)?;
        let mapper = LabelMapper::new(MiniLm::load()?, scene.labels.clone(), &[])?;
        let mut grounder = LexicalGrounder::new(mapper, LexicalParams::default());
        let mut oracle = OracleDetector {
            visibility: scene.visibility.clone(),
            min_pixels: cfg.min_pixels,
        };
        for q in &scene.questions {
            let n = scene.visibility.len();
            let sampled: Vec<usize> = (0..4).map(|_| rng.random_range(0..n)).collect();
            let dets = oracle.detect(&sampled)?;
            let mut g = grounder.ground(&q.question, &dets)?.grounding;
            if targets_only {
                g.cues.clear();
            }
            if g.targets.is_empty() && g.cues.is_empty() {
                continue;
            }
            scenes.push(BenchScene {
                name: q.id.clone(),
                visibility: scene.visibility.clone(),
                grounding: g,
                similarity: scene.similarity.clone(),
                fps: scene.fps,
            });
        }
    }
    let report = bench_sampler(&scenes, &cfg)?;
    let mut json = serde_json::to_value(&report)?;
    json["scene_dirs"] = serde_json::json!(used);
    json["questions"] = serde_json::json!(scenes.len());
    json["min_pixels"] = serde_json::json!(cfg.min_pixels);
    json["cues"] = serde_json::json!(!targets_only);
    json["w_target"] = serde_json::json!(cfg.params.w_target);
    json["w_cue"] = serde_json::json!(cfg.params.w_cue);
    json["scored_fraction_asked"] = serde_json::json!(cfg.scored_fraction);
    println!("{}", serde_json::to_string_pretty(&json)?);
    Ok(())
}
