//! Pairwise RANSAC/Kabsch, Kruskal, path composition, outlier isolation, ATE and the
//! revisit drift comparison between `align.mst` and `align.sequential`.

use crate::common;

use common::{look_at, Noise};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sm_align::error::PairFailure;
use sm_align::pairwise::{ransac_rigid, ransac_rigid_with_focal, Correspondence};
use sm_align::tree::{
    compose_from_root, maximum_spanning_forest, select_root, AlignedEdge, WeightedEdge,
};
use sm_align::{
    align_mst, align_sequential, camera_centre_ate, MstParams, PairAlignment, PairParams,
};

fn iso(t: [f64; 3], axis_angle: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(Vector3::from(axis_angle)),
    )
}

fn rot_err_deg(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation).to_degrees()
}

fn trans_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

fn exact_params() -> PairParams {
    PairParams {
        depth_noise: sm_align::DepthNoise::EXACT,
        ..PairParams::default()
    }
}

#[test]
fn ransac_kabsch_recovers_transform_with_30_percent_outliers() {
    let truth = iso([0.4, -0.2, 1.1], [0.1, 0.5, -0.2]);
    let mut rng = Noise(7);
    let n = 200;
    let mut corr = Vec::new();
    let mut outliers = 0;
    for i in 0..n {
        let a = Point3::new(
            rng.unit() * 2.0 - 1.0,
            rng.unit() * 1.5 - 0.75,
            1.0 + rng.unit() * 2.0,
        );
        let b = if i % 10 < 3 {
            outliers += 1;
            Point3::new(
                rng.unit() * 4.0 - 2.0,
                rng.unit() * 4.0 - 2.0,
                rng.unit() * 4.0,
            )
        } else {
            truth * a + rng.vec3(0.005)
        };
        corr.push(Correspondence::new(a, b, 1.0));
    }
    assert_eq!(outliers, 60);
    let out = ransac_rigid(&corr, &exact_params()).expect("alignment");
    assert!(
        rot_err_deg(&out.b_from_a, &truth) < 0.5,
        "rotation error {}",
        rot_err_deg(&out.b_from_a, &truth)
    );
    assert!(
        trans_err(&out.b_from_a, &truth) < 0.01,
        "translation error {}",
        trans_err(&out.b_from_a, &truth)
    );
    assert!(
        (135..=150).contains(&out.inliers),
        "inliers {}",
        out.inliers
    );
    assert!(out.rmse_m < 0.015, "rmse {}", out.rmse_m);
    // Deterministic: the same seed gives the same answer.
    let again = ransac_rigid(&corr, &exact_params()).expect("alignment");
    assert_eq!(out, again);
}

#[test]
fn ransac_refuses_random_and_degenerate_input() {
    let mut rng = Noise(3);
    let random: Vec<_> = (0..60)
        .map(|_| {
            Correspondence::new(
                Point3::new(rng.unit() * 3.0, rng.unit() * 3.0, rng.unit() * 3.0),
                Point3::new(rng.unit() * 3.0, rng.unit() * 3.0, rng.unit() * 3.0),
                1.0,
            )
        })
        .collect();
    assert!(matches!(
        ransac_rigid(&random, &PairParams::default()),
        Err(PairFailure::TooFewInliers { .. })
    ));
    let truth = iso([0.1, 0.0, 0.2], [0.0, 0.3, 0.0]);
    let line: Vec<_> = (0..40)
        .map(|i| {
            let a = Point3::new(0.05 * i as f64, 0.0, 2.0);
            Correspondence::new(a, truth * a, 1.0)
        })
        .collect();
    assert!(matches!(
        ransac_rigid(&line, &PairParams::default()),
        Err(PairFailure::Degenerate(_))
    ));
    let few: Vec<_> = random[..5].to_vec();
    assert!(matches!(
        ransac_rigid(&few, &PairParams::default()),
        Err(PairFailure::TooFewMatches { .. })
    ));
}

#[test]
fn kruskal_maximum_tree_on_hand_built_graph() {
    // 0-1 0.9, 1-2 0.8, 0-2 0.85 (cycle: 1-2 must go), 2-3 0.3, 1-3 0.6, 3-4 0.7, 0-4 0.2
    let e = |a, b, weight| WeightedEdge { a, b, weight };
    let edges = [
        e(0, 1, 0.9),
        e(1, 2, 0.8),
        e(0, 2, 0.85),
        e(2, 3, 0.3),
        e(1, 3, 0.6),
        e(3, 4, 0.7),
        e(0, 4, 0.2),
    ];
    let tree = maximum_spanning_forest(5, &edges);
    let mut keys: Vec<(usize, usize)> = tree.iter().map(sm_align::tree::edge_key).collect();
    keys.sort();
    assert_eq!(keys, vec![(0, 1), (0, 2), (1, 3), (3, 4)]);
    let total: f64 = tree.iter().map(|e| e.weight).sum();
    assert!((total - 3.05).abs() < 1e-12);
    // A disconnected node stays out of the forest.
    let forest = maximum_spanning_forest(6, &edges);
    assert_eq!(forest.len(), 4);
    assert!(forest.iter().all(|e| e.a != 5 && e.b != 5));
}

#[test]
fn root_is_argmax_of_summed_similarity() {
    let s = [1.0, 0.2, 0.3, 0.2, 1.0, 0.9, 0.3, 0.9, 1.0];
    // sums: 0 -> 0.5, 1 -> 1.1, 2 -> 1.2
    assert_eq!(select_root(&s, 3).expect("root"), 2);
}

#[test]
fn composition_along_three_frame_chain_is_ordered_product() {
    // Chain 2 - 1 - 0 with root 0: root_from_2 = (0_from_1) * (1_from_2).
    let t10 = iso([1.0, 0.0, 0.2], [0.0, 0.6, 0.0]); // 0_from_1
    let t21 = iso([0.0, 0.5, 1.0], [0.4, 0.0, 0.1]); // 1_from_2
    let edges = [
        AlignedEdge {
            a: 1,
            b: 0,
            weight: 0.9,
            b_from_a: t10,
            inliers: 50,
            rmse_m: 0.01,
        },
        // Stored in the other direction: a = 1, b = 2, so b_from_a = 2_from_1.
        AlignedEdge {
            a: 1,
            b: 2,
            weight: 0.8,
            b_from_a: t21.inverse(),
            inliers: 50,
            rmse_m: 0.01,
        },
    ];
    let poses = compose_from_root(3, 0, &edges);
    let root_from_2 = poses[2].expect("frame 2 aligned");
    let expected = t10 * t21;
    assert!(
        trans_err(&root_from_2, &expected) < 1e-12 && rot_err_deg(&root_from_2, &expected) < 1e-9
    );
    let wrong = t21 * t10;
    assert!(
        trans_err(&root_from_2, &wrong) > 0.1,
        "order of multiplication must matter here"
    );
    // A point seen in frame 2 lands where chaining by hand puts it.
    let p = Point3::new(0.3, -0.2, 2.0);
    assert!((root_from_2 * p - t10 * (t21 * p)).norm() < 1e-12);
}

/// Exact pairwise transforms from true poses (`root_from_camera` per position).
fn exact(truth: &[Isometry3<f64>], a: usize, b: usize) -> PairAlignment {
    PairAlignment {
        b_from_a: truth[b].inverse() * truth[a],
        inliers: 100,
        candidates: 120,
        rmse_m: 0.01,
        box_filtered: true,
        icp: Default::default(),
        fit: Default::default(),
    }
}

#[test]
fn mst_recovers_exact_poses_and_drops_failed_pairs() {
    let truth: Vec<_> = (0..5)
        .map(|i| {
            iso(
                [i as f64 * 0.5, 0.0, 0.1 * i as f64],
                [0.0, 0.2 * i as f64, 0.0],
            )
        })
        .collect();
    let n = truth.len();
    let mut sim = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            sim[i * n + j] = 1.0 / (1.0 + (i as f64 - j as f64).abs());
        }
    }
    let frames: Vec<u64> = (0..n as u64).map(|i| 10 * i).collect();
    // The best pair (1, 2) fails, so the tree must route around it.
    let mut calls = Vec::new();
    let out = align_mst(&frames, &sim, &MstParams::default(), |a, b| {
        calls.push((a, b));
        if (a.min(b), a.max(b)) == (1, 2) {
            Err(PairFailure::TooFewInliers {
                inliers: 3,
                candidates: 40,
                needed: 10,
                min_ratio: 0.25,
            })
        } else {
            Ok(exact(&truth, a, b))
        }
    })
    .expect("align");
    assert_eq!(out.edges.len(), 4);
    assert!(out
        .edges
        .iter()
        .all(|e| (e.a.min(e.b), e.a.max(e.b)) != (1, 2)));
    assert!(out.unaligned.is_empty());
    let root_from_world = truth[out.root].inverse();
    for (i, t) in truth.iter().enumerate() {
        let want = root_from_world * t;
        let got = out.root_from_camera[i].expect("aligned");
        assert!(
            trans_err(&got, &want) < 1e-9 && rot_err_deg(&got, &want) < 1e-7,
            "frame {i}"
        );
    }
    // Lazy: no pair is attempted once its ends are connected.
    assert!(calls.len() < n * (n - 1) / 2, "{} calls", calls.len());
    let poses = out.poses();
    assert_eq!(poses.root, frames[out.root]);
    assert_eq!(poses.poses.len(), n);
    let tree = out.tree();
    assert_eq!(tree.edges.len(), 4);
    assert!(tree.edges.iter().all(|e| e.a % 10 == 0 && e.b % 10 == 0));
}

#[test]
fn frame_without_usable_edge_is_reported_not_guessed() {
    let truth: Vec<_> = (0..4)
        .map(|i| iso([i as f64, 0.0, 0.0], [0.0, 0.0, 0.0]))
        .collect();
    let sim = vec![0.5; 16];
    let out = align_mst(&[0, 1, 2, 3], &sim, &MstParams::default(), |a, b| {
        if a == 3 || b == 3 {
            Err(PairFailure::TooFewMatches {
                total: 2,
                kept: 2,
                needed: 12,
            })
        } else {
            Ok(exact(&truth, a, b))
        }
    })
    .expect("align");
    assert_eq!(out.unaligned, vec![3]);
    assert!(out.root_from_camera[3].is_none());
    assert_eq!(out.poses().unaligned, vec![3]);
    assert_eq!(out.poses().poses.len(), 3);
}

#[test]
fn outlier_frame_is_a_leaf_and_does_not_move_the_others() {
    // Six frames; chronologically the outlier (position 3) sits in the middle.
    let truth: Vec<_> = (0..6)
        .map(|i| {
            iso(
                [0.4 * i as f64, 0.05 * i as f64, 0.0],
                [0.0, 0.1 * i as f64, 0.0],
            )
        })
        .collect();
    let n = truth.len();
    let outlier = 3;
    let mut sim = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            sim[i * n + j] = if i == j {
                1.0
            } else if i == outlier || j == outlier {
                0.15 + 0.01 * (i + j) as f64
            } else {
                0.9 - 0.1 * (i as f64 - j as f64).abs()
            };
        }
    }
    let bad = iso([0.8, -0.5, 0.3], [0.3, -0.4, 0.2]);
    let align = |a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
        let mut p = exact(&truth, a, b);
        if a == outlier || b == outlier {
            p.b_from_a = bad * p.b_from_a; // a confidently wrong estimate
        }
        Ok(p)
    };
    let frames: Vec<u64> = (0..n as u64).collect();
    // The paper's tree (no triangle check) keeps the outlier, as a leaf.
    let paper = MstParams {
        verify_triangles: 0,
        ..MstParams::default()
    };
    let mst = align_mst(&frames, &sim, &paper, align).expect("mst");
    assert_ne!(mst.root, outlier);
    let degree = mst
        .edges
        .iter()
        .filter(|e| e.a == outlier || e.b == outlier)
        .count();
    assert_eq!(degree, 1, "outlier must be a leaf");
    let root_from_world = truth[mst.root].inverse();
    for i in (0..n).filter(|&i| i != outlier) {
        let want = root_from_world * truth[i];
        let got = mst.root_from_camera[i].expect("aligned");
        assert!(
            trans_err(&got, &want) < 1e-9,
            "frame {i} moved by the outlier"
        );
    }
    // The chronological chain passes through the outlier and carries its error onwards.
    let seq = align_sequential(&frames, &sim, align).expect("sequential");
    let root_from_world = truth[seq.root].inverse();
    let moved = (outlier + 1..n)
        .filter(|&i| {
            trans_err(
                &seq.root_from_camera[i].expect("aligned"),
                &(root_from_world * truth[i]),
            ) > 0.1
        })
        .count();
    assert_eq!(moved, n - outlier - 1);
}

#[test]
fn ate_of_known_perturbation() {
    // Eight cameras on a circle; radii alternately +d / -d. The best rigid alignment of such
    // a pattern is the identity (by symmetry), so the ATE is exactly d.
    let d = 0.07;
    let mut gt = Vec::new();
    let mut est = Vec::new();
    let global = iso([3.0, -1.0, 0.5], [0.2, -0.1, 0.9]);
    for i in 0..8 {
        let th = i as f64 * std::f64::consts::TAU / 8.0;
        let r = 2.0;
        let re = if i % 2 == 0 { r + d } else { r - d };
        let g = iso([r * th.cos(), r * th.sin(), 1.2], [0.0, 0.0, th]);
        let e = iso([re * th.cos(), re * th.sin(), 1.2], [0.0, 0.0, th]);
        gt.push((i as u64, g));
        est.push((i as u64, global * e));
    }
    let ate = camera_centre_ate(&est, &gt).expect("ate");
    assert_eq!(ate.matched, 8);
    assert!((ate.rmse_m - d).abs() < 1e-6, "ate {}", ate.rmse_m);
    let exact_copy: Vec<_> = gt.iter().map(|(i, g)| (*i, global * g)).collect();
    assert!(camera_centre_ate(&exact_copy, &gt).expect("ate").rmse_m < 1e-9);
    // Frames missing from the estimate are simply not matched.
    assert_eq!(camera_centre_ate(&est[..5], &gt).expect("ate").matched, 5);
}

/// Revisit trajectory: four passes back and forth along a 5 m wall, 6 stops per pass.
fn revisit_trajectory() -> Vec<Isometry3<f64>> {
    let mut poses = Vec::new();
    for pass in 0..4 {
        for s in 0..6 {
            let x = if pass % 2 == 0 { s } else { 5 - s } as f64;
            let y = 0.05 * pass as f64;
            poses.push(look_at(
                [x, y, 1.5],
                [x + 0.1 * (pass as f64 - 1.5), 3.0, 0.8],
            ));
        }
    }
    poses
}

#[test]
fn mst_beats_sequential_on_revisits() {
    let truth = revisit_trajectory();
    let n = truth.len();
    let centre = |i: usize| truth[i].translation.vector;
    let mut sim = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let dist = (centre(i) - centre(j)).norm();
            sim[i * n + j] = (-dist * dist / 2.0).exp();
        }
    }
    let frames: Vec<u64> = (0..n as u64).map(|i| 30 * i).collect();
    let gt: Vec<(u64, Isometry3<f64>)> =
        frames.iter().copied().zip(truth.iter().copied()).collect();
    let (mut mst_sum, mut seq_sum) = (0.0, 0.0);
    for seed in 0..5u64 {
        // Pairwise error grows with the baseline, as matching does (paper Fig. 10).
        let noisy = |rng: &mut Noise, a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
            let mut p = exact(&truth, a, b);
            let base = (centre(a) - centre(b)).norm();
            let rot = UnitQuaternion::from_scaled_axis(rng.vec3((0.2 + 1.0 * base).to_radians()));
            let tr = rng.vec3(0.003 + 0.02 * base);
            p.b_from_a = Isometry3::from_parts(Translation3::from(tr), rot) * p.b_from_a;
            Ok(p)
        };
        let mut rng = Noise(100 + seed);
        let mst = align_mst(&frames, &sim, &MstParams::default(), |a, b| {
            noisy(&mut rng, a, b)
        })
        .expect("mst");
        let mut rng = Noise(200 + seed);
        let seq = align_sequential(&frames, &sim, |a, b| noisy(&mut rng, a, b)).expect("seq");
        let m = camera_centre_ate(&mst.aligned(), &gt).expect("ate").rmse_m;
        let s = camera_centre_ate(&seq.aligned(), &gt).expect("ate").rmse_m;
        mst_sum += m;
        seq_sum += s;
    }
    let (m, s) = (mst_sum / 5.0, seq_sum / 5.0);
    eprintln!("revisit (24 frames, 5 seeds): mst ATE {m:.4} m, sequential ATE {s:.4} m");
    assert!(m <= 0.5 * s, "mst ATE {m:.4} m vs sequential {s:.4} m");
    assert!(m < 0.1, "mst ATE {m:.4} m");
}

#[test]
fn root_moves_to_largest_component_when_eq3_root_cannot_be_aligned() {
    // Frame 0 is the most similar to everyone (Eq. 3 root), but none of its pairs aligns.
    let truth: Vec<_> = (0..4)
        .map(|i| iso([i as f64, 0.0, 0.0], [0.0, 0.1 * i as f64, 0.0]))
        .collect();
    let mut sim = vec![0.5; 16];
    for j in 1..4 {
        sim[j] = 0.9;
        sim[j * 4] = 0.9;
    }
    assert_eq!(select_root(&sim, 4).expect("root"), 0);
    let out = align_mst(&[0, 1, 2, 3], &sim, &MstParams::default(), |a, b| {
        if a == 0 || b == 0 {
            Err(PairFailure::Degenerate("test".into()))
        } else {
            Ok(exact(&truth, a, b))
        }
    })
    .expect("align");
    assert_ne!(out.root, 0);
    assert_eq!(out.unaligned, vec![0]);
    assert_eq!(out.edges.len(), 2);
    let failures = out.attempts.iter().filter(|a| a.failure.is_some()).count();
    assert_eq!(failures, 3);
}

#[test]
fn task_boxes_keep_target_and_cue_labels() {
    use sm_messages::{Detection, Detections, Grounding, WeightedLabel};
    let det = |label: &str, x: f32| Detection {
        bbox: [x, 0.0, x + 10.0, 10.0],
        label: label.into(),
        score: 0.9,
    };
    let detections = Detections {
        index: 3,
        detections: vec![det("chair", 0.0), det("tv", 20.0), det("table", 40.0)],
        source: "detect.oracle".into(),
    };
    let wl = |l: &str| WeightedLabel {
        label: l.into(),
        phrase: l.into(),
        weight: 1.0,
    };
    let grounding = Grounding {
        targets: vec![wl("chair")],
        cues: vec![wl("table")],
    };
    let boxes = sm_align::pairwise::task_boxes(&detections, &grounding);
    assert_eq!(boxes, vec![[0.0, 0.0, 10.0, 10.0], [40.0, 0.0, 50.0, 10.0]]);
    let none = Grounding {
        targets: vec![],
        cues: vec![],
    };
    assert_eq!(sm_align::pairwise::task_boxes(&detections, &none).len(), 3);
}

/// The fit quality is whitened by the pair's own noise model: right matches with noise as
/// the model says score a mean squared Mahalanobis residual near χ²₃'s mean (3, less the
/// inlier gate's truncation), and the same count of matches bunched in a 20 cm patch pins
/// the rotation down far less than matches spread over the view, by the predicted standard
/// deviation and by the error actually made.
#[test]
fn fit_quality_is_whitened_and_predicts_rotation_uncertainty() {
    let truth = iso([0.2, -0.1, 0.3], [0.05, 0.3, -0.02]);
    let params = PairParams {
        depth_noise: sm_align::DepthNoise::EXACT,
        pixel_sigma_px: None,
        reprojection: None,
        ..PairParams::default()
    };
    let fit = |half_x: f64, half_y: f64, seed: u64| {
        let mut rng = Noise(seed);
        let corr: Vec<_> = (0..200)
            .map(|_| {
                let a = Point3::new(
                    half_x * (2.0 * rng.unit() - 1.0),
                    half_y * (2.0 * rng.unit() - 1.0),
                    2.0 + 0.1 * rng.unit(),
                );
                // Per axis as the isotropic model has it: both ends' depth error.
                let sigma = (2.0f64).sqrt() * params.depth_noise.sigma(a.z);
                let b = truth * a + rng.vec3(sigma);
                Correspondence::new(a, b, 1.0)
            })
            .collect();
        ransac_rigid(&corr, &params).expect("alignment")
    };
    let spread = fit(1.5, 0.8, 5);
    let bunched = fit(0.1, 0.1, 5);
    assert!(
        (1.5..3.2).contains(&spread.fit.mean_chi2),
        "mean chi2 {}",
        spread.fit.mean_chi2
    );
    assert!(
        bunched.fit.rotation_sigma_deg > 5.0 * spread.fit.rotation_sigma_deg,
        "bunched {} deg vs spread {} deg",
        bunched.fit.rotation_sigma_deg,
        spread.fit.rotation_sigma_deg
    );
    assert!(
        rot_err_deg(&bunched.b_from_a, &truth) > 2.0 * rot_err_deg(&spread.b_from_a, &truth),
        "errors: bunched {} deg, spread {} deg",
        rot_err_deg(&bunched.b_from_a, &truth),
        rot_err_deg(&spread.b_from_a, &truth)
    );
    for f in [&spread, &bunched] {
        assert!(
            rot_err_deg(&f.b_from_a, &truth) < 4.0 * f.fit.rotation_sigma_deg,
            "error {} deg beyond 4 predicted sigma {} deg",
            rot_err_deg(&f.b_from_a, &truth),
            f.fit.rotation_sigma_deg
        );
        assert!(f.fit.translation_sigma_m > 0.0 && f.fit.translation_sigma_m < 0.05);
    }
}

/// Far matches that are wrong by a sideways shift: the isotropic depth-noise threshold at
/// 3-4 m (tens of centimetres) takes them as inliers; the anisotropic model, which allows
/// depth error only along the viewing ray, refuses them.
#[test]
fn anisotropic_inliers_refuse_sideways_errors_that_depth_noise_would_excuse() {
    let truth = iso([0.3, 0.05, 0.4], [0.02, 0.35, 0.01]);
    let mut rng = Noise(11);
    let mut corr = Vec::new();
    let mut wrong = Vec::new();
    for i in 0..300 {
        let a = Point3::new(
            rng.unit() * 3.0 - 1.5,
            rng.unit() * 1.6 - 0.8,
            3.0 + rng.unit(),
        );
        let mut b = truth * a;
        // Depth noise along b's ray, as a structured-light sensor makes it.
        b *= 1.0 + 0.02 * (rng.unit() - 0.5);
        if i % 4 == 0 {
            // A wrong match on a look-alike surface 15 cm to the side.
            b += Vector3::new(0.15, 0.0, 0.0);
            wrong.push(corr.len());
        }
        corr.push(Correspondence::new(a, b, 1.0));
    }
    let params = PairParams {
        reprojection: None,
        ..PairParams::default()
    };
    let iso_fit = ransac_rigid(&corr, &params).expect("isotropic");
    let aniso_fit = ransac_rigid_with_focal(&corr, &params, Some(525.0)).expect("anisotropic");
    assert!(
        iso_fit.inliers as usize > 280,
        "isotropic takes the wrong matches: {} inliers",
        iso_fit.inliers
    );
    assert!(
        (aniso_fit.inliers as usize) < 300 - wrong.len() + 10,
        "anisotropic refuses them: {} inliers",
        aniso_fit.inliers
    );
    assert!(
        trans_err(&aniso_fit.b_from_a, &truth) < 0.5 * trans_err(&iso_fit.b_from_a, &truth),
        "anisotropic {} m vs isotropic {} m",
        trans_err(&aniso_fit.b_from_a, &truth),
        trans_err(&iso_fit.b_from_a, &truth)
    );
}

/// The pair of [`walk_with_a_most_similar_pair`] that is more similar than any other.
const MOST_SIMILAR: (usize, usize) = (1, 2);

/// Five key frames along a turning walk whose similarity falls with the index gap, except
/// for [`MOST_SIMILAR`]: `(world_from_camera, similarity)`.
fn walk_with_a_most_similar_pair() -> (Vec<Isometry3<f64>>, Vec<f64>) {
    let truth: Vec<_> = (0..5)
        .map(|i| {
            iso(
                [0.5 * i as f64, 0.1 * i as f64, 0.0],
                [0.0, 0.15 * i as f64, 0.0],
            )
        })
        .collect();
    let n = truth.len();
    let mut sim = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            sim[i * n + j] = if i == j {
                1.0
            } else {
                0.8 - 0.1 * (i as f64 - j as f64).abs()
            };
        }
    }
    let (x, y) = MOST_SIMILAR;
    sim[x * n + y] = 0.99;
    sim[y * n + x] = 0.99;
    (truth, sim)
}

/// The largest `error` of a tree's aligned poses against the truth, in the root's frame.
fn worst_error(
    mst: &sm_align::tree::Alignment,
    truth: &[Isometry3<f64>],
    error: fn(&Isometry3<f64>, &Isometry3<f64>) -> f64,
) -> f64 {
    let root_from_world = truth[mst.root].inverse();
    (0..truth.len())
        .map(|i| {
            error(
                &mst.root_from_camera[i].expect("aligned"),
                &(root_from_world * truth[i]),
            )
        })
        .fold(0.0, f64::max)
}

/// The most similar pair is confidently wrong (a symmetric room's look-alike wall turned by
/// 90 degrees). Without the triangle check it joins the tree first and moves its frame; with
/// it, the triangles through the other frames contradict it, it is refused, and the frame
/// joins through a correct pair instead.
#[test]
fn triangle_check_refuses_a_wrong_pair_the_tree_would_take_first() {
    let (truth, sim) = walk_with_a_most_similar_pair();
    let n = truth.len();
    let (x, y) = MOST_SIMILAR;
    let quarter_turn = iso([0.3, 0.0, 0.4], [0.0, std::f64::consts::FRAC_PI_2, 0.0]);
    let align = |a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
        let mut p = exact(&truth, a, b);
        if (a, b) == (x, y) || (a, b) == (y, x) {
            // Look-alike surfaces: confidently wrong, with less support than true overlap.
            p.b_from_a = quarter_turn * p.b_from_a;
            p.inliers /= 4;
        }
        Ok(p)
    };
    let frames: Vec<u64> = (0..n as u64).collect();
    let worst = |mst: &sm_align::tree::Alignment| worst_error(mst, &truth, trans_err);
    let paper = MstParams {
        verify_triangles: 0,
        ..MstParams::default()
    };
    let unchecked = align_mst(&frames, &sim, &paper, align).expect("mst");
    assert!(worst(&unchecked) > 0.3, "the wrong pair moves a frame");
    let checked = align_mst(&frames, &sim, &MstParams::default(), align).expect("mst");
    assert!(worst(&checked) < 1e-9, "worst error {}", worst(&checked));
    assert!(checked
        .attempts
        .iter()
        .any(|t| matches!(t.failure, Some(PairFailure::CycleInconsistent { .. }))));
    assert!(!checked
        .edges
        .iter()
        .any(|e| (e.a, e.b) == (x, y) || (e.a, e.b) == (y, x)));
}

/// The most similar pair's inliers leave its rotation loose (bunched on one object) and it
/// is 4 degrees off, within what the triangle check allows. In the paper's order it joins
/// first and moves its frame; deferred, its ends join through certain pairs and it is never
/// used, while a frame whose only usable pair is uncertain still joins through it.
#[test]
fn uncertain_pairs_join_only_what_certain_pairs_cannot() {
    let (truth, sim) = walk_with_a_most_similar_pair();
    let n = truth.len();
    let (x, y) = MOST_SIMILAR;
    let lone = 4;
    let tilt = iso([0.0, 0.0, 0.0], [0.0, 4f64.to_radians(), 0.0]);
    let align = |a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
        let mut p = exact(&truth, a, b);
        p.fit.rotation_sigma_deg = 0.2;
        if (a.min(b), a.max(b)) == (x, y) {
            p.b_from_a = tilt * p.b_from_a;
            p.fit.rotation_sigma_deg = 2.5;
        }
        if a == lone || b == lone {
            if a.min(b) != 3 {
                return Err(PairFailure::TooFewMatches {
                    total: 2,
                    kept: 2,
                    needed: 12,
                });
            }
            p.fit.rotation_sigma_deg = 2.5;
        }
        Ok(p)
    };
    let frames: Vec<u64> = (0..n as u64).collect();
    let worst_rotation = |mst: &sm_align::tree::Alignment| worst_error(mst, &truth, rot_err_deg);
    let uses = |mst: &sm_align::tree::Alignment, p: (usize, usize)| {
        mst.edges.iter().any(|e| (e.a.min(e.b), e.a.max(e.b)) == p)
    };
    let base = MstParams {
        verify_triangles: 0,
        ..MstParams::default()
    };
    let paper = MstParams {
        defer_rotation_sigma_deg: f64::INFINITY,
        ..base.clone()
    };
    let in_order = align_mst(&frames, &sim, &paper, align).expect("mst");
    assert!(uses(&in_order, (x, y)));
    assert!(
        worst_rotation(&in_order) > 3.9,
        "{}",
        worst_rotation(&in_order)
    );
    let deferred = align_mst(&frames, &sim, &base, align).expect("mst");
    assert!(!uses(&deferred, (x, y)));
    assert!(
        uses(&deferred, (3, lone)),
        "the lone frame joins through its one pair"
    );
    assert_eq!(deferred.edges.len(), n - 1);
    assert!(deferred.unaligned.is_empty());
    assert!(
        worst_rotation(&deferred) < 1e-7,
        "{}",
        worst_rotation(&deferred)
    );
}

/// Two rooms' worth of frames, 0-2 and 3-5, aligned exactly within each. The most similar
/// pair between them, 2-3, is confidently wrong (6 degrees and half a metre, as on a
/// rendered layout where it joined eight frames to six), and the triangles through it are
/// blind: neither end aligns with the other side's other frames. The paper's tree takes it
/// and moves a whole side; the link check finds the four other aligned pairs between the
/// sides composing to another transform, refuses it, and joins the sides through one of them.
#[test]
fn link_check_refuses_a_pair_that_would_move_a_whole_subtree() {
    let truth: Vec<_> = (0..6)
        .map(|i| {
            iso(
                [0.4 * i as f64, 0.0, 0.1 * i as f64],
                [0.0, 0.2 * i as f64, 0.0],
            )
        })
        .collect();
    let n = truth.len();
    let side = |i: usize| i / 3;
    let mut sim = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            sim[i * n + j] = match (i == j, side(i) == side(j)) {
                (true, _) => 1.0,
                (false, true) => 0.9 - 0.01 * (i as f64 - j as f64).abs(),
                (false, false) => 0.5 - 0.01 * (i as f64 - j as f64).abs(),
            };
        }
    }
    sim[2 * n + 3] = 0.85;
    sim[3 * n + 2] = 0.85;
    let wrong = iso([0.5, 0.0, 0.0], [0.0, 6f64.to_radians(), 0.0]);
    let align = |a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
        let pair = (a.min(b), a.max(b));
        if pair == (2, 3) {
            let mut p = exact(&truth, a, b);
            p.b_from_a = wrong * p.b_from_a;
            return Ok(p);
        }
        if side(a) != side(b) && (a == 2 || b == 2 || a == 3 || b == 3) {
            return Err(PairFailure::TooFewInliers {
                inliers: 3,
                candidates: 40,
                needed: 15,
                min_ratio: 0.2,
            });
        }
        Ok(exact(&truth, a, b))
    };
    let frames: Vec<u64> = (0..n as u64).collect();
    let unchecked = MstParams {
        verify_links: 0,
        ..MstParams::default()
    };
    let paper = align_mst(&frames, &sim, &unchecked, align).expect("mst");
    assert!(
        worst_error(&paper, &truth, trans_err) > 0.3,
        "the wrong pair moves a side"
    );
    let checked = align_mst(&frames, &sim, &MstParams::default(), align).expect("mst");
    assert!(
        worst_error(&checked, &truth, trans_err) < 1e-9,
        "worst error {}",
        worst_error(&checked, &truth, trans_err)
    );
    let refusal = checked
        .attempts
        .iter()
        .find_map(|t| match &t.failure {
            Some(f @ PairFailure::LinksInconsistent { .. }) => Some(((t.a, t.b), f.clone())),
            _ => None,
        })
        .expect("2-3 refused");
    assert_eq!(refusal.0, (2, 3));
    assert_eq!(
        refusal.1.to_string(),
        "links inconsistent: 3 other pair(s) between the two sub-trees disagree by up to 6.0 deg / 0.47 m, 0 agree"
    );
    assert_eq!(checked.edges.len(), n - 1);
}
