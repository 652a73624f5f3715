//! Prints the windowed histogram similarity of a rendered scene (quantiles), to see what
//! kernel widths Eq. 1 gives there: `cargo run --release -p sm-sampler --example
//! scene_similarity -- SCENE_DIR [BINS]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("SCENE_DIR")?;
    let bins: usize = args.next().map(|b| b.parse()).transpose()?.unwrap_or(8);
    let scene = sm_sampler::load_scene(std::path::Path::new(&dir), 3, bins)?;
    let mut s = scene.similarity.clone();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| s[((s.len() - 1) as f64 * p) as usize];
    let b = sm_sampler::SigmaBounds::new(3, 2.0);
    println!(
        "{}",
        serde_json::json!({
            "scene": scene.name, "frames": s.len(), "bins": bins,
            "similarity": {"p10": q(0.1), "p50": q(0.5), "p90": q(0.9)},
            "sigma": {"p10": b.sigma(q(0.1)), "p50": b.sigma(q(0.5)), "p90": b.sigma(q(0.9))},
        })
    );
    Ok(())
}
