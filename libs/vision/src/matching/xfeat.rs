//! XFeat keypoints and descriptors from the backbone's three outputs:
//! `keypoint_logits` (softmax over 65, drop the dustbin, pixel-shuffle the 64 cells to a
//! full-resolution heatmap), 5x5 non-maximum suppression, score = heat x reliability,
//! top-k, descriptors sampled bilinearly from the L2-normalised `feats` and normalised again.

use sm_onnx::{Input, Manifest, Model, Preprocessing};

use super::mutual::MutualMatcher;
use crate::error::{input, Result, VisionError};
use crate::image_io::RgbImage;

pub const KIND: &str = "match.xfeat";
/// Backbone output stride and the side of a keypoint cell.
const CELL: usize = 8;
/// Image sides must be multiples of this.
const ALIGN: u32 = 32;

/// Matching parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct XFeatConfig {
    /// Keypoints kept per frame, best first.
    pub top_k: usize,
    /// Heatmap threshold before NMS.
    pub detection_threshold: f32,
    /// Mutual nearest neighbours below this cosine are dropped.
    pub min_cosine: f32,
    /// Same-sized frames per backbone call.
    pub batch_size: usize,
}

impl Default for XFeatConfig {
    fn default() -> Self {
        XFeatConfig {
            top_k: 4096,
            detection_threshold: 0.05,
            min_cosine: 0.82,
            batch_size: 2,
        }
    }
}

/// Keypoints of one frame, in frame pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    pub keypoints: Vec<[f32; 2]>,
    pub scores: Vec<f32>,
    /// Row-major `keypoints.len() x dim`, unit length rows.
    pub descriptors: Vec<f32>,
    pub dim: usize,
}

/// Boxes to restrict matching to: `(left frame boxes, right frame boxes)`.
pub type BoxPair<'a> = (&'a [[f32; 4]], &'a [[f32; 4]]);

/// A match between keypoint `a` of the first frame and `b` of the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub a: usize,
    pub b: usize,
    pub cosine: f32,
}

pub struct XFeat {
    model: Model,
    prep: Preprocessing,
    matcher: Option<MutualMatcher>,
    pub config: XFeatConfig,
}

impl XFeat {
    /// Loads `match.xfeat` from the project's manifest.
    pub fn load(config: XFeatConfig) -> Result<XFeat> {
        let manifest = Manifest::discover()?;
        XFeat::from_model(
            Model::from_manifest(&manifest, KIND, &Default::default())?,
            config,
        )
    }

    pub fn from_model(model: Model, config: XFeatConfig) -> Result<XFeat> {
        let prep = model.preprocessing()?;
        Ok(XFeat {
            model,
            prep,
            matcher: None,
            config,
        })
    }

    /// Features of each frame. Frames are cropped (top-left, coordinates unchanged) to
    /// multiples of 32. `boxes[i]`, when given, keeps only keypoints inside frame `i`'s boxes.
    pub fn features(
        &mut self,
        frames: &[&RgbImage],
        boxes: Option<&[Vec<[f32; 4]>]>,
    ) -> Result<Vec<Features>> {
        if let Some(boxes) = boxes {
            if boxes.len() != frames.len() {
                return Err(input(format!(
                    "{} box lists for {} frames",
                    boxes.len(),
                    frames.len()
                )));
            }
        }
        let cropped: Vec<RgbImage> = frames
            .iter()
            .map(|f| {
                let (w, h) = (f.width / ALIGN * ALIGN, f.height / ALIGN * ALIGN);
                if w == 0 || h == 0 {
                    Err(input(format!(
                        "frame {}x{} is smaller than {ALIGN}x{ALIGN}",
                        f.width, f.height
                    )))
                } else {
                    f.crop(w, h)
                }
            })
            .collect::<Result<_>>()?;
        let mut out = Vec::with_capacity(frames.len());
        let mut start = 0;
        while start < cropped.len() {
            // A batch: consecutive frames of one size, at most batch_size.
            let (w, h) = (cropped[start].width, cropped[start].height);
            let mut end = start + 1;
            while end < cropped.len()
                && end - start < self.config.batch_size.max(1)
                && cropped[end].width == w
                && cropped[end].height == h
            {
                end += 1;
            }
            let batch = &cropped[start..end];
            let mut prep = self.prep.clone();
            prep.width = w;
            prep.height = h;
            let views: Vec<_> = batch.iter().map(RgbImage::view).collect();
            let tensor = prep.batch_tensor(&views)?;
            let outputs =
                self.model
                    .run(&[Input::f32("image", prep.batch_shape(batch.len()), &tensor)])?;
            let (feat_shape, feats) = outputs.f32("feats", 4)?;
            let (logit_shape, logits) = outputs.f32("keypoint_logits", 4)?;
            let (rel_shape, reliability) = outputs.f32("heatmap", 4)?;
            let (h8, w8) = (h as usize / CELL, w as usize / CELL);
            let dim = feat_shape[1];
            let batch_ok = [feat_shape[0], logit_shape[0], rel_shape[0]] == [batch.len(); 3];
            if !batch_ok
                || logit_shape[1..] != [CELL * CELL + 1, h8, w8]
                || feat_shape[2..] != [h8, w8]
                || rel_shape[1..] != [1, h8, w8]
            {
                return Err(VisionError::Model {
                    model: KIND.to_string(),
                    message: format!("unexpected output shapes {feat_shape:?} {logit_shape:?} {rel_shape:?} for {w}x{h}"),
                });
            }
            for slot in 0..batch.len() {
                let cells = h8 * w8;
                let frame_feats = &feats[slot * dim * cells..(slot + 1) * dim * cells];
                let frame_logits = &logits[slot * 65 * cells..(slot + 1) * 65 * cells];
                let frame_rel = &reliability[slot * cells..(slot + 1) * cells];
                let frame_boxes = boxes.map(|b| b[start + slot].as_slice());
                out.push(self.frame_features(
                    frame_feats,
                    frame_logits,
                    frame_rel,
                    dim,
                    w8,
                    h8,
                    frame_boxes,
                ));
            }
            start = end;
        }
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn frame_features(
        &self,
        feats: &[f32],
        logits: &[f32],
        reliability: &[f32],
        dim: usize,
        w8: usize,
        h8: usize,
        boxes: Option<&[[f32; 4]]>,
    ) -> Features {
        let (w, h) = (w8 * CELL, h8 * CELL);
        let heat = full_resolution_heatmap(logits, w8, h8);
        let peaks = nms5(&heat, w, h, self.config.detection_threshold);
        let inside = |x: usize, y: usize| {
            boxes.is_none_or(|bs| {
                bs.iter().any(|b| {
                    (x as f32) >= b[0]
                        && (x as f32) < b[2]
                        && (y as f32) >= b[1]
                        && (y as f32) < b[3]
                })
            })
        };
        let mut scored: Vec<(f32, usize, usize)> = peaks
            .into_iter()
            .filter(|&(x, y)| inside(x, y))
            .map(|(x, y)| {
                let r = sample(reliability, 1, w8, h8, x as f32, y as f32, w, h);
                (heat[y * w + x] * r[0], x, y)
            })
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        scored.truncate(self.config.top_k);
        let normalised = normalise_channels(feats, dim, w8 * h8);
        let mut features = Features {
            keypoints: Vec::new(),
            scores: Vec::new(),
            descriptors: Vec::new(),
            dim,
        };
        for (score, x, y) in scored {
            let d = crate::embed::l2_normalised(&sample(
                &normalised,
                dim,
                w8,
                h8,
                x as f32,
                y as f32,
                w,
                h,
            ));
            features.keypoints.push([x as f32, y as f32]);
            features.scores.push(score);
            features.descriptors.extend(d);
        }
        features
    }

    /// Mutual nearest neighbour matches between two frames' features.
    pub fn match_features(&mut self, a: &Features, b: &Features) -> Result<Vec<Match>> {
        if a.dim != b.dim {
            return Err(input(format!(
                "descriptor sizes differ: {} vs {}",
                a.dim, b.dim
            )));
        }
        if self.matcher.as_ref().is_none_or(|m| m.dim() != a.dim) {
            self.matcher = Some(MutualMatcher::new(a.dim)?);
        }
        let Some(matcher) = self.matcher.as_mut() else {
            return Ok(Vec::new());
        };
        let pairs = matcher.matches(&a.descriptors, &b.descriptors, self.config.min_cosine)?;
        Ok(pairs
            .into_iter()
            .map(|(a, b, cosine)| Match { a, b, cosine })
            .collect())
    }

    /// Features of both frames (one batch) and their matches.
    pub fn match_frames(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        boxes: Option<BoxPair<'_>>,
    ) -> Result<(Features, Features, Vec<Match>)> {
        let box_lists = boxes.map(|(l, r)| vec![l.to_vec(), r.to_vec()]);
        let mut features = self.features(&[left, right], box_lists.as_deref())?;
        let (Some(b), Some(a)) = (features.pop(), features.pop()) else {
            return Err(input("feature extraction returned fewer than two frames"));
        };
        let matches = self.match_features(&a, &b)?;
        Ok((a, b, matches))
    }
}

/// Matches as `(pixel in a, pixel in b, cosine)`, the form alignment consumes.
pub fn pixel_matches(a: &Features, b: &Features, matches: &[Match]) -> Vec<super::PixelMatch> {
    matches
        .iter()
        .filter_map(|m| Some((*a.keypoints.get(m.a)?, *b.keypoints.get(m.b)?, m.cosine)))
        .collect()
}

/// Softmax over the 65 channels of every cell, dustbin dropped, the 64 cell probabilities
/// spread over the cell's 8x8 pixels (`pixel_shuffle`: channel `dy * 8 + dx`).
fn full_resolution_heatmap(logits: &[f32], w8: usize, h8: usize) -> Vec<f32> {
    let (w, cells) = (w8 * CELL, w8 * h8);
    let mut heat = vec![0.0f32; cells * CELL * CELL];
    let mut channel = [0.0f32; CELL * CELL + 1];
    for cy in 0..h8 {
        for cx in 0..w8 {
            let cell = cy * w8 + cx;
            for (c, v) in channel.iter_mut().enumerate() {
                *v = logits[c * cells + cell];
            }
            let max = channel.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let total: f32 = channel.iter().map(|v| (v - max).exp()).sum();
            for dy in 0..CELL {
                for dx in 0..CELL {
                    let p = (channel[dy * CELL + dx] - max).exp() / total;
                    heat[(cy * CELL + dy) * w + cx * CELL + dx] = p;
                }
            }
        }
    }
    heat
}

/// Pixels that are the maximum of their 5x5 window and above the threshold.
fn nms5(heat: &[f32], w: usize, h: usize, threshold: f32) -> Vec<(usize, usize)> {
    const R: usize = 2;
    let mut row_max = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (lo, hi) = (x.saturating_sub(R), (x + R).min(w - 1));
            row_max[y * w + x] = heat[y * w + lo..=y * w + hi]
                .iter()
                .copied()
                .fold(f32::NEG_INFINITY, f32::max);
        }
    }
    let mut peaks = Vec::new();
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(R), (y + R).min(h - 1));
        for x in 0..w {
            let v = heat[y * w + x];
            if v > threshold && (lo..=hi).all(|yy| row_max[yy * w + x] <= v) {
                peaks.push((x, y));
            }
        }
    }
    peaks
}

/// Every cell's `dim` channels scaled to unit length (the backbone's descriptors are
/// normalised before sampling, as in XFeat).
fn normalise_channels(feats: &[f32], dim: usize, cells: usize) -> Vec<f32> {
    let mut out = feats.to_vec();
    for cell in 0..cells {
        let norm = (0..dim)
            .map(|c| feats[c * cells + cell].powi(2))
            .sum::<f32>()
            .sqrt();
        if norm > 0.0 {
            for c in 0..dim {
                out[c * cells + cell] /= norm;
            }
        }
    }
    out
}

/// Bilinear sample of a `[dim, h8, w8]` map at full-resolution pixel `(x, y)`, using the
/// grid convention of XFeat's sparse interpolation (`grid_sample`, `align_corners=False`,
/// `grid = 2x/(W-1) - 1`), clamped at the borders.
#[allow(clippy::too_many_arguments)]
fn sample(
    map: &[f32],
    dim: usize,
    w8: usize,
    h8: usize,
    x: f32,
    y: f32,
    w: usize,
    h: usize,
) -> Vec<f32> {
    let u = (x * w8 as f32 / (w.max(2) - 1) as f32 - 0.5).clamp(0.0, (w8 - 1) as f32);
    let v = (y * h8 as f32 / (h.max(2) - 1) as f32 - 0.5).clamp(0.0, (h8 - 1) as f32);
    let (u0, v0) = (u.floor() as usize, v.floor() as usize);
    let (u1, v1) = ((u0 + 1).min(w8 - 1), (v0 + 1).min(h8 - 1));
    let (fu, fv) = (u - u0 as f32, v - v0 as f32);
    let cells = w8 * h8;
    (0..dim)
        .map(|c| {
            let at = |uu: usize, vv: usize| map[c * cells + vv * w8 + uu];
            let top = at(u0, v0) + (at(u1, v0) - at(u0, v0)) * fu;
            let bottom = at(u0, v1) + (at(u1, v1) - at(u0, v1)) * fu;
            top + (bottom - top) * fv
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_shuffle_places_cell_channels_row_major() {
        // One cell (w8 = h8 = 1): channel 9 = (dy 1, dx 1) dominates.
        let mut logits = vec![0.0f32; 65];
        logits[9] = 10.0;
        let heat = full_resolution_heatmap(&logits, 1, 1);
        let (best, _) = heat
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("non-empty");
        assert_eq!(best, 8 + 1);
    }

    #[test]
    fn nms_keeps_isolated_peaks_only() {
        let (w, h) = (10, 10);
        let mut heat = vec![0.0f32; 100];
        heat[2 * w + 2] = 0.9;
        heat[2 * w + 3] = 0.5; // inside the first peak's window
        heat[8 * w + 8] = 0.6;
        heat[5 * w + 5] = 0.01; // below threshold
        assert_eq!(nms5(&heat, w, h, 0.05), vec![(2, 2), (8, 8)]);
    }
}
