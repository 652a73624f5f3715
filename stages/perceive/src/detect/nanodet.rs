//! NanoDet-m 416 (COCO-80). Per stride (8, 16, 32) the graph gives sigmoid class scores
//! `[1, N, 80]` and GFL distance distributions `[1, N, 44]` (left, top, right, bottom x 11
//! bins). Decode: softmax per side, expectation over bins, times the stride, measured from
//! the cell centre; then class-wise NMS.

use sm_messages::Detection;
use sm_onnx::{ImageRef, Input, Manifest, Model, Preprocessing};

use super::{clamp_box, finish, label_of, DetectConfig, Detector};
use crate::error::{PerceiveError, Result};

pub const KIND: &str = "detect.nanodet";
/// Bins per box side (GFL `reg_max + 1`).
const BINS: usize = 11;

pub struct NanoDet {
    model: Model,
    labels: Vec<String>,
    prep: Preprocessing,
    config: DetectConfig,
    /// `(score output, distance output)` names, one pair per stride, finest first.
    heads: Vec<(String, String)>,
}

impl NanoDet {
    /// Loads `detect.nanodet` from the project's manifest.
    pub fn load(config: DetectConfig) -> Result<NanoDet> {
        let manifest = Manifest::discover()?;
        let model = Model::from_manifest(&manifest, KIND, &Default::default())?;
        let labels = manifest.labels(model.entry())?;
        NanoDet::from_model(model, labels, config)
    }

    /// Wraps a loaded model whose manifest lists the score outputs first, then the
    /// distance outputs, each finest stride first.
    pub fn from_model(model: Model, labels: Vec<String>, config: DetectConfig) -> Result<NanoDet> {
        let fail = |message: &str| PerceiveError::Model {
            model: model.name().to_string(),
            message: message.to_string(),
        };
        let prep = model.preprocessing()?;
        let outputs = &model.entry().outputs;
        if outputs.is_empty() || !outputs.len().is_multiple_of(2) {
            return Err(fail(
                "expected score outputs then distance outputs, one of each per stride",
            ));
        }
        let levels = outputs.len() / 2;
        let heads = (0..levels)
            .map(|i| (outputs[i].name.clone(), outputs[levels + i].name.clone()))
            .collect();
        Ok(NanoDet {
            model,
            labels,
            prep,
            config,
            heads,
        })
    }

    fn decode_frame(
        &self,
        outputs: &sm_onnx::Outputs,
        slot: usize,
        frame: &ImageRef<'_>,
    ) -> Result<Vec<Detection>> {
        let sx = frame.width as f32 / self.prep.width as f32;
        let sy = frame.height as f32 / self.prep.height as f32;
        let mut candidates = Vec::new();
        for (score_name, box_name) in &self.heads {
            let (score_shape, scores) = outputs.f32(score_name, 3)?;
            let (box_shape, dists) = outputs.f32(box_name, 3)?;
            let (cells, classes) = (score_shape[1], score_shape[2]);
            let side = (cells as f64).sqrt().round() as usize;
            let batch_ok = score_shape[0] > slot && box_shape[0] > slot;
            if !batch_ok
                || side * side != cells
                || box_shape[1] != cells
                || box_shape[2] != 4 * BINS
            {
                return Err(PerceiveError::Model {
                    model: KIND.to_string(),
                    message: format!("head shapes {score_shape:?} / {box_shape:?} are not a square grid with 4x{BINS} bins"),
                });
            }
            let stride = self.prep.width as f32 / side as f32;
            let scores = &scores[slot * cells * classes..(slot + 1) * cells * classes];
            let dists = &dists[slot * cells * 4 * BINS..(slot + 1) * cells * 4 * BINS];
            for cell in 0..cells {
                let row = &scores[cell * classes..(cell + 1) * classes];
                let Some((class, &score)) =
                    row.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))
                else {
                    continue;
                };
                if score < self.config.score_threshold {
                    continue;
                }
                let cx = ((cell % side) as f32 + 0.5) * stride;
                let cy = ((cell / side) as f32 + 0.5) * stride;
                let d = &dists[cell * 4 * BINS..(cell + 1) * 4 * BINS];
                let side_distance = |k: usize| expected_bin(&d[k * BINS..(k + 1) * BINS]) * stride;
                let bbox = [
                    (cx - side_distance(0)) * sx,
                    (cy - side_distance(1)) * sy,
                    (cx + side_distance(2)) * sx,
                    (cy + side_distance(3)) * sy,
                ];
                candidates.push(Detection {
                    bbox: clamp_box(bbox, frame.width, frame.height),
                    label: label_of(&self.labels, class),
                    score,
                });
            }
        }
        Ok(finish(candidates, &self.config))
    }
}

/// Expectation of the bin index under the softmax of the logits.
fn expected_bin(logits: &[f32]) -> f32 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let (mut total, mut weighted) = (0.0f32, 0.0f32);
    for (k, &l) in logits.iter().enumerate() {
        let e = (l - max).exp();
        total += e;
        weighted += e * k as f32;
    }
    if total > 0.0 {
        weighted / total
    } else {
        0.0
    }
}

impl Detector for NanoDet {
    fn kind(&self) -> &str {
        KIND
    }

    fn detect(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<Vec<Detection>>> {
        let (input_name, _) = self.model.io_names()?;
        let mut all = Vec::with_capacity(frames.len());
        for range in self.model.batches(frames.len(), self.config.batch_size) {
            let batch = &frames[range];
            let tensor = self.prep.batch_tensor(batch)?;
            let outputs = self.model.run(&[Input::f32(
                &input_name,
                self.prep.batch_shape(batch.len()),
                &tensor,
            )])?;
            for (slot, frame) in batch.iter().enumerate() {
                all.push(self.decode_frame(&outputs, slot, frame)?);
            }
        }
        Ok(all)
    }
}

#[cfg(test)]
mod tests {
    use super::expected_bin;

    #[test]
    fn expectation_of_a_peaked_distribution_is_its_bin() {
        let mut logits = [-20.0f32; 11];
        logits[3] = 20.0;
        assert!((expected_bin(&logits) - 3.0).abs() < 1e-4);
        assert!((expected_bin(&[0.0; 11]) - 5.0).abs() < 1e-4);
    }
}
