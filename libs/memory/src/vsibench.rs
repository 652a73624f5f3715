//! Ground-truth memories from VSI-Bench's `arkitscenes_meta_info_val.json`.
//!
//! Per box, `normalizedAxes` is a row-major 3x3 whose rows are the box's local axes and
//! `axesLengths` the full extents along them. A memory box is a prism about +z, so:
//! the row most aligned with z is the height axis; the first of the two remaining rows (in
//! file order) becomes the memory box's local x, whose floor-plane direction gives the yaw;
//! `size = [len(first horizontal), len(second horizontal), len(height)]`. The longest
//! dimension is therefore exactly VSI-Bench's `max(axesLengths)`. The few slightly tilted
//! boxes (TVs, a few degrees) are levelled by this reading.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::colour::palette;
use crate::geometry::objects_extent;
use crate::{Memory, MemoryObject, OrientedBox, RoomExtent};

/// Provenance string of memories built here.
pub const PROVENANCE: &str = "ground_truth";

#[derive(Debug, thiserror::Error)]
pub enum VsibenchError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not valid JSON: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        path: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{path}: no scene `{scene}`")]
    NoScene { path: PathBuf, scene: String },
}

/// Every scene of the meta file as `(scene_id, ground-truth memory)`, sorted by scene id.
pub fn load(meta_json_path: impl AsRef<Path>) -> Result<Vec<(String, Memory)>, VsibenchError> {
    let path = meta_json_path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| VsibenchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// One scene of the meta file.
pub fn load_scene(meta_json_path: impl AsRef<Path>, scene: &str) -> Result<Memory, VsibenchError> {
    let path = meta_json_path.as_ref();
    load(path)?
        .into_iter()
        .find(|(id, _)| id == scene)
        .map(|(_, m)| m)
        .ok_or_else(|| VsibenchError::NoScene {
            path: path.to_path_buf(),
            scene: scene.to_string(),
        })
}

/// Parse meta-file text; `origin` names it in errors.
pub fn parse(text: &str, origin: impl AsRef<Path>) -> Result<Vec<(String, Memory)>, VsibenchError> {
    let path = origin.as_ref();
    let root: Value = serde_json::from_str(text).map_err(|e| VsibenchError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let ctx = Ctx { path };
    let scenes = ctx.object(&root, "(document)")?;
    let mut ids: Vec<&String> = scenes.keys().collect();
    ids.sort();
    ids.into_iter()
        .map(|id| Ok((id.clone(), ctx.scene(id, &scenes[id.as_str()])?)))
        .collect()
}

/// A box in the meta file's own terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetaBox {
    pub centroid: [f64; 3],
    pub axes_lengths: [f64; 3],
    /// Row-major; rows are local axes.
    pub normalized_axes: [[f64; 3]; 3],
}

impl MetaBox {
    /// The memory box of this meta box (see the module doc for the reading).
    pub fn to_oriented_box(&self) -> OrientedBox {
        let rows = self.normalized_axes;
        let h = (0..3)
            .max_by(|&a, &b| rows[a][2].abs().total_cmp(&rows[b][2].abs()))
            .unwrap_or(2);
        let horizontal: Vec<usize> = (0..3).filter(|&i| i != h).collect();
        let (i1, i2) = (horizontal[0], horizontal[1]);
        let yaw = rows[i1][1].atan2(rows[i1][0]);
        OrientedBox {
            centre: self.centroid,
            size: [
                self.axes_lengths[i1],
                self.axes_lengths[i2],
                self.axes_lengths[h],
            ],
            yaw,
        }
    }
}

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, field: &str, reason: impl Into<String>) -> VsibenchError {
        VsibenchError::Field {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    fn object<'v>(
        &self,
        v: &'v Value,
        field: &str,
    ) -> Result<&'v Map<String, Value>, VsibenchError> {
        v.as_object()
            .ok_or_else(|| self.err(field, "expected an object"))
    }

    fn get<'v>(
        &self,
        m: &'v Map<String, Value>,
        key: &str,
        field: &str,
    ) -> Result<&'v Value, VsibenchError> {
        m.get(key)
            .ok_or_else(|| self.err(&format!("{field}.{key}"), "missing"))
    }

    fn numbers<const N: usize>(&self, v: &Value, field: &str) -> Result<[f64; N], VsibenchError> {
        let a = v
            .as_array()
            .ok_or_else(|| self.err(field, format!("expected an array of {N} numbers")))?;
        if a.len() != N {
            return Err(self.err(field, format!("expected {N} numbers, got {}", a.len())));
        }
        let mut out = [0.0; N];
        for (k, x) in a.iter().enumerate() {
            out[k] = x
                .as_f64()
                .filter(|f| f.is_finite())
                .ok_or_else(|| self.err(&format!("{field}[{k}]"), "expected a finite number"))?;
        }
        Ok(out)
    }

    fn scene(&self, id: &str, v: &Value) -> Result<Memory, VsibenchError> {
        let m = self.object(v, id)?;
        let room_size = self
            .get(m, "room_size", id)?
            .as_f64()
            .filter(|a| a.is_finite() && *a >= 0.0)
            .ok_or_else(|| self.err(&format!("{id}.room_size"), "expected a number >= 0"))?;
        let bbox_field = format!("{id}.object_bbox");
        let bboxes = self.object(self.get(m, "object_bbox", id)?, &bbox_field)?;
        let mut categories: Vec<&String> = bboxes.keys().collect();
        categories.sort();
        let mut boxes: Vec<(String, OrientedBox)> = Vec::new();
        for cat in categories {
            let field = format!("{bbox_field}.{cat}");
            let list = bboxes[cat.as_str()]
                .as_array()
                .ok_or_else(|| self.err(&field, "expected an array of boxes"))?;
            for (i, b) in list.iter().enumerate() {
                let bf = format!("{field}[{i}]");
                boxes.push((cat.clone(), self.meta_box(b, &bf)?.to_oriented_box()));
            }
        }
        let colours = palette(boxes.len());
        let mut memory = Memory::new(PROVENANCE);
        memory.objects = boxes
            .into_iter()
            .zip(colours)
            .enumerate()
            .map(|(i, ((label, bbox), colour))| MemoryObject {
                id: i as u32,
                label,
                colour,
                bbox,
                point_count: 0,
                frames_seen: Vec::new(),
                first_seen_frame: None,
            })
            .collect();
        let ext = objects_extent(&memory);
        memory.room = Some(RoomExtent {
            min: ext.as_ref().map_or([0.0; 3], |e| e.min),
            max: ext.as_ref().map_or([0.0; 3], |e| e.max),
            floor_area_m2: Some(room_size),
        });
        Ok(memory)
    }

    fn meta_box(&self, v: &Value, field: &str) -> Result<MetaBox, VsibenchError> {
        let m = self.object(v, field)?;
        let centroid = self.numbers::<3>(
            self.get(m, "centroid", field)?,
            &format!("{field}.centroid"),
        )?;
        let axes_lengths = self.numbers::<3>(
            self.get(m, "axesLengths", field)?,
            &format!("{field}.axesLengths"),
        )?;
        if axes_lengths.iter().any(|l| *l < 0.0) {
            return Err(self.err(&format!("{field}.axesLengths"), "negative length"));
        }
        let flat = self.numbers::<9>(
            self.get(m, "normalizedAxes", field)?,
            &format!("{field}.normalizedAxes"),
        )?;
        let normalized_axes = [
            [flat[0], flat[1], flat[2]],
            [flat[3], flat[4], flat[5]],
            [flat[6], flat[7], flat[8]],
        ];
        Ok(MetaBox {
            centroid,
            axes_lengths,
            normalized_axes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const META: &str = r#"{
      "s1": {"room_size": 12.5, "room_center": [0,0,0], "object_counts": {"chair": 2, "bed": 1},
        "object_bbox": {
          "chair": [
            {"centroid": [1, 2, 0.4], "axesLengths": [0.5, 0.6, 0.8],
             "normalizedAxes": [0, 1, 0, -1, 0, 0, 0, 0, 1], "min": [0,0,0], "max": [0,0,0]},
            {"centroid": [3, 2, 0.4], "axesLengths": [0.5, 0.6, 0.8],
             "normalizedAxes": [0, 0, 1, 1, 0, 0, 0, 1, 0], "min": [0,0,0], "max": [0,0,0]}
          ],
          "bed": [
            {"centroid": [0, 0, 0.3], "axesLengths": [2.0, 1.6, 0.6],
             "normalizedAxes": [1, 0, 0, 0, 1, 0, 0, 0, 1], "min": [0,0,0], "max": [0,0,0]}
          ]}}}"#;

    #[test]
    fn reads_boxes_with_height_axis_and_yaw() {
        let scenes = parse(META, "meta.json").unwrap();
        assert_eq!(scenes.len(), 1);
        let (id, m) = &scenes[0];
        assert_eq!(id, "s1");
        assert_eq!(m.provenance, "ground_truth");
        assert_eq!(m.objects.len(), 3);
        assert_eq!(m.count("chairs"), 2);
        assert_eq!(m.room.as_ref().unwrap().floor_area_m2, Some(12.5));
        // Sorted categories: bed first.
        assert_eq!(m.objects[0].label, "bed");
        let c0 = &m.objects[1].bbox;
        assert!((c0.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(c0.size, [0.5, 0.6, 0.8]);
        // Second chair: height is the first row (axis 0), horizontal rows 1 and 2.
        let c1 = &m.objects[2].bbox;
        assert_eq!(c1.size, [0.6, 0.8, 0.5]);
        assert!(c1.yaw.abs() < 1e-12);
        // Unique colours.
        assert_ne!(m.objects[0].colour, m.objects[1].colour);
        m.validate().unwrap();
    }

    #[test]
    fn errors_name_the_field() {
        let bad = META.replace(
            "\"axesLengths\": [2.0, 1.6, 0.6]",
            "\"axesLengths\": [2.0, 1.6]",
        );
        let e = parse(&bad, "meta.json").unwrap_err().to_string();
        assert!(
            e.contains("meta.json") && e.contains("s1.object_bbox.bed[0].axesLengths"),
            "{e}"
        );
        let bad = META.replace("\"room_size\": 12.5,", "");
        let e = parse(&bad, "meta.json").unwrap_err().to_string();
        assert!(e.contains("s1.room_size"), "{e}");
    }
}
