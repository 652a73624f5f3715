use sm_align::bench::{OracleMatcher, PairMatcher};
use sm_align::scene_input::{load_bench_scene, SceneInputOptions};
use sm_align::*;
use sm_scene::render::{render_scene, RenderOptions};
use sm_scene::{random_layout, SceneDir};
use std::path::PathBuf;

#[test]
fn debug_edges() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let opts = RenderOptions {
        frames: 48,
        seed: 3,
        width: 160,
        height: 120,
        images_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images"),
        texture_detail: 0.05,
        name: "align-test".into(),
        questions: false,
        ..RenderOptions::default()
    };
    render_scene(&random_layout(3), &opts, tmp.path()).expect("render");
    let dir = SceneDir::open(tmp.path()).expect("open");
    let key: Vec<usize> = (0..dir.len()).step_by(4).collect();
    let scene = load_bench_scene(&dir, &key, None, &SceneInputOptions::default()).expect("load");
    let mut m = OracleMatcher {
        stride_px: 4,
        noise_px: 0.5,
        seed: 1,
    };
    let n = scene.frames.len();
    let depths: Vec<DepthView> = scene
        .frames
        .iter()
        .map(|f| {
            DepthView::new(
                160,
                120,
                if std::env::var("GTD").is_ok() {
                    f.gt_depth.as_deref().unwrap()
                } else {
                    &f.depth
                },
            )
            .unwrap()
        })
        .collect();
    let boxes: Vec<Vec<[f32; 4]>> = scene
        .frames
        .iter()
        .map(|f| f.objects.iter().map(|o| o.bbox).collect())
        .collect();
    for f in &scene.frames {
        eprintln!(
            "frame {} objects {:?}",
            f.index,
            f.objects
                .iter()
                .map(|o| (o.label.clone(), o.points_in_camera.len()))
                .collect::<Vec<_>>()
        );
    }
    for noise in [DepthNoise::STRUCTURED_LIGHT, DepthNoise::EXACT] {
        let params = PairParams {
            depth_noise: noise,
            ..PairParams::default()
        };
        for i in 0..n {
            for j in i + 1..n {
                let w = scene.similarity[i * n + j];
                if w < 0.05 {
                    continue;
                }
                let ms = m.matches(&scene, i, j).unwrap();
                let va = FrameView {
                    intrinsics: scene.frames[i].intrinsics,
                    depth: depths[i],
                    boxes: &boxes[i],
                };
                let vb = FrameView {
                    intrinsics: scene.frames[j].intrinsics,
                    depth: depths[j],
                    boxes: &boxes[j],
                };
                let truth = scene.frames[j].gt_world_from_camera.inverse()
                    * scene.frames[i].gt_world_from_camera;
                match align_pair(&va, &vb, &ms, &params) {
            Ok(p) => eprintln!("{i}-{j} w {w:.2} matches {} inl {}/{} rmse {:.3} boxf {} terr {:.3} rerr {:.2}", ms.len(), p.inliers, p.candidates, p.rmse_m, p.box_filtered,
              (p.b_from_a.translation.vector - truth.translation.vector).norm(), p.b_from_a.rotation.angle_to(&truth.rotation).to_degrees()),
            Err(e) => eprintln!("{i}-{j} w {w:.2} matches {} FAIL {e}", ms.len()),
        }
            }
        }
    }
}

#[test]
fn debug_fusion() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let opts = RenderOptions {
        frames: 48,
        seed: 3,
        width: 160,
        height: 120,
        images_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images"),
        texture_detail: 0.05,
        name: "align-test".into(),
        questions: false,
        ..RenderOptions::default()
    };
    render_scene(&random_layout(3), &opts, tmp.path()).expect("render");
    let dir = SceneDir::open(tmp.path()).expect("open");
    let key: Vec<usize> = (0..dir.len()).step_by(4).collect();
    let scene = load_bench_scene(&dir, &key, None, &SceneInputOptions::default()).expect("load");
    let root_from_world = scene.frames[0].gt_world_from_camera.inverse();
    let frames: Vec<FrameObjects> = scene
        .frames
        .iter()
        .map(|f| FrameObjects {
            index: f.index,
            intrinsics: f.intrinsics,
            depth: DepthView::new(160, 120, &f.depth).unwrap(),
            root_from_camera: Some(root_from_world * f.gt_world_from_camera),
            objects: f.objects.clone(),
        })
        .collect();
    let cams: Vec<_> = frames.iter().map(|f| f.root_from_camera.unwrap()).collect();
    let mean_up = sm_align::level::camera_mean_up(&cams).unwrap();
    let true_up = root_from_world.rotation * nalgebra::Vector3::z();
    eprintln!(
        "mean up {mean_up:?} true up {true_up:?} angle {:.1} deg",
        mean_up.angle(&true_up).to_degrees()
    );
    let pts = sm_align::level::sample_scene_points(&frames, 8, 3.0);
    let fp = sm_align::level::FloorParams {
        max_tilt_deg: 40.0,
        ..Default::default()
    };
    let plane = sm_align::level::fit_floor(&pts, &mean_up, &fp);
    eprintln!(
        "floor (40deg) {:?}",
        plane
            .as_ref()
            .map(|p| (p.normal, p.offset, p.inliers.len(), pts.len()))
    );
    let fusion = fuse_objects(&frames, &FusionParams::default()).unwrap();
    eprintln!("source {}", fusion.levelling.source);
    let memory = fusion.to_memory(0, "dbg");
    let world_from_memory =
        scene.frames[0].gt_world_from_camera * fusion.levelling.world_from_root.inverse();
    for o in &memory.objects {
        let c = world_from_memory * nalgebra::Point3::from(o.bbox.centre);
        eprintln!(
            "{} frames {:?} centre {:.2} {:.2} {:.2} size {:.2?}",
            o.label, o.frames_seen, c.x, c.y, c.z, o.bbox.size
        );
    }
    for g in &scene.gt_objects {
        eprintln!(
            "GT {} {:.2?} size {:.2?}",
            g.label, g.bbox.centre, g.bbox.size
        );
    }
}
