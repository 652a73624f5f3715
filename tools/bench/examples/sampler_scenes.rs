//! `bench sampler` on rendered scenes with the oracle detector (what `smrun bench sampler`
//! runs, see [`sm_bench::sampler_dirs::bench_scene_dirs`]):
//! `cargo run --release -p sm-sampler --example bench_scenes -- [--min-pixels N]
//! [--fraction F] [--seeds N] [--w-target W] [--w-cue W] [--targets-only] [--explore E]
//! [--gap G] [--mask true|false] [--drop true|false] [--promote true|false] [--gamma G] [--nms R] [--budget B] [--ablation]
//! SCENE_DIR...` prints the JSON report.

use std::path::PathBuf;

use sm_bench::sampler_dirs::{bench_scene_dirs, SceneBenchOptions};
use sm_sampler::BenchConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = BenchConfig::default();
    let mut options = SceneBenchOptions::default();
    let mut dirs: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--min-pixels" => cfg.min_pixels = args.next().ok_or("--min-pixels N")?.parse()?,
            "--fraction" => cfg.scored_fraction = Some(args.next().ok_or("--fraction F")?.parse()?),
            "--seeds" => cfg.seeds = (0..args.next().ok_or("--seeds N")?.parse::<u64>()?).collect(),
            "--w-target" => cfg.params.w_target = args.next().ok_or("--w-target W")?.parse()?,
            "--w-cue" => cfg.params.w_cue = args.next().ok_or("--w-cue W")?.parse()?,
            "--targets-only" => options.targets_only = true,
            "--explore" => cfg.params.explore = args.next().ok_or("--explore E")?.parse()?,
            "--gap" => cfg.params.min_gap = args.next().ok_or("--gap G")?.parse()?,
            "--mask" => cfg.params.mask_selected = args.next().ok_or("--mask B")?.parse()?,
            "--drop" => cfg.params.drop_scored_misses = args.next().ok_or("--drop B")?.parse()?,
            "--promote" => cfg.params.promote_cues = args.next().ok_or("--promote B")?.parse()?,
            "--gamma" => cfg.params.gamma = args.next().ok_or("--gamma G")?.parse()?,
            "--nms" => cfg.nms_radius = args.next().ok_or("--nms R")?.parse()?,
            "--budget" => cfg.budget = args.next().ok_or("--budget B")?.parse()?,
            "--ablation" => cfg.variants = sm_sampler::eval::ablation_variants(),
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    let report = bench_scene_dirs(&dirs, &cfg, &options)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
