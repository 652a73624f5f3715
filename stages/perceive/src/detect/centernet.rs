//! CenterNet MobileNetV3 (COCO-80): the graph already decodes its heads into 100 rows of
//! `x1, y1, x2, y2, score, class` in 512x512 input pixels; we scale them back to the frame.

use sm_messages::Detection;
use sm_onnx::{ImageRef, Input, Manifest, Model, Preprocessing};

use super::{clamp_box, finish, label_of, DetectConfig, Detector};
use crate::error::{PerceiveError, Result};

pub const KIND: &str = "detect.centernet";

pub struct CenterNet {
    model: Model,
    labels: Vec<String>,
    prep: Preprocessing,
    config: DetectConfig,
}

impl CenterNet {
    /// Loads `detect.centernet` from the project's manifest.
    pub fn load(config: DetectConfig) -> Result<CenterNet> {
        let manifest = Manifest::discover()?;
        let model = Model::from_manifest(&manifest, KIND, &Default::default())?;
        let labels = manifest.labels(model.entry())?;
        CenterNet::from_model(model, labels, config)
    }

    /// Wraps an already loaded model with the CenterNet signature.
    pub fn from_model(
        model: Model,
        labels: Vec<String>,
        config: DetectConfig,
    ) -> Result<CenterNet> {
        let prep = model.preprocessing()?;
        Ok(CenterNet {
            model,
            labels,
            prep,
            config,
        })
    }
}

impl Detector for CenterNet {
    fn kind(&self) -> &str {
        KIND
    }

    fn detect(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<Vec<Detection>>> {
        let (input_name, output_name) = self.model.io_names()?;
        let mut all = Vec::with_capacity(frames.len());
        for range in self.model.batches(frames.len(), self.config.batch_size) {
            let batch = &frames[range];
            let tensor = self.prep.batch_tensor(batch)?;
            let outputs = self.model.run(&[Input::f32(
                &input_name,
                self.prep.batch_shape(batch.len()),
                &tensor,
            )])?;
            let (shape, rows) = outputs.f32(&output_name, 3)?;
            if shape[2] != 6 || shape[0] != batch.len() {
                return Err(PerceiveError::Model {
                    model: KIND.to_string(),
                    message: format!(
                        "detections have shape {shape:?}, expected [{}, N, 6]",
                        batch.len()
                    ),
                });
            }
            let per_frame = shape[1] * 6;
            for (frame, rows) in batch.iter().zip(rows.chunks(per_frame)) {
                let sx = frame.width as f32 / self.prep.width as f32;
                let sy = frame.height as f32 / self.prep.height as f32;
                let candidates = rows
                    .chunks_exact(6)
                    .filter(|r| r[4].is_finite() && r[5] >= 0.0)
                    .map(|r| Detection {
                        bbox: clamp_box(
                            [r[0] * sx, r[1] * sy, r[2] * sx, r[3] * sy],
                            frame.width,
                            frame.height,
                        ),
                        label: label_of(&self.labels, r[5].round() as usize),
                        score: r[4],
                    })
                    .collect();
                all.push(finish(candidates, &self.config));
            }
        }
        Ok(all)
    }
}
