//! The loader on the bundled VSI-Bench layouts: counts, sizes and bounds agree with the file.

use std::path::PathBuf;

use sm_memory::geometry::box_distance;
use sm_memory::vsibench;

fn meta_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/vsibench/arkitscenes_meta_info_val.json")
}

#[test]
fn all_scenes_load_and_match_the_file() {
    let path = meta_path();
    let scenes = vsibench::load(&path).unwrap();
    assert_eq!(scenes.len(), 150);
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut checked = 0;
    for (id, memory) in &scenes {
        memory.validate().unwrap();
        let scene = &raw[id.as_str()];
        let area = scene["room_size"].as_f64().unwrap();
        assert_eq!(memory.room.as_ref().unwrap().floor_area_m2, Some(area));
        for (cat, n) in scene["object_counts"].as_object().unwrap() {
            assert_eq!(memory.count(cat) as u64, n.as_u64().unwrap(), "{id} {cat}");
        }
        for (cat, boxes) in scene["object_bbox"].as_object().unwrap() {
            let ours: Vec<_> = memory.objects_of(cat).collect();
            for (b, o) in boxes.as_array().unwrap().iter().zip(&ours) {
                let lengths: Vec<f64> = b["axesLengths"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let longest = lengths.iter().copied().fold(0.0, f64::max) * 100.0;
                assert!((o.bbox.longest_dimension_cm() - longest).abs() < 1e-9);
                // For level boxes (tilt under 1 mrad) the file's min/max are our corners' bounds
                // to within a millimetre.
                let axes = b["normalizedAxes"].as_array().unwrap();
                if axes[8].as_f64().unwrap().abs() > 1.0 - 5e-7 {
                    let (lo, hi) = o.bbox.aabb();
                    for k in 0..3 {
                        let fmin = b["min"][k].as_f64().unwrap();
                        let fmax = b["max"][k].as_f64().unwrap();
                        assert!((lo[k] - fmin).abs() < 1e-3, "{id} {cat} min {k}");
                        assert!((hi[k] - fmax).abs() < 1e-3, "{id} {cat} max {k}");
                    }
                    checked += 1;
                }
            }
        }
        // Distances are symmetric and zero to self.
        for a in &memory.objects {
            assert_eq!(box_distance(&a.bbox, &a.bbox), 0.0);
            for b in &memory.objects {
                let d1 = box_distance(&a.bbox, &b.bbox);
                let d2 = box_distance(&b.bbox, &a.bbox);
                assert!((d1 - d2).abs() < 1e-9);
            }
        }
    }
    assert!(checked > 700, "only {checked} level boxes checked");
}
