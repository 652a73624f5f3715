//! `depth.model`: any monocular depth ONNX with one image input, `[b,3,H,W]` (NCHW, the
//! Depth-Anything-V2 exports at 518) or `[b,H,W,3]` (NHWC, as the manifest's preprocessing
//! `layout` says; PyDNet++ at 640x448), and one depth plane per image out, `[b,H,W]`,
//! `[b,H,W,1]` or `[b,1,H,W]`. Input size, normalisation and whether the output is metric
//! depth, relative depth or relative disparity come from the model's manifest entry
//! (`output_kind`), so a user's export is a manifest entry away.

use sm_onnx::{resize_plane, ImageRef, Input, Layout, Manifest, Model, Preprocessing};

use super::DepthMap;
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
    plane: PlaneShape,
}

/// Where the plane's height and width sit in the output tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlaneShape {
    /// `[b,H,W]`
    Bhw,
    /// `[b,H,W,1]`
    Bhw1,
    /// `[b,1,H,W]`
    B1hw,
}

impl PlaneShape {
    fn of(shape: &[i64]) -> Option<PlaneShape> {
        match shape {
            [_, _, _] => Some(PlaneShape::Bhw),
            [_, _, _, 1] => Some(PlaneShape::Bhw1),
            [_, 1, _, _] => Some(PlaneShape::B1hw),
            _ => None,
        }
    }

    fn rank(self) -> usize {
        match self {
            PlaneShape::Bhw => 3,
            PlaneShape::Bhw1 | PlaneShape::B1hw => 4,
        }
    }

    /// `(height, width)` of an output of this shape.
    fn size(self, shape: &[usize]) -> (usize, usize) {
        match self {
            PlaneShape::Bhw | PlaneShape::Bhw1 => (shape[1], shape[2]),
            PlaneShape::B1hw => (shape[2], shape[3]),
        }
    }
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
        let prep = model.preprocessing()?;
        let entry = model.entry();
        let kind_text = entry.output_kind.as_deref().unwrap_or("");
        let kind = OutputKind::parse(kind_text).ok_or_else(|| {
            fail(format!(
                "output_kind `{kind_text}` must be metric, relative_depth or relative_disparity"
            ))
        })?;
        let channels_at = match prep.layout {
            Layout::Nchw => 1,
            Layout::Nhwc => 3,
        };
        let input_ok = entry.inputs.len() == 1
            && entry.inputs[0].shape.len() == 4
            && entry.inputs[0].shape[channels_at] == 3;
        let plane = entry.outputs.first().and_then(|o| PlaneShape::of(&o.shape));
        let (true, Some(plane)) = (input_ok, plane) else {
            return Err(fail(String::from(
                "expected one input [b,3,H,W] (or [b,H,W,3] with layout nhwc) and an output [b,H,W], [b,H,W,1] or [b,1,H,W]",
            )));
        };
        Ok(DepthModel {
            model,
            prep,
            kind,
            batch_size,
            plane,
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
        let (input_name, output_name) = self.model.io_names()?;
        let mut maps = Vec::with_capacity(frames.len());
        for range in self.model.batches(frames.len(), self.batch_size) {
            let batch = &frames[range];
            let tensor = self.prep.batch_tensor(batch)?;
            let outputs = self.model.run(&[Input::f32(
                &input_name,
                self.prep.batch_shape(batch.len()),
                &tensor,
            )])?;
            let (shape, values) = outputs.f32(&output_name, self.plane.rank())?;
            let (oh, ow) = self.plane.size(shape);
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
