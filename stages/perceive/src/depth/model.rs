//! `depth.model`: any monocular depth ONNX with the Depth-Anything-V2 signature
//! `[1,3,H,W] -> [1,H,W]` (518 for the public exports). Input size, normalisation and
//! whether the output is metric depth, relative depth or relative disparity come from the
//! model's manifest entry (`output_kind`), so a user's export is a manifest entry away.

use sm_onnx::{resize_plane, ImageRef, Input, Manifest, Model, Preprocessing};

use super::DepthMap;
use crate::detect::{chunks, fixed_batch, io_names};
use crate::error::{PerceiveError, Result};

/// What a depth model's output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// Metres.
    Metric,
    /// Relative depth (larger = farther), known up to scale and shift.
    RelativeDepth,
    /// Relative inverse depth (larger = nearer, Depth-Anything-V2 relative), up to scale
    /// and shift.
    RelativeDisparity,
}

impl OutputKind {
    /// Parses a manifest `output_kind`.
    pub fn parse(text: &str) -> Option<OutputKind> {
        match text {
            "metric" => Some(OutputKind::Metric),
            "relative_depth" => Some(OutputKind::RelativeDepth),
            "relative_disparity" | "relative" => Some(OutputKind::RelativeDisparity),
            _ => None,
        }
    }
}

pub struct DepthModel {
    model: Model,
    prep: Preprocessing,
    kind: OutputKind,
    batch_size: usize,
}

impl DepthModel {
    /// Loads a depth model by manifest name.
    pub fn load(manifest: &Manifest, name: &str, batch_size: usize) -> Result<DepthModel> {
        let model = Model::from_manifest(manifest, name, &Default::default())?;
        DepthModel::from_model(model, batch_size)
    }

    /// Checks a loaded model's entry for the depth signature and reads its settings.
    pub fn from_model(model: Model, batch_size: usize) -> Result<DepthModel> {
        let fail = |message: String| PerceiveError::Model {
            model: model.name().to_string(),
            message,
        };
        let entry = model.entry();
        let prep = entry
            .preprocessing
            .clone()
            .ok_or_else(|| fail(String::from("manifest entry has no [preprocessing]")))?;
        let kind_text = entry.output_kind.as_deref().unwrap_or("");
        let kind = OutputKind::parse(kind_text).ok_or_else(|| {
            fail(format!(
                "output_kind `{kind_text}` must be metric, relative_depth or relative_disparity"
            ))
        })?;
        let input_ok = entry.inputs.len() == 1
            && entry.inputs[0].shape.len() == 4
            && entry.inputs[0].shape[1] == 3;
        let output_ok = entry.outputs.first().is_some_and(|o| o.shape.len() == 3);
        if !input_ok || !output_ok {
            return Err(fail(String::from(
                "expected one input [b,3,H,W] and an output [b,H,W]",
            )));
        }
        Ok(DepthModel {
            model,
            prep,
            kind,
            batch_size,
        })
    }

    pub fn kind(&self) -> OutputKind {
        self.kind
    }

    pub fn name(&self) -> &str {
        self.model.name()
    }

    /// Depth of each frame, resized back to that frame's size.
    pub fn predict(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<DepthMap>> {
        let (input_name, output_name) = io_names(&self.model)?;
        let mut maps = Vec::with_capacity(frames.len());
        for range in chunks(frames.len(), self.batch_size, fixed_batch(&self.model)) {
            let batch = &frames[range];
            let tensor = self.prep.batch_tensor(batch)?;
            let outputs = self.model.run(&[Input::f32(
                &input_name,
                self.prep.batch_shape(batch.len()),
                &tensor,
            )])?;
            let (shape, values) = outputs.f32(&output_name, 3)?;
            let (oh, ow) = (shape[1], shape[2]);
            if shape[0] != batch.len() || oh == 0 || ow == 0 {
                return Err(PerceiveError::Model {
                    model: self.name().to_string(),
                    message: format!("output shape {shape:?} for a batch of {}", batch.len()),
                });
            }
            for (frame, plane) in batch.iter().zip(values.chunks_exact(oh * ow)) {
                let resized =
                    resize_plane(plane, ow, oh, frame.width as usize, frame.height as usize);
                maps.push(DepthMap {
                    width: frame.width,
                    height: frame.height,
                    values: resized,
                    kind: self.kind,
                });
            }
        }
        Ok(maps)
    }
}
