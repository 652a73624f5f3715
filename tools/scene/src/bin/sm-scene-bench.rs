//! Renderer benchmark and batch renderer.
//!
//! `sm-scene-bench [--frames N] [--width W --height H] [--images DIR]` renders N frames of a
//! random layout in memory (no disk) on one thread and prints JSON timings.
//! `sm-scene-bench --vsibench META.json --count K --frames N --out DIR [--images DIR]`
//! renders the first K VSI-Bench layouts into DIR/<scene_id> and prints a JSON line each.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use sm_scene::layout::SceneModel;
use sm_scene::render::{render_scene, RenderOptions, Renderer};
use sm_scene::sensor::{simulate, SensorModel};
use sm_scene::texture::Photos;
use sm_scene::trajectory::plan_walk;
use sm_scene::{random_layout, Camera};

struct Args {
    frames: usize,
    width: u32,
    height: u32,
    images: PathBuf,
    vsibench: Option<PathBuf>,
    count: usize,
    out: Option<PathBuf>,
    seed: u64,
}

fn parse_args() -> Result<Args> {
    let mut a = Args {
        frames: 100,
        width: 640,
        height: 480,
        images: PathBuf::from("data/images"),
        vsibench: None,
        count: 20,
        out: None,
        seed: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut val = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--frames" => a.frames = val()?.parse().context("--frames")?,
            "--width" => a.width = val()?.parse().context("--width")?,
            "--height" => a.height = val()?.parse().context("--height")?,
            "--images" => a.images = PathBuf::from(val()?),
            "--vsibench" => a.vsibench = Some(PathBuf::from(val()?)),
            "--count" => a.count = val()?.parse().context("--count")?,
            "--out" => a.out = Some(PathBuf::from(val()?)),
            "--seed" => a.seed = val()?.parse().context("--seed")?,
            other => bail!("unknown argument {other}"),
        }
    }
    Ok(a)
}

fn main() -> Result<()> {
    let args = parse_args()?;
    if let Some(meta) = &args.vsibench {
        let out = args.out.clone().context("--vsibench needs --out")?;
        let scenes = sm_memory::vsibench::load(meta)
            .with_context(|| format!("loading {}", meta.display()))?;
        let started = Instant::now();
        let mut frames = 0;
        for (id, layout) in scenes.iter().take(args.count) {
            let opts = RenderOptions {
                frames: args.frames,
                seed: args.seed,
                width: args.width,
                height: args.height,
                images_dir: args.images.clone(),
                name: id.clone(),
                source: format!("vsibench:{}#{id}", meta.display()),
                ..RenderOptions::default()
            };
            let s = render_scene(layout, &opts, &out.join(id))
                .with_context(|| format!("rendering scene {id}"))?;
            frames += s.frames;
            let min_frames = s.frames_per_object.iter().map(|e| e.1).min().unwrap_or(0);
            println!(
                "{}",
                serde_json::json!({
                    "scene": id, "frames": s.frames, "objects": s.objects,
                    "min_frames_per_object": min_frames,
                    "frames_without_objects": s.frames_without_objects,
                    "questions": s.questions, "walk_m": s.walk_length_m, "fps_video": s.fps,
                    "render_s": s.render_s, "total_s": s.total_s,
                })
            );
        }
        let secs = started.elapsed().as_secs_f64();
        println!(
            "{}",
            serde_json::json!({"scenes": args.count.min(scenes.len()), "frames": frames, "seconds": secs, "frames_per_s": frames as f64 / secs})
        );
        return Ok(());
    }

    // In-memory benchmark.
    let layout = random_layout(args.seed);
    let model = SceneModel::from_layout(&layout)?;
    let photos = Photos::load(&args.images)
        .with_context(|| format!("photos in {}", args.images.display()))?;
    let camera = Camera::default_for(args.width, args.height);
    let t_setup = Instant::now();
    let renderer = Renderer::new(&model, &photos, camera, 1.0, args.seed);
    let setup_s = t_setup.elapsed().as_secs_f64();
    let t_walk = Instant::now();
    let walk = plan_walk(&model, &renderer.faces, &camera, args.frames, args.seed);
    let walk_s = t_walk.elapsed().as_secs_f64();
    let mut raster = renderer.raster();
    let sensor = SensorModel::default();
    let (mut render_s, mut sensor_s) = (0.0, 0.0);
    let mut checksum = 0u64;
    for (i, pose) in walk.world_from_camera.iter().enumerate() {
        let t0 = Instant::now();
        let view = renderer.render(pose, &mut raster);
        let t1 = Instant::now();
        let depth = simulate(
            &view.depth,
            args.width as usize,
            camera.fx,
            &sensor,
            i as u64,
        );
        let t2 = Instant::now();
        render_s += (t1 - t0).as_secs_f64();
        sensor_s += (t2 - t1).as_secs_f64();
        checksum = checksum.wrapping_add(
            view.rgb.as_raw().iter().map(|v| *v as u64).sum::<u64>()
                + depth.iter().filter(|d| **d > 0.0).count() as u64,
        );
    }
    let n = walk.world_from_camera.len() as f64;
    println!(
        "{}",
        serde_json::json!({
            "benchmark": "sm-scene render (one thread, in memory)",
            "width": args.width, "height": args.height, "frames": n,
            "faces": renderer.faces.len(), "objects": model.objects.len(),
            "setup_s": setup_s, "walk_plan_s": walk_s,
            "render_ms_per_frame": 1000.0 * render_s / n,
            "sensor_ms_per_frame": 1000.0 * sensor_s / n,
            "frames_per_s": n / (render_s + sensor_s),
            "checksum": checksum,
        })
    );
    Ok(())
}
