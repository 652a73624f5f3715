//! XFeat on the Middlebury motorcycle pair against ground-truth disparity.

use crate::common;

use sm_perceive::matching::{bench_match, pixel_matches, read_npz_f32, XFeat, XFeatConfig};

#[test]
fn motorcycle_pair_matches_with_small_disparity_error() {
    let result = bench_match(
        &common::data("images/motorcycle_left.png"),
        &common::data("images/motorcycle_right.png"),
        Some(&common::data("images/motorcycle_disp.npz")),
        XFeatConfig::default(),
        1,
    )
    .expect("bench");
    eprintln!("{}", serde_json::to_string(&result).expect("json"));
    assert!(result.matches >= 800, "{result:?}");
    let error = result.median_disparity_error_px.expect("ground truth");
    assert!(error <= 1.5, "{result:?}");
}

#[test]
fn disparity_npz_reads_as_float32_with_unknowns() {
    let d = read_npz_f32(&common::data("images/motorcycle_disp.npz"), "arr_0").expect("npz");
    assert_eq!(d.shape, vec![500, 741]);
    let finite: Vec<f32> = d.data.iter().copied().filter(|v| v.is_finite()).collect();
    assert!(finite.len() > d.data.len() / 2);
    assert!(finite.iter().all(|v| *v > 0.0 && *v < 300.0));
    assert!(read_npz_f32(&common::data("images/motorcycle_disp.npz"), "arr_9").is_err());
    assert!(read_npz_f32(&common::data("images/coffee.png"), "arr_0").is_err());
}

#[test]
fn matching_restricted_to_boxes_keeps_keypoints_inside() {
    let left = common::image("images/motorcycle_left.png");
    let right = common::image("images/motorcycle_right.png");
    let mut xfeat = XFeat::load(XFeatConfig::default()).expect("xfeat");
    let (_, _, all) = xfeat.match_frames(&left, &right, None).expect("match");
    let left_box = [[200.0f32, 100.0, 500.0, 400.0]];
    let right_box = [[150.0f32, 100.0, 450.0, 400.0]];
    let (a, b, inside) = xfeat
        .match_frames(&left, &right, Some((&left_box, &right_box)))
        .expect("match");
    assert!(
        !inside.is_empty() && inside.len() < all.len(),
        "{} of {}",
        inside.len(),
        all.len()
    );
    for m in &inside {
        let (p, q) = (a.keypoints[m.a], b.keypoints[m.b]);
        assert!(
            p[0] >= 200.0 && p[0] < 500.0 && p[1] >= 100.0 && p[1] < 400.0,
            "{p:?}"
        );
        assert!(
            q[0] >= 150.0 && q[0] < 450.0 && q[1] >= 100.0 && q[1] < 400.0,
            "{q:?}"
        );
        assert!(m.cosine > 0.82);
    }
    let pixels = pixel_matches(&a, &b, &inside);
    assert_eq!(pixels.len(), inside.len());
    assert_eq!(pixels[0].0, a.keypoints[inside[0].a]);
    let norms: Vec<f32> = a
        .descriptors
        .chunks(a.dim)
        .map(|d| d.iter().map(|x| x * x).sum::<f32>().sqrt())
        .collect();
    assert!(norms.iter().all(|n| (n - 1.0).abs() < 1e-4));
}
