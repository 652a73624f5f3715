//! Hierarchical filter vs SSIM on every frame, on the PNG frames of rendered scenes or on a
//! simulated 30 fps hand-held pan over photographs (`--pan`: 1-2 px per frame over
//! data/images, one cut per photograph):
//! `cargo run --release -p sm-filter --example bench_filter -- [--ssim-side N] [--pan] [SCENE_DIR...]`
//! prints JSON (per sequence and the total).

use std::path::Path;

use sm_filter::{compare_timings, FilterParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut params = FilterParams::default();
    let mut sequences: Vec<(String, Vec<image::RgbImage>)> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--ssim-side" => params.ssim_side = args.next().ok_or("--ssim-side N")?.parse()?,
            "--pan" => sequences.push(("pan".into(), pan()?)),
            dir => {
                let mut paths: Vec<_> = std::fs::read_dir(Path::new(dir).join("frames"))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "png"))
                    .collect();
                paths.sort();
                let images: Vec<image::RgbImage> = paths
                    .iter()
                    .map(|p| image::open(p).map(|i| i.to_rgb8()))
                    .collect::<Result<_, _>>()?;
                sequences.push((dir.to_string(), images));
            }
        }
    }
    let mut rows = Vec::new();
    let (mut hier, mut every, mut frames, mut kept_h, mut kept_e) = (0.0, 0.0, 0usize, 0.0, 0.0);
    for (dir, images) in &sequences {
        let refs: Vec<(u32, u32, &[u8])> = images
            .iter()
            .map(|i| (i.width(), i.height(), i.as_raw().as_slice()))
            .collect();
        let t = compare_timings(&refs, &params)?;
        hier += t.hierarchical_ms;
        every += t.ssim_every_frame_ms;
        frames += t.frames;
        kept_h += t.hierarchical_kept_fraction * t.frames as f64;
        kept_e += t.ssim_every_frame_kept_fraction * t.frames as f64;
        rows.push(serde_json::json!({"scene": dir, "timings": t}));
    }
    let n = frames.max(1) as f64;
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "params": format!("{params:?}"),
            "scenes": rows,
            "total": {
                "frames": frames,
                "hierarchical_ms": hier,
                "ssim_every_frame_ms": every,
                "time_saved_fraction": if every > 0.0 { 1.0 - hier / every } else { 0.0 },
                "hierarchical_kept_fraction": kept_h / n,
                "ssim_every_frame_kept_fraction": kept_e / n,
            }
        }))?
    );
    Ok(())
}

/// 30 fps-like pans: 320 × 240 windows moving 1-2 px per frame across each photograph.
fn pan() -> Result<Vec<image::RgbImage>, Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/images");
    let mut out = Vec::new();
    for name in [
        "motorcycle_left.png",
        "coffee.png",
        "astronaut.png",
        "chelsea.png",
    ] {
        let img = image::open(root.join(name))?.to_rgb8();
        let span = img.width().saturating_sub(320);
        let mut x = 0u32;
        let mut k = 0u32;
        while x <= span && k < 120 {
            out.push(image::imageops::crop_imm(&img, x, (k / 4) % 20, 320, 240).to_image());
            x += 1 + k % 2;
            k += 1;
        }
    }
    Ok(out)
}
