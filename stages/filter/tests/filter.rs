//! The filter on crops of real photographs (data/images).

use std::path::Path;

use sm_filter::*;

fn load(name: &str) -> image::RgbImage {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/images")
        .join(name);
    image::open(&p).expect("test image").to_rgb8()
}

/// A 320 × 240 crop at (x, y): the working resolution, so pixel shifts stay exact.
fn crop(img: &image::RgbImage, x: u32, y: u32) -> Vec<u8> {
    image::imageops::crop_imm(img, x, y, 320, 240)
        .to_image()
        .into_raw()
}

#[test]
fn ssim_of_identical_is_one() {
    let a = crop(&load("coffee.png"), 40, 40);
    let g = Gray::from_rgb(320, 240, &a, 320).unwrap();
    assert!((ssim(&g, &g).unwrap() - 1.0).abs() < 1e-9);
    let b = crop(&load("chelsea.png"), 40, 40);
    let h = Gray::from_rgb(320, 240, &b, 320).unwrap();
    assert!(ssim(&g, &h).unwrap() < 0.5);
    let small = Gray::from_rgb(160, 120, &b[..160 * 120 * 3], 320).unwrap();
    assert!(ssim(&g, &small).is_err());
}

#[test]
fn identical_frames_are_dropped() {
    let a = crop(&load("coffee.png"), 100, 60);
    let mut f = RedundancyFilter::new(FilterParams::default());
    for i in 0..5 {
        let d = f.push(i, 320, 240, &a).unwrap();
        assert_eq!(d.kept, i == 0, "frame {i}: {d:?}");
        if i > 0 {
            let m = d.motion.unwrap();
            assert!(m.tracked_fraction > 0.9, "{m:?}");
            assert_eq!(m.median_px, 0.0);
            assert!(!d.candidate, "identical frame {i} ran SSIM");
        }
    }
    assert_eq!(f.frame_set().indices, vec![0]);
    assert_eq!(f.frame_set().total, 5);
    assert_eq!(f.stats().ssim_calls, 0);
}

#[test]
fn a_cut_is_kept() {
    let a = crop(&load("coffee.png"), 100, 60);
    let b = crop(&load("chelsea.png"), 60, 30);
    let mut f = RedundancyFilter::new(FilterParams::default());
    f.push(0, 320, 240, &a).unwrap();
    f.push(1, 320, 240, &a).unwrap();
    let d = f.push(2, 320, 240, &b).unwrap();
    assert!(d.candidate && d.kept, "{d:?}");
    assert!(d.motion.unwrap().tracked_fraction < 0.35, "{d:?}");
    assert!(d.ssim.unwrap() < 0.5);
    assert_eq!(f.frame_set().indices, vec![0, 2]);
}

#[test]
fn small_translation_follows_the_threshold() {
    let img = load("motorcycle_left.png");
    // 6 px at 320 = 3 px at the 160 px working resolution.
    let a = crop(&img, 200, 100);
    let b = crop(&img, 206, 100);
    // Motion of 3 px is measured as such.
    let p = FilterParams::default();
    let m = motion(
        &Prepared::new(320, 240, &a, &p).unwrap(),
        &Prepared::new(320, 240, &b, &p).unwrap(),
        p.max_hamming,
    );
    assert!((m.median_px - 3.0).abs() < 0.5, "{m:?}");
    assert!(m.tracked_fraction > 0.5, "{m:?}");
    // Below the motion threshold: no SSIM, dropped as a near-duplicate.
    let mut lax = RedundancyFilter::new(FilterParams {
        motion_px: 4.0,
        ..p.clone()
    });
    lax.push(0, 320, 240, &a).unwrap();
    let d = lax.push(1, 320, 240, &b).unwrap();
    assert!(!d.candidate && !d.kept, "{d:?}");
    // Above it: flagged and checked by SSIM.
    let mut strict = RedundancyFilter::new(FilterParams {
        motion_px: 2.0,
        ..p.clone()
    });
    strict.push(0, 320, 240, &a).unwrap();
    let d = strict.push(1, 320, 240, &b).unwrap();
    assert!(d.candidate && d.ssim.is_some(), "{d:?}");
    // Motion accumulates since the last kept frame: 3 px steps cross 4 px at the second
    // step; keeping that frame resets the sum.
    let mut slow = RedundancyFilter::new(FilterParams {
        motion_px: 4.0,
        ssim_keep_below: 1.0,
        ..p
    });
    let steps: Vec<bool> = (0..4)
        .map(|k| {
            slow.push(k, 320, 240, &crop(&img, 200 + 6 * k as u32, 100))
                .unwrap()
                .candidate
        })
        .collect();
    assert_eq!(steps, vec![true, false, true, false]);
}

#[test]
fn timings_compare_both_strategies() {
    let coffee = load("coffee.png");
    let cat = load("chelsea.png");
    let mut frames: Vec<Vec<u8>> = Vec::new();
    for k in [0, 1, 1, 2, 2, 2] {
        frames.push(crop(&coffee, 100 + k, 60));
    }
    for k in [0, 1, 1, 2, 2, 2] {
        frames.push(crop(&cat, 60 + k, 30));
    }
    let refs: Vec<(u32, u32, &[u8])> = frames.iter().map(|f| (320, 240, f.as_slice())).collect();
    let t = compare_timings(&refs, &FilterParams::default()).unwrap();
    assert_eq!(t.frames, 12);
    assert!(
        (t.hierarchical_kept_fraction - 2.0 / 12.0).abs() < 1e-9,
        "{t:?}"
    );
    assert!(
        (t.ssim_every_frame_kept_fraction - 2.0 / 12.0).abs() < 1e-9,
        "{t:?}"
    );
    assert!(t.ssim_calls < 12 - 1, "{t:?}");
}
