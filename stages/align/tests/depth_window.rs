//! Fitting each match's depth over a window of its surface, against the pixel under the
//! keypoint alone, on depth with structured-light noise (independent per pixel, σ ∝ z²).

use crate::common;

use common::{intrinsics, look_at, render, Noise, SceneBox, H, W};
use sm_align::oracle::{oracle_matches, OracleFrame};
use sm_align::{align_pair, DepthNoise, DepthView, FrameView, PairParams};

fn room() -> Vec<SceneBox> {
    vec![
        SceneBox {
            id: 1,
            label: "sofa",
            lo: [-1.5, 2.0, 0.0],
            hi: [0.5, 3.0, 0.8],
        },
        SceneBox {
            id: 2,
            label: "table",
            lo: [0.8, 1.2, 0.0],
            hi: [1.6, 2.0, 0.75],
        },
        SceneBox {
            id: 3,
            label: "cabinet",
            lo: [-2.2, 0.5, 0.0],
            hi: [-1.6, 1.3, 1.8],
        },
        SceneBox {
            id: 4,
            label: "wall",
            lo: [-3.0, 3.5, 0.0],
            hi: [3.0, 3.7, 2.5],
        },
    ]
}

/// Structured-light depth: exact depth plus N(0, (k·z²)²) per pixel.
fn noisy(depth: &[f32], k: f64, seed: u64) -> Vec<f32> {
    let mut rng = Noise(seed);
    depth
        .iter()
        .map(|&z| {
            if z <= 0.0 {
                return 0.0;
            }
            let z = f64::from(z);
            (z + rng.gauss() * k * z * z).max(0.05) as f32
        })
        .collect()
}

#[test]
fn a_fitted_depth_follows_a_slanted_surface_and_keeps_to_its_side_of_an_edge() {
    let (w, h) = (20usize, 12usize);
    // A floor-like slope (z = 2 + 0.01·x + 0.02·y) with a near object over columns 10..
    let exact: Vec<f32> = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            if x >= 10.0 {
                1.0
            } else {
                (2.0 + 0.01 * x + 0.02 * y) as f32
            }
        })
        .collect();
    let view = DepthView::new(w as u32, h as u32, &exact).expect("view");
    let gate = |z: f64| 3.0 * DepthNoise::STRUCTURED_LIGHT.sigma(z);
    // Noise-free slope, sub-pixel position: the plane is exact.
    let f = view.sample_fitted(4.3, 5.6, 3, gate).expect("fitted");
    assert!((f.z - (2.0 + 0.043 + 0.112)).abs() < 1e-5, "{f:?}");
    assert_eq!(f.pixels, 49);
    // Its gradient is the slope's, |(0.01, 0.02)| m per pixel; a lookup measures none.
    assert!(
        (f.gradient_m_per_px - 0.01f64.hypot(0.02)).abs() < 1e-6,
        "{f:?}"
    );
    assert_eq!(
        view.sample_fitted(4.3, 5.6, 0, gate)
            .map(|f| f.gradient_m_per_px),
        Some(0.0)
    );
    // Beside the edge the window keeps to the keypoint's own surface.
    let near = view.sample_fitted(10.0, 5.0, 3, gate).expect("fitted");
    assert!((near.z - 1.0).abs() < 1e-6 && near.pixels == 28, "{near:?}");
    let far = view.sample_fitted(9.0, 5.0, 3, gate).expect("fitted");
    assert!((far.z - 2.19).abs() < 1e-5 && far.pixels == 28, "{far:?}");
    // Radius 0 is the plain lookup; no depth stays no depth.
    assert_eq!(
        view.sample_fitted(4.3, 5.6, 0, gate).map(|f| f.z),
        view.sample(4.3, 5.6)
    );
    let mut holes = exact.clone();
    holes[5 * w + 4] = 0.0;
    let view = DepthView::new(w as u32, h as u32, &holes).expect("view");
    assert!(view.sample_fitted(4.0, 5.0, 3, gate).is_none());
}

#[test]
fn fitted_depths_average_away_per_pixel_noise() {
    let (w, h) = (64usize, 48usize);
    let exact: Vec<f32> = (0..w * h)
        .map(|i| (2.5 + 0.004 * (i % w) as f64) as f32)
        .collect();
    let noise = DepthNoise::STRUCTURED_LIGHT;
    let depth = noisy(&exact, noise.quad_per_m, 7);
    let view = DepthView::new(w as u32, h as u32, &depth).expect("view");
    let gate = |z: f64| 3.0 * noise.sigma(z);
    let (mut raw, mut fitted, mut n) = (0.0, 0.0, 0.0);
    for y in (5..h - 5).step_by(3) {
        for x in (5..w - 5).step_by(3) {
            let truth = 2.5 + 0.004 * x as f64;
            let r = view.sample(x as f64, y as f64).expect("raw");
            let f = view
                .sample_fitted(x as f64, y as f64, 3, gate)
                .expect("fitted");
            raw += (r - truth).powi(2);
            fitted += (f.z - truth).powi(2);
            n += 1.0;
        }
    }
    let (raw, fitted) = ((raw / n).sqrt(), (fitted / n).sqrt());
    // One pixel: σ(2.6 m) ≈ 6.8 cm. A 7x7 plane: about σ/√49 at its centre.
    assert!(raw > 0.05, "raw {raw}");
    assert!(fitted < 0.25 * raw, "raw {raw} fitted {fitted}");
}

#[test]
fn pairs_on_noisy_sensor_depth_align_better_with_fitted_depths() {
    let boxes = room();
    let k = intrinsics();
    let pose_a = look_at([0.3, -0.8, 1.4], [-0.3, 2.5, 0.6]);
    let pose_b = look_at([-0.6, -0.6, 1.3], [0.2, 2.6, 0.5]);
    let (da, _) = render(&pose_a, &boxes);
    let (db, _) = render(&pose_b, &boxes);
    let truth = pose_b.inverse() * pose_a;
    // A sensor three times noisier than the default model, so that depth rather than the
    // keypoints' pixel noise limits these small (96 x 72) frames, as it does at 3-4 m in
    // full-size ones.
    let noise = DepthNoise {
        quad_per_m: 0.03,
        ..DepthNoise::STRUCTURED_LIGHT
    };
    let (mut raw_rot, mut fit_rot) = (Vec::new(), Vec::new());
    for seed in 0..6u64 {
        let na = noisy(&da, noise.quad_per_m, 100 + seed);
        let nb = noisy(&db, noise.quad_per_m, 200 + seed);
        let (va, vb) = (
            DepthView::new(W, H, &na).expect("a"),
            DepthView::new(W, H, &nb).expect("b"),
        );
        // Matches come from the exact depth and true poses, so only the lifting is noisy.
        let oa = OracleFrame {
            intrinsics: k,
            depth: DepthView::new(W, H, &da).expect("a"),
            world_from_camera: pose_a,
        };
        let ob = OracleFrame {
            intrinsics: k,
            depth: DepthView::new(W, H, &db).expect("b"),
            world_from_camera: pose_b,
        };
        let matches: Vec<_> = oracle_matches(&oa, &ob, 6, 0.05, seed)
            .into_iter()
            .step_by(2)
            .collect();
        let frame = |depth| FrameView {
            intrinsics: k,
            depth,
            boxes: &[],
            rgb: None,
            labelled: &[],
        };
        let base = PairParams {
            depth_noise: noise,
            depth_window_px: 0,
            min_depth_consistency: 0.0,
            min_colour_consistency: 0.0,
            ..PairParams::default()
        };
        let windowed = PairParams {
            depth_window_px: 3,
            depth_window_noise: 0.25,
            ..base.clone()
        };
        for (params, errs) in [(&base, &mut raw_rot), (&windowed, &mut fit_rot)] {
            let fit = align_pair(&frame(va), &frame(vb), &matches, params).expect("aligned");
            errs.push(fit.b_from_a.rotation.angle_to(&truth.rotation).to_degrees());
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (raw, fitted) = (mean(&raw_rot), mean(&fit_rot));
    assert!(fitted < 0.6 * raw, "raw {raw_rot:?} fitted {fit_rot:?}");
    assert!(fitted < 0.5, "fitted {fit_rot:?}");
}

#[test]
fn a_fitted_match_on_a_slope_carries_its_keypoint_error_along_the_gradient() {
    let k = intrinsics();
    let (w, h) = (k.width as usize, k.height as usize);
    let slope: Vec<f32> = (0..w * h)
        .map(|i| (2.0 + 0.01 * (i % w) as f64 + 0.02 * (i / w) as f64) as f32)
        .collect();
    let flat = vec![2.5f32; w * h];
    let view = |depth| FrameView {
        intrinsics: k,
        depth,
        boxes: &[],
        rgb: None,
        labelled: &[],
    };
    let a = view(DepthView::new(W, H, &slope).expect("a"));
    let b = view(DepthView::new(W, H, &flat).expect("b"));
    let matches = [([30.2f32, 40.7], [50.5f32, 20.3], 0.9f32)];
    let noise = DepthNoise::STRUCTURED_LIGHT;
    let fitted = sm_align::pairwise::lift_matches_fitted(&a, &b, &matches, 3, &noise, 2.0);
    let [ea, eb] = fitted[0].extra_depth_sigma_m;
    assert!((ea - 2.0 * 0.01f64.hypot(0.02)).abs() < 1e-6, "{ea}");
    assert!(eb.abs() < 1e-9, "a level surface adds nothing: {eb}");
    // The pixel under the keypoint measures no slope, so nothing is added.
    let plain = sm_align::pairwise::lift_matches_fitted(&a, &b, &matches, 0, &noise, 2.0);
    assert_eq!(plain[0].extra_depth_sigma_m, [0.0, 0.0]);
}
