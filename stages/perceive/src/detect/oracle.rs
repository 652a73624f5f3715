//! `detect.oracle`: boxes straight from a rendered scene's ground-truth instance image, to
//! measure the geometry stages apart from detection. Everything it produces is labelled
//! oracle (source `detect.oracle`, score 1).

use std::collections::BTreeMap;

use sm_messages::Detection;

use crate::error::{input, Result};
use crate::objects::BoxMask;

pub const ORACLE_KIND: &str = "detect.oracle";

/// One detection per instance id present in `ids` (row-major, `width x height`, 0 =
/// background) that has a label in `labels` and at least `min_pixels` pixels; the box is the
/// pixel extent (`x2`/`y2` exclusive). Sorted by pixel count, largest first.
pub fn oracle_detections<T: Copy + Into<u32>>(
    ids: &[T],
    width: u32,
    height: u32,
    labels: &BTreeMap<u32, String>,
    min_pixels: usize,
) -> Result<Vec<Detection>> {
    Ok(oracle_instances(ids, width, height, labels, min_pixels)?
        .into_iter()
        .map(|(_, d)| d)
        .collect())
}

/// As [`oracle_detections`], with each detection's instance id (for [`oracle_mask`]).
pub fn oracle_instances<T: Copy + Into<u32>>(
    ids: &[T],
    width: u32,
    height: u32,
    labels: &BTreeMap<u32, String>,
    min_pixels: usize,
) -> Result<Vec<(u32, Detection)>> {
    if ids.len() != width as usize * height as usize {
        return Err(input(format!(
            "instance image has {} pixels, {width}x{height} needs {}",
            ids.len(),
            width as usize * height as usize
        )));
    }
    // id -> (x1, y1, x2, y2, count)
    let mut extents: BTreeMap<u32, (u32, u32, u32, u32, usize)> = BTreeMap::new();
    for (i, &id) in ids.iter().enumerate() {
        let id: u32 = id.into();
        if id == 0 {
            continue;
        }
        let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
        let e = extents.entry(id).or_insert((x, y, x, y, 0));
        e.0 = e.0.min(x);
        e.1 = e.1.min(y);
        e.2 = e.2.max(x);
        e.3 = e.3.max(y);
        e.4 += 1;
    }
    let mut found: Vec<(usize, u32, Detection)> = extents
        .into_iter()
        .filter(|(_, e)| e.4 >= min_pixels.max(1))
        .filter_map(|(id, e)| {
            labels.get(&id).map(|label| {
                (
                    e.4,
                    id,
                    Detection {
                        bbox: [e.0 as f32, e.1 as f32, (e.2 + 1) as f32, (e.3 + 1) as f32],
                        label: label.clone(),
                        score: 1.0,
                    },
                )
            })
        })
        .collect();
    found.sort_by_key(|f| std::cmp::Reverse(f.0));
    Ok(found.into_iter().map(|(_, id, d)| (id, d)).collect())
}

/// The ground-truth mask of instance `id` inside `bbox` (oracle).
pub fn oracle_mask<T: Copy + Into<u32>>(
    ids: &[T],
    width: u32,
    height: u32,
    id: u32,
    bbox: [f32; 4],
) -> Result<BoxMask> {
    if ids.len() != width as usize * height as usize {
        return Err(input(format!(
            "instance image has {} pixels, {width}x{height} needs {}",
            ids.len(),
            width as usize * height as usize
        )));
    }
    let x0 = bbox[0].floor().clamp(0.0, width as f32) as u32;
    let y0 = bbox[1].floor().clamp(0.0, height as f32) as u32;
    let x1 = bbox[2].ceil().clamp(0.0, width as f32) as u32;
    let y1 = bbox[3].ceil().clamp(0.0, height as f32) as u32;
    let (w, h) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    let mut bits = Vec::with_capacity(w as usize * h as usize);
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            bits.push(ids[y as usize * width as usize + x as usize].into() == id);
        }
    }
    Ok(BoxMask {
        x0,
        y0,
        width: w,
        height: h,
        bits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_the_pixel_extent_of_each_labelled_id() {
        // 4x3: id 1 at (1,0),(2,1); id 2 at (0,2); id 9 unlabelled.
        let ids: [u8; 12] = [0, 1, 0, 0, 0, 0, 1, 9, 2, 0, 0, 0];
        let labels = BTreeMap::from([(1, String::from("chair")), (2, String::from("table"))]);
        let d = oracle_detections(&ids, 4, 3, &labels, 1).expect("ok");
        assert_eq!(d.len(), 2);
        assert_eq!(
            (d[0].label.as_str(), d[0].bbox),
            ("chair", [1.0, 0.0, 3.0, 2.0])
        );
        assert_eq!(
            (d[1].label.as_str(), d[1].bbox),
            ("table", [0.0, 2.0, 1.0, 3.0])
        );
        assert!(oracle_detections(&ids, 5, 3, &labels, 1).is_err());
        let instances = oracle_instances(&ids, 4, 3, &labels, 1).expect("ok");
        let mask = oracle_mask(&ids, 4, 3, instances[0].0, instances[0].1.bbox).expect("mask");
        assert_eq!((mask.width, mask.height, mask.count()), (2, 2, 2));
    }
}
