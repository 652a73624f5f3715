//! Why does the iterative search miss relevant frames? Per question of rendered scenes, with
//! the oracle detector: relevant frames (target vs cue-only), their runs (segments), what
//! the search scored (hits, frames scored although already at `S ≥ γ`), what it selected,
//! which segments it never reached, and the recall of target vs cue-only frames.
//!
//! Flags apply in order, on top of the defaults (`--paper` first for the paper's rule):
//! `cargo run --release -p sm-sampler --example diagnose -- [--fraction F] [--paper] [--mask] [--no-gap]
//! [--explore E] [--gap G] [--drop-misses] [--w-cue W] [--w-target W] [--window R]
//! [--band-k K] [--iterations I] [--seeds N] [--per-question] SCENE_DIR...`

use std::collections::BTreeSet;
use std::path::PathBuf;

use sm_bench::sampler_dirs::{ground_scene_dirs, SceneBenchOptions};
use sm_sampler::{
    precision_recall_f1, relevant_frames, uniform_positions, BenchConfig, IterativeParams,
    IterativeSearch, OracleDetector, PrecomputedSimilarity,
};

fn runs(set: &BTreeSet<usize>) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for &i in set {
        match out.last_mut() {
            Some((_, end)) if *end + 1 == i => *end = i,
            _ => out.push((i, i)),
        }
    }
    out
}

#[derive(Default)]
struct Sum {
    n: f64,
    relevant: f64,
    target_rel: f64,
    segments: f64,
    segments_missed: f64,
    missed_frames_in_missed_segments: f64,
    scored: f64,
    hits: f64,
    wasted: f64,
    selected: f64,
    tp: f64,
    target_tp: f64,
    cue_tp: f64,
    cue_only_rel: f64,
    cue_hits_below_gamma: f64,
    mean_sim: f64,
    f1: f64,
    uniform_f1: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = BenchConfig {
        min_pixels: 1000,
        ..BenchConfig::default()
    };
    let mut dirs = Vec::new();
    let mut per_question = false;
    let mut seeds = 3u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--fraction" => cfg.scored_fraction = Some(args.next().ok_or("F")?.parse()?),
            "--paper" => cfg.params = IterativeParams::paper(),
            "--mask" => cfg.params.mask_selected = true,
            "--no-gap" => cfg.params.min_gap = 1,
            "--explore" => cfg.params.explore = args.next().ok_or("E")?.parse()?,
            "--gap" => cfg.params.min_gap = args.next().ok_or("G")?.parse()?,
            "--drop-misses" => cfg.params.drop_scored_misses = true,
            "--w-cue" => cfg.params.w_cue = args.next().ok_or("W")?.parse()?,
            "--w-target" => cfg.params.w_target = args.next().ok_or("W")?.parse()?,
            "--window" => cfg.params.window = args.next().ok_or("R")?.parse()?,
            "--band-k" => cfg.params.band_k = args.next().ok_or("K")?.parse()?,
            "--iterations" => cfg.params.iterations = args.next().ok_or("I")?.parse()?,
            "--seeds" => seeds = args.next().ok_or("N")?.parse()?,
            "--per-question" => per_question = true,
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    let grounded = ground_scene_dirs(&dirs, &cfg, &SceneBenchOptions::default())?;
    let mut sum = Sum::default();
    for scene in &grounded.scenes {
        let len = scene.visibility.len();
        let relevant = relevant_frames(&scene.visibility, &scene.grounding, cfg.min_pixels);
        let targets_only = sm_messages::Grounding {
            targets: scene.grounding.targets.clone(),
            cues: vec![],
        };
        let target_rel = relevant_frames(&scene.visibility, &targets_only, cfg.min_pixels);
        let cue_only: BTreeSet<usize> = relevant.difference(&target_rel).copied().collect();
        let segs = runs(&relevant);
        let mut params: IterativeParams = cfg.params.clone();
        if let Some(f) = cfg.scored_fraction {
            params.batch = IterativeParams::batch_for_fraction(len, params.iterations, f);
        }
        for seed in 0..seeds {
            params.seed = seed;
            let mut oracle = OracleDetector {
                visibility: scene.visibility.clone(),
                min_pixels: cfg.min_pixels,
            };
            let mut sim = PrecomputedSimilarity(scene.similarity.clone());
            let mut search = IterativeSearch::new(len, &scene.grounding, params.clone())?;
            let mut wasted = 0usize;
            loop {
                let before = search.scores().to_vec();
                let n_before = search.scored().len();
                if !search.step(&mut oracle, &mut sim)? {
                    break;
                }
                wasted += search.scored()[n_before..]
                    .iter()
                    .filter(|&&i| before[i] >= params.gamma)
                    .count();
            }
            let out = search.outcome();
            let sel: BTreeSet<usize> = out.selected.iter().copied().collect();
            let hits: Vec<usize> = out
                .scored
                .iter()
                .copied()
                .filter(|i| relevant.contains(i))
                .collect();
            let tp = sel.intersection(&relevant).count();
            let missed_segs: Vec<&(usize, usize)> = segs
                .iter()
                .filter(|(a, b)| !(*a..=*b).any(|i| sel.contains(&i)))
                .collect();
            let cue_hits_below = hits
                .iter()
                .filter(|i| cue_only.contains(i) && out.scores[**i] < params.gamma)
                .count();
            let mean_sim = scene.similarity.iter().sum::<f64>() / len as f64;
            sum.n += 1.0;
            sum.relevant += relevant.len() as f64;
            sum.target_rel += target_rel.len() as f64;
            sum.cue_only_rel += cue_only.len() as f64;
            sum.segments += segs.len() as f64;
            sum.segments_missed += missed_segs.len() as f64;
            sum.missed_frames_in_missed_segments +=
                missed_segs.iter().map(|(a, b)| b - a + 1).sum::<usize>() as f64;
            sum.scored += out.scored.len() as f64;
            sum.hits += hits.len() as f64;
            sum.wasted += wasted as f64;
            sum.selected += sel.len() as f64;
            sum.tp += tp as f64;
            sum.target_tp += sel.intersection(&target_rel).count() as f64;
            sum.cue_tp += sel.intersection(&cue_only).count() as f64;
            sum.cue_hits_below_gamma += cue_hits_below as f64;
            sum.mean_sim += mean_sim;
            let (_, _, f1) = precision_recall_f1(&out.selected, &relevant);
            let uni = uniform_positions(len, sel.len().max(1));
            let (_, _, uf1) = precision_recall_f1(&uni, &relevant);
            sum.f1 += f1;
            sum.uniform_f1 += uf1;
            if per_question && seed == 0 {
                println!(
                    "{:<24} rel {:>3} (tgt {:>3}) segs {:>2} missed {:>2} | scored {:>3} hits {:>3} wasted {:>3} | sel {:>3} tp {:>3} R {:.2} | targets {:?} cues {:?}",
                    scene.name,
                    relevant.len(),
                    target_rel.len(),
                    segs.len(),
                    missed_segs.len(),
                    out.scored.len(),
                    hits.len(),
                    wasted,
                    sel.len(),
                    tp,
                    tp as f64 / relevant.len().max(1) as f64,
                    scene.grounding.targets.iter().map(|t| (&t.label, (t.weight * 100.0).round() / 100.0)).collect::<Vec<_>>(),
                    scene.grounding.cues.iter().map(|t| (&t.label, (t.weight * 100.0).round() / 100.0)).collect::<Vec<_>>(),
                );
            }
        }
    }
    let n = sum.n.max(1.0);
    println!(
        "questions×seeds {} | relevant {:.1} (target {:.1}, cue-only {:.1}) segments {:.2} never reached {:.2} ({:.1} frames)",
        sum.n,
        sum.relevant / n,
        sum.target_rel / n,
        sum.cue_only_rel / n,
        sum.segments / n,
        sum.segments_missed / n,
        sum.missed_frames_in_missed_segments / n
    );
    println!(
        "scored {:.1}: hits {:.1}, already >= gamma when scored {:.1}; cue-only hits left below gamma {:.1}",
        sum.scored / n,
        sum.hits / n,
        sum.wasted / n,
        sum.cue_hits_below_gamma / n
    );
    println!(
        "selected {:.1}: true {:.1} | recall {:.3} (target frames {:.3}, cue-only frames {:.3}) precision {:.3} | mean window similarity {:.2}",
        sum.selected / n,
        sum.tp / n,
        sum.tp / sum.relevant.max(1.0),
        sum.target_tp / sum.target_rel.max(1.0),
        sum.cue_tp / sum.cue_only_rel.max(1.0),
        sum.tp / sum.selected.max(1.0),
        sum.mean_sim / n
    );
    println!(
        "F1 {:.3} | uniform at the same size {:.3} | gap {:.3}",
        sum.f1 / n,
        sum.uniform_f1 / n,
        (sum.f1 - sum.uniform_f1) / n
    );
    Ok(())
}
