//! The BEV PNG decodes, has the requested size, and shows each object's colour at its box.

use sm_bev::bev::bev_transform;
use sm_bev::{render_prompt, BevOptions, ObjectPoints, PromptFormat};
use sm_memory::{colour::palette, Memory, MemoryObject, OrientedBox, RoomExtent};

fn memory() -> Memory {
    let colours = palette(4);
    let mk = |id: u32, label: &str, centre: [f64; 3], size: [f64; 3], yaw: f64| MemoryObject {
        id,
        label: label.into(),
        colour: colours[id as usize],
        bbox: OrientedBox { centre, size, yaw },
        point_count: 10,
        frames_seen: vec![],
        first_seen_frame: None,
    };
    let mut m = Memory::new("ground_truth");
    m.objects = vec![
        mk(0, "bed", [0.0, 0.0, 0.3], [2.0, 1.6, 0.6], 0.0),
        mk(1, "sofa", [4.0, 1.0, 0.4], [0.9, 2.0, 0.8], 0.5),
        mk(2, "tv", [3.0, 4.0, 1.2], [0.2, 1.0, 0.6], -1.0),
        mk(3, "chair", [-1.5, 3.0, 0.45], [0.5, 0.5, 0.9], 0.8),
    ];
    m.room = Some(RoomExtent {
        min: [-2.5, -1.5, 0.0],
        max: [5.0, 5.0, 2.5],
        floor_area_m2: Some(48.75),
    });
    // Camera at (1, 2), 1.5 m up, looking along +y (optical axis = third column).
    m.world_from_root_camera = Some([
        [1.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0, 2.0],
        [0.0, -1.0, 0.0, 1.5],
        [0.0, 0.0, 0.0, 1.0],
    ]);
    m
}

/// Fraction of the footprint's pixels (sampled inside, away from the outline) that have
/// the object's colour.
fn colour_fraction(img: &image::RgbImage, m: &Memory, opts: &BevOptions, i: usize) -> f64 {
    let t = bev_transform(m, opts, None);
    let o = &m.objects[i];
    let (ax, ay) = o.bbox.axes_xy();
    let (mut hits, mut total) = (0, 0);
    for a in 1..10 {
        for b in 1..10 {
            let u = (a as f64 / 10.0 - 0.5) * o.bbox.size[0] * 0.8;
            let v = (b as f64 / 10.0 - 0.5) * o.bbox.size[1] * 0.8;
            let c = o.bbox.centre_xy();
            let p = [c[0] + u * ax[0] + v * ay[0], c[1] + u * ax[1] + v * ay[1]];
            let [px, py] = t.world_to_pixel(p);
            total += 1;
            if img.get_pixel(px as u32, py as u32).0 == o.colour {
                hits += 1;
            }
        }
    }
    f64::from(hits) / f64::from(total)
}

#[test]
fn png_decodes_with_requested_size_and_colours_at_boxes() {
    let m = memory();
    for (w, h) in [(640, 480), (300, 500), (1024, 1024)] {
        let opts = BevOptions {
            width: w,
            height: h,
            ..BevOptions::default()
        };
        let vp = render_prompt(&m, PromptFormat::BevText, &opts, &[]).unwrap();
        let png = vp.png.expect("bev+text has an image");
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (w, h));
        for i in 0..m.objects.len() {
            let f = colour_fraction(&img, &m, &opts, i);
            assert!(f > 0.8, "{w}x{h} object {i}: colour at {f:.2} of its box");
        }
        // Each colour is absent far from its box: the chair's colour does not appear at
        // the sofa's centre.
        let t = bev_transform(&m, &opts, None);
        let [px, py] = t.world_to_pixel(m.objects[1].bbox.centre_xy());
        assert_ne!(img.get_pixel(px as u32, py as u32).0, m.objects[3].colour);
        // The legend shows every colour to the right of the map.
        let map_right = (t.origin_px[0] + f64::from(t.map_px[0])) as u32;
        for o in &m.objects {
            let in_legend = img
                .enumerate_pixels()
                .any(|(x, _, p)| x > map_right && p.0 == o.colour);
            assert!(in_legend, "{} missing from the legend", o.label);
        }
        // The camera is drawn in black at its position.
        let [cx, cy] = t.world_to_pixel([1.0, 2.0]);
        assert_eq!(img.get_pixel(cx as u32, cy as u32).0, [0, 0, 0]);
        // Its heading triangle points to +y (up in the image): black above, not below.
        let above = img
            .get_pixel(
                cx as u32,
                (cy - 8.0 * (w.min(h) / 320).max(1) as f64) as u32,
            )
            .0;
        let below = img
            .get_pixel(
                cx as u32,
                (cy + 8.0 * (w.min(h) / 320).max(1) as f64) as u32,
            )
            .0;
        assert_eq!(above, [0, 0, 0]);
        assert_ne!(below, [0, 0, 0]);
    }
}

#[test]
fn text_block_has_metric_coordinates() {
    let m = memory();
    let vp = render_prompt(&m, PromptFormat::Text, &BevOptions::default(), &[]).unwrap();
    assert!(vp.png.is_none());
    assert!(vp.text.contains("1. bed"), "{}", vp.text);
    assert!(vp.text.contains("centre (4.00, 1.00, 0.40)"), "{}", vp.text);
    assert!(
        vp.text.contains("x -1.00..1.00, y -0.80..0.80"),
        "{}",
        vp.text
    );
    assert!(vp.text.contains("floor area 48.8"), "{}", vp.text);
    assert!(
        vp.text.contains("camera: at (1.00, 2.00), heading 90°"),
        "{}",
        vp.text
    );
    assert_eq!(vp.text.lines().count(), 6);
}

#[test]
fn points_format_draws_points_in_object_colours() {
    let m = memory();
    let opts = BevOptions::default();
    let pts: Vec<ObjectPoints> = m
        .objects
        .iter()
        .map(|o| ObjectPoints {
            object_id: o.id,
            points: (0..50)
                .map(|k| {
                    let a = k as f64 * 0.37;
                    let c = o.bbox.centre;
                    [c[0] + 0.2 * a.cos(), c[1] + 0.2 * a.sin(), c[2]]
                })
                .collect(),
        })
        .collect();
    let vp = render_prompt(&m, PromptFormat::Points, &opts, &pts).unwrap();
    let img = image::load_from_memory(&vp.png.unwrap()).unwrap().to_rgb8();
    let t = bev_transform(&m, &opts, Some(&pts));
    for (o, op) in m.objects.iter().zip(&pts) {
        let hits = op
            .points
            .iter()
            .filter(|p| {
                let [px, py] = t.world_to_pixel([p[0], p[1]]);
                img.get_pixel(px as u32, py as u32).0 == o.colour
            })
            .count();
        assert!(hits >= 45, "{}: {hits}/50 points in colour", o.label);
    }
    assert!(!vp.text.contains("centre"));
    assert!(vp.text.contains("2. sofa"));
}

#[test]
fn degenerate_inputs_do_not_panic() {
    let empty = Memory::new("pipeline");
    let vp = render_prompt(&empty, PromptFormat::BevText, &BevOptions::default(), &[]).unwrap();
    assert!(vp.png.is_some());
    let tiny = BevOptions {
        width: 10,
        height: 10,
        ..BevOptions::default()
    };
    assert!(render_prompt(&memory(), PromptFormat::BevText, &tiny, &[]).is_err());
    assert!("bev+text".parse::<PromptFormat>().is_ok());
    assert!("svg".parse::<PromptFormat>().is_err());
}
