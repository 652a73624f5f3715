//! Refinement, fusion and the benchmark on ray-cast synthetic rooms.

use crate::common;

use common::{intrinsics, label_of, look_at, render, SceneBox, H, W};
use nalgebra::{Isometry3, Point3};
use sm_bench::align::{run_align_bench, BenchFrame, BenchParams, BenchScene, OracleMatcher};
use sm_geometry::oracle::{
    covisibility_similarity, objects_from_instance_mask, oracle_matches, OracleFrame,
};
use sm_geometry::{DepthView, FrameObjects};
use sm_memory::{MemoryObject, OrientedBox};
use sm_refine::refine::{refine_geometry, BoxSource, RefineParams};
use sm_refine::{fuse_objects, FusionParams};

fn room() -> Vec<SceneBox> {
    vec![
        SceneBox {
            id: 1,
            label: "chair",
            lo: [0.8, 2.0, 0.0],
            hi: [1.3, 2.5, 0.9],
        },
        SceneBox {
            id: 2,
            label: "chair",
            lo: [2.6, 2.2, 0.0],
            hi: [3.1, 2.7, 0.9],
        },
        SceneBox {
            id: 3,
            label: "table",
            lo: [1.6, 3.0, 0.0],
            hi: [2.6, 3.8, 0.75],
        },
        // A screen that hides chair 1 from camera D only; it has no label, so no detector
        // ever reports it.
        SceneBox {
            id: 9,
            label: "",
            lo: [0.2, 1.0, 0.0],
            hi: [0.9, 1.1, 1.6],
        },
    ]
}

fn labels(boxes: &[SceneBox]) -> impl FnMut(u32) -> Option<String> + '_ {
    let mut inner = label_of(boxes);
    move |id| inner(id).filter(|l| !l.is_empty())
}

struct Rendered {
    pose: Isometry3<f64>,
    depth: Vec<f32>,
    ids: Vec<u32>,
}

fn shoot(eye: [f64; 3], target: [f64; 3], boxes: &[SceneBox]) -> Rendered {
    let pose = look_at(eye, target);
    let (depth, ids) = render(&pose, boxes);
    Rendered { pose, depth, ids }
}

fn depth_views<'a>(shots: &[&'a Rendered]) -> Vec<DepthView<'a>> {
    shots
        .iter()
        .map(|s| DepthView::new(W, H, &s.depth).expect("depth"))
        .collect()
}

/// Shot `i` as frame `10 i` with its true pose in the first shot's camera and the objects of
/// its instance mask (at least 5 pixels).
fn posed_frames<'a>(
    shots: &[&Rendered],
    views: &[DepthView<'a>],
    boxes: &[SceneBox],
) -> Vec<FrameObjects<'a>> {
    let k = intrinsics();
    let root_from_world = shots[0].pose.inverse();
    shots
        .iter()
        .zip(views)
        .enumerate()
        .map(|(i, (s, v))| FrameObjects {
            index: 10 * i as u64,
            intrinsics: k,
            depth: *v,
            root_from_camera: Some(root_from_world * s.pose),
            objects: objects_from_instance_mask(&s.ids, v, &k, 5, labels(boxes)),
        })
        .collect()
}

fn iou(mask: &[u32], ids: &[u32], id: u32) -> f64 {
    let truth: std::collections::HashSet<u32> = ids
        .iter()
        .enumerate()
        .filter(|(_, v)| **v == id)
        .map(|(i, _)| i as u32)
        .collect();
    let got: std::collections::HashSet<u32> = mask.iter().copied().collect();
    let inter = truth.intersection(&got).count() as f64;
    let union = truth.union(&got).count() as f64;
    if union == 0.0 {
        0.0
    } else {
        inter / union
    }
}

#[test]
fn refinement_recovers_object_hidden_from_detector() {
    let boxes = room();
    let k = intrinsics();
    let a = shoot([1.0, 0.0, 1.4], [1.2, 2.5, 0.5], &boxes);
    let b = shoot([2.0, 0.2, 1.4], [1.5, 2.6, 0.5], &boxes);
    let c = shoot([1.0, 0.0, 1.4], [1.0, -3.0, 1.0], &boxes); // looks away
    let d = shoot([0.3, 0.0, 1.0], [1.05, 2.25, 0.45], &boxes); // chair 1 behind the screen
    let shots = [&a, &b, &c, &d];
    let views = depth_views(&shots);
    let mut frames = posed_frames(&shots, &views, &boxes);
    let chair_in_b = frames[1]
        .objects
        .iter()
        .position(|o| o.label == "chair" && o.bbox[0] < 60.0);
    assert!(
        chair_in_b.is_some(),
        "chair 1 must be visible in B for this test"
    );
    let d_chairs_before = frames[3].objects.len();
    // The detector misses chair 1 in frame B.
    let missed = frames[1].objects.remove(chair_in_b.unwrap_or(0));
    let oracle: Vec<OracleFrame> = shots
        .iter()
        .zip(&views)
        .map(|(s, v)| OracleFrame {
            intrinsics: k,
            depth: *v,
            world_from_camera: s.pose,
        })
        .collect();
    let params = RefineParams {
        depth_noise: sm_align::DepthNoise::EXACT,
        ..RefineParams::default()
    };
    let report = refine_geometry(&mut frames, &params, |s, t| {
        Some(oracle_matches(
            &oracle[s],
            &oracle[t],
            2,
            0.3,
            (s * 7 + t) as u64,
        ))
    });
    assert_eq!(report.len(), 1, "recoveries: {report:?}");
    let r = &report[0];
    assert_eq!((r.frame, r.from_frame, r.label.as_str()), (10, 0, "chair"));
    assert_eq!(r.box_source, BoxSource::Matches);
    let overlap = iou(&r.mask, &b.ids, 1);
    let truth_px = b.ids.iter().filter(|&&v| v == 1).count();
    let in_truth = r.mask.iter().filter(|&&i| b.ids[i as usize] == 1).count();
    eprintln!(
        "mask {} px, {} on the chair, chair has {} px, IoU {overlap:.3}, box {:?}",
        r.mask.len(),
        in_truth,
        truth_px,
        r.bbox
    );
    assert!(
        overlap > 0.7,
        "mask IoU with the true chair pixels {overlap:.3}"
    );
    let recovered = frames[1].objects.last().expect("appended");
    assert_eq!(recovered.recovered_from, Some(0));
    let centroid = |pts: &[Point3<f64>]| {
        pts.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / pts.len() as f64
    };
    let err = (centroid(&recovered.points_in_camera) - centroid(&missed.points_in_camera)).norm();
    assert!(err < 0.05, "recovered points centroid off by {err:.3} m");
    // Nothing was recovered in the frame looking away, nor behind the screen.
    assert!(frames[2].objects.iter().all(|o| o.recovered_from.is_none()));
    assert_eq!(frames[3].objects.len(), d_chairs_before);
}

/// Chair 1 in view of four key frames. A detector that found it in only one of them and
/// "missed" it in the other three says more against that one view than for three misses:
/// it guides nothing (`guide_miss_margin = 1`). Seen in two, missed in two, it guides.
#[test]
fn a_guide_that_every_other_view_missed_recovers_nothing() {
    let boxes = room();
    let a = shoot([1.0, 0.0, 1.4], [1.2, 2.5, 0.5], &boxes);
    let b = shoot([2.0, 0.2, 1.4], [1.5, 2.6, 0.5], &boxes);
    let e = shoot([1.5, 0.1, 1.4], [1.2, 2.4, 0.5], &boxes);
    let f = shoot([1.3, 0.3, 1.3], [1.1, 2.3, 0.45], &boxes);
    let shots = [&a, &b, &e, &f];
    let views = depth_views(&shots);
    let run = |detected_in_b: bool, guide_miss_margin: i64| {
        let mut frames = posed_frames(&shots, &views, &boxes);
        for (i, frame) in frames.iter_mut().enumerate() {
            let keep_chair_1 = i == 0 || (i == 1 && detected_in_b);
            frame
                .objects
                .retain(|o| o.label == "chair" && keep_chair_1 && o.bbox[0] < 60.0);
        }
        assert_eq!(frames[0].objects.len(), 1, "chair 1 in A");
        assert_eq!(frames[1].objects.len(), usize::from(detected_in_b));
        let params = RefineParams {
            depth_noise: sm_align::DepthNoise::EXACT,
            guide_miss_margin,
            ..RefineParams::default()
        };
        let report = refine_geometry(&mut frames, &params, |_, _| None);
        let mut into: Vec<(u64, u64)> = report.iter().map(|r| (r.from_frame, r.frame)).collect();
        into.sort_unstable();
        into
    };
    // Off: A's chair is recovered in B, E and F.
    assert_eq!(run(false, -1), vec![(0, 10), (0, 20), (0, 30)]);
    // One view against three misses: nothing.
    assert_eq!(run(false, 1), vec![]);
    // Found in A and B: each guides the two frames that missed it.
    assert_eq!(run(true, 1), vec![(0, 20), (0, 30)]);
}

/// A guide whose points are off its object (a wrong pose, a loose mask) puts its extent over
/// another object in the frame that "missed" it: the table top there is not the guide's
/// surface, so nothing is recovered; with the surface test off, the table top becomes a
/// second chair.
#[test]
fn a_displaced_guide_recovers_nothing_from_another_surface() {
    let boxes = room();
    let k = intrinsics();
    let a = shoot([1.0, 0.0, 1.4], [1.2, 2.5, 0.5], &boxes);
    let b = shoot([2.0, 0.2, 1.4], [1.5, 2.6, 0.5], &boxes);
    let run = |min_surface_agreement: f64, guide_border_px: f32| {
        let shots = [&a, &b];
        let views = depth_views(&shots);
        let mut frames = posed_frames(&shots, &views, &boxes);
        // Frame A keeps only chair 1, moved by (1.0, 1.3, 0) m in the world, into the table
        // behind it; frame B has no detections at all.
        frames[0]
            .objects
            .retain(|o| o.label == "chair" && o.bbox[0] < 60.0);
        assert_eq!(frames[0].objects.len(), 1);
        let camera_from_world = a.pose.inverse();
        let shift = camera_from_world.rotation * nalgebra::Vector3::new(1.0, 1.3, 0.0);
        for p in &mut frames[0].objects[0].points_in_camera {
            *p += shift;
        }
        frames[1].objects.clear();
        let params = RefineParams {
            depth_noise: sm_align::DepthNoise::EXACT,
            min_surface_agreement,
            guide_border_px,
            ..RefineParams::default()
        };
        refine_geometry(&mut frames, &params, |_, _| None)
    };
    let loose = run(0.0, -1.0);
    assert!(
        loose.iter().any(|r| r.frame == 10 && r.label == "chair"),
        "without the surface test the table is taken: {loose:?}"
    );
    let on_table = loose
        .iter()
        .filter(|r| r.frame == 10)
        .flat_map(|r| r.mask.iter())
        .filter(|&&i| b.ids[i as usize] == 3)
        .count();
    assert!(on_table > 0, "the loose recovery is table pixels");
    let checked = run(RefineParams::default().min_surface_agreement, -1.0);
    assert!(checked.iter().all(|r| r.frame != 10), "{checked:?}");
    // The chair's box in A reaches within `margin` pixels of A's border: as a guide it is
    // refused whatever it would recover, and one pixel less lets it guide again.
    let b0 = {
        let v = DepthView::new(W, H, &a.depth).expect("depth");
        let objs = objects_from_instance_mask(&a.ids, &v, &k, 5, labels(&boxes));
        let c = objs
            .into_iter()
            .find(|o| o.label == "chair" && o.bbox[0] < 60.0)
            .expect("chair 1 in A");
        c.bbox
    };
    let margin = b0[0]
        .min(b0[1])
        .min(W as f32 - 1.0 - b0[2])
        .min(H as f32 - 1.0 - b0[3]);
    assert!(run(0.0, margin).iter().all(|r| r.frame != 10));
    assert!(run(0.0, margin - 1.0).iter().any(|r| r.frame == 10));
}

fn gt_objects(boxes: &[SceneBox]) -> Vec<MemoryObject> {
    boxes
        .iter()
        .filter(|b| !b.label.is_empty())
        .map(|b| MemoryObject {
            id: b.id,
            label: b.label.to_string(),
            colour: [0, 0, 0],
            bbox: OrientedBox {
                centre: b.centre(),
                size: [b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]],
                yaw: 0.0,
            },
            point_count: 0,
            frames_seen: vec![],
            first_seen_frame: None,
        })
        .collect()
}

#[test]
fn fusion_merges_two_views_into_one_levelled_object() {
    let boxes = room();
    let k = intrinsics();
    let a = shoot([1.0, 0.0, 1.4], [1.2, 2.5, 0.5], &boxes);
    let b = shoot([2.0, 0.2, 1.4], [1.5, 2.6, 0.5], &boxes);
    let views = [
        DepthView::new(W, H, &a.depth).expect("d"),
        DepthView::new(W, H, &b.depth).expect("d"),
    ];
    let root_from_world = a.pose.inverse();
    let frames: Vec<FrameObjects> = [&a, &b]
        .iter()
        .zip(&views)
        .enumerate()
        .map(|(i, (s, v))| FrameObjects {
            index: [4, 9][i],
            intrinsics: k,
            depth: *v,
            root_from_camera: Some(root_from_world * s.pose),
            objects: objects_from_instance_mask(&s.ids, v, &k, 20, labels(&boxes)),
        })
        .collect();
    let fusion = fuse_objects(&frames, &FusionParams::default()).expect("fusion");
    assert_eq!(fusion.levelling.source, "floor_plane");
    let chairs: Vec<_> = fusion
        .objects
        .iter()
        .filter(|o| o.label == "chair")
        .collect();
    let seen_chair_ids: std::collections::BTreeSet<u32> = [&a, &b]
        .iter()
        .flat_map(|s| s.ids.iter().copied())
        .filter(|&i| i == 1 || i == 2)
        .collect();
    assert_eq!(
        chairs.len(),
        seen_chair_ids.len(),
        "one fused chair per chair seen"
    );
    let chair1 = chairs
        .iter()
        .find(|o| o.frames_seen == vec![4, 9])
        .expect("chair 1 fused from both frames");
    assert_eq!(chair1.first_seen_frame, 4);
    assert_eq!(chair1.members.len(), 2);
    // Memory frame -> world: world_from_root (truth) * root_from_memory.
    let world_from_memory = a.pose * fusion.levelling.world_from_root.inverse();
    let c = world_from_memory * Point3::from(chair1.bbox.centre);
    let err = (c - Point3::from(boxes[0].centre())).norm();
    assert!(err < 0.1, "chair centre error {err:.3} m");
    // Levelled: +z up and z = 0 on the floor, so the chair's centre is at half its height.
    assert!(
        (chair1.bbox.centre[2] - 0.45).abs() < 0.05,
        "centre z {}",
        chair1.bbox.centre[2]
    );
    assert!(
        (chair1.bbox.size[2] - 0.9).abs() < 0.08,
        "height {}",
        chair1.bbox.size[2]
    );
    let memory = fusion.to_memory(4, "test");
    assert_eq!(memory.up_axis, [0.0, 0.0, 1.0]);
    let colours: std::collections::HashSet<[u8; 3]> =
        memory.objects.iter().map(|o| o.colour).collect();
    assert_eq!(colours.len(), memory.objects.len());

    // A one-view "chair" fragment 1.5 m from both chairs, and a one-view plant (the only
    // one of its label): the fragment goes (chairs seen in two views exist), the plant stays.
    let mut with_fragment = frames.clone();
    let blob = |c: [f64; 3], label: &str| sm_geometry::ObservedObject {
        label: label.into(),
        score: 1.0,
        bbox: [0.0, 0.0, 4.0, 4.0],
        points_in_camera: (0..60)
            .map(|k| {
                let t = k as f64 * 0.37;
                Point3::new(
                    c[0] + 0.1 * t.sin(),
                    c[1] + 0.1 * t.cos(),
                    c[2] + 0.002 * k as f64,
                )
            })
            .collect(),
        recovered_from: None,
    };
    with_fragment[1]
        .objects
        .push(blob([-1.5, 0.2, 3.5], "chair"));
    with_fragment[1]
        .objects
        .push(blob([1.5, 0.2, 3.5], "potted plant"));
    let count =
        |f: &sm_refine::Fusion, label: &str| f.objects.iter().filter(|o| o.label == label).count();
    let kept = fuse_objects(&with_fragment, &FusionParams::default()).expect("fusion");
    assert_eq!(count(&kept, "chair"), chairs.len());
    assert_eq!(count(&kept, "potted plant"), 1);
    let all = FusionParams {
        min_views: 1,
        ..FusionParams::default()
    };
    let everything = fuse_objects(&with_fragment, &all).expect("fusion");
    assert_eq!(count(&everything, "chair"), chairs.len() + 1);
}

#[test]
fn bench_on_synthetic_revisit_room() {
    let boxes = room();
    let k = intrinsics();
    let mut stops = Vec::new();
    for (pass, xs) in [[0.6, 1.2, 1.8, 2.4, 3.0], [2.9, 2.3, 1.7, 1.1, 0.5]]
        .iter()
        .enumerate()
    {
        for &x in xs {
            let y = -0.2 * pass as f64;
            stops.push(([x, y, 1.4], [x + 0.1, 3.0, 0.4]));
        }
    }
    let shots: Vec<Rendered> = stops.iter().map(|(e, t)| shoot(*e, *t, &boxes)).collect();
    let frames: Vec<BenchFrame> = shots
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let v = DepthView::new(W, H, &s.depth).expect("depth");
            BenchFrame {
                rgb: None,
                index: 15 * i as u64,
                intrinsics: k,
                depth: s.depth.clone(),
                gt_depth: None,
                objects: objects_from_instance_mask(&s.ids, &v, &k, 20, labels(&boxes)),
                gt_world_from_camera: s.pose,
            }
        })
        .collect();
    let oracle: Vec<OracleFrame> = shots
        .iter()
        .map(|s| OracleFrame {
            intrinsics: k,
            depth: DepthView::new(W, H, &s.depth).expect("depth"),
            world_from_camera: s.pose,
        })
        .collect();
    let similarity = covisibility_similarity(&oracle, 4);
    let scene = BenchScene {
        name: "synthetic-revisit".into(),
        frames,
        similarity,
        gt_objects: gt_objects(&boxes),
        bridge_frames: Vec::new(),
        gt_floor_area_m2: None,
    };
    let mut matcher = OracleMatcher {
        stride_px: 3,
        noise_px: 0.5,
        seed: 11,
    };
    let params = BenchParams {
        oracle: vec![
            "depth:exact".into(),
            "detect.oracle".into(),
            "matches.oracle".into(),
            "similarity.oracle".into(),
        ],
        pair: sm_align::PairParams {
            depth_noise: sm_align::DepthNoise::EXACT,
            ..sm_align::PairParams::default()
        },
        refine: Some(RefineParams {
            depth_noise: sm_align::DepthNoise::EXACT,
            ..RefineParams::default()
        }),
        ..BenchParams::default()
    };
    let report =
        run_align_bench(std::slice::from_ref(&scene), &mut matcher, &params).expect("bench");
    let json = report.to_json();
    eprintln!("{json}");
    let v: serde_json::Value = serde_json::from_str(&json).expect("json");
    for key in [
        "mst_ate_m",
        "sequential_ate_m",
        "sequential_bridged_ate_m",
        "sequential_bridged_aligned_fraction",
        "object_centre_error_m",
        "count_accuracy",
        "scenes",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let s = &report.scenes[0];
    eprintln!("object errors {:?}", s.object_errors);
    assert!(
        s.mst_unaligned.is_empty(),
        "unaligned {:?}",
        s.mst_unaligned
    );
    // Bridging only adds frames to the chronological chain.
    assert!(s.sequential_bridged_unaligned.len() <= s.sequential_unaligned.len());
    // The same-frames comparison is over every key frame the chain aligned (the tree
    // aligned them all), so the tree's figure there is its figure over all only when the
    // chain left none out.
    assert_eq!(
        s.common_key_frames,
        s.key_frames - s.sequential_bridged_unaligned.len()
    );
    if s.sequential_bridged_unaligned.is_empty() {
        assert_eq!(s.mst_ate_common_m, s.mst_ate_m);
        assert_eq!(
            s.sequential_bridged_ate_common_m,
            s.sequential_bridged_ate_m
        );
    }
    assert!(v.get("mst_over_sequential_bridged_common").is_some());
    let mst = report.mst_ate_m.expect("ate");
    assert!(mst < 0.05, "mst ATE {mst}");
    let obj = report.object_centre_error_m.expect("object error");
    assert!(obj < 0.15, "object centre error {obj}");
    assert_eq!(s.fused_objects, 3, "report {s:?}");
    assert!(report.count_accuracy.expect("counts") >= 0.8);
}

#[test]
fn pairwise_alignment_on_rendered_depth() {
    let boxes = room();
    let k = intrinsics();
    let a = shoot([1.0, 0.0, 1.4], [1.2, 2.5, 0.5], &boxes);
    let b = shoot([2.0, 0.2, 1.4], [1.5, 2.6, 0.5], &boxes);
    let (da, db) = (
        DepthView::new(W, H, &a.depth).expect("d"),
        DepthView::new(W, H, &b.depth).expect("d"),
    );
    let oa = objects_from_instance_mask(&a.ids, &da, &k, 20, labels(&boxes));
    let ob = objects_from_instance_mask(&b.ids, &db, &k, 20, labels(&boxes));
    let (ba, bb): (Vec<_>, Vec<_>) = (
        oa.iter().map(|o| o.bbox).collect(),
        ob.iter().map(|o| o.bbox).collect(),
    );
    let va = sm_align::FrameView {
        intrinsics: k,
        depth: da,
        boxes: &ba,
        rgb: None,
        labelled: &[],
    };
    let vb = sm_align::FrameView {
        intrinsics: k,
        depth: db,
        boxes: &bb,
        rgb: None,
        labelled: &[],
    };
    let fa = OracleFrame {
        intrinsics: k,
        depth: da,
        world_from_camera: a.pose,
    };
    let fb = OracleFrame {
        intrinsics: k,
        depth: db,
        world_from_camera: b.pose,
    };
    let matches = oracle_matches(&fa, &fb, 2, 0.3, 5);
    let params = sm_align::PairParams {
        depth_noise: sm_align::DepthNoise::EXACT,
        ..sm_align::PairParams::default()
    };
    let out = sm_align::align_pair(&va, &vb, &matches, &params).expect("aligned");
    let truth = b.pose.inverse() * a.pose;
    let terr = (out.b_from_a.translation.vector - truth.translation.vector).norm();
    let rerr = out.b_from_a.rotation.angle_to(&truth.rotation).to_degrees();
    assert!(out.box_filtered);
    assert!(
        terr < 0.03 && rerr < 1.0,
        "translation {terr:.4} m, rotation {rerr:.3} deg"
    );
    // Matches paired with the wrong pixels (shifted by 37 in the list) must be refused.
    let shuffled: Vec<_> = (0..matches.len())
        .map(|i| (matches[i].0, matches[(i + 37) % matches.len()].1, 1.0))
        .collect();
    assert!(sm_align::align_pair(&va, &vb, &shuffled, &params).is_err());
    // No matches at all: too few.
    assert!(matches!(
        sm_align::align_pair(&va, &vb, &[], &params),
        Err(sm_align::PairFailure::TooFewMatches { .. })
    ));
}
