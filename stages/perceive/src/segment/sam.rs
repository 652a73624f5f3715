//! `segment.sam`: adapter for SAM / MobileSAM-style ONNX exports, prompted with detection
//! boxes. Encoder: the frame resized so its longer side is the encoder size (1024), then
//! normalised and zero-padded bottom-right, as SAM's `ResizeLongestSide` does. Decoder: the
//! standard export's inputs `image_embeddings`, `point_coords`, `point_labels`, `mask_input`,
//! `has_mask_input`, `orig_im_size`; the box is the two corner points with labels 2 and 3 in
//! encoder coordinates; `masks` come back at the original size (resized here if not) and are
//! thresholded at `mask_threshold` (SAM: 0 on logits).

use sm_onnx::{resize_plane, ImageRef, Input, Layout, Manifest, Model, Preprocessing};

use crate::error::{input, PerceiveError, Result};
use crate::objects::BoxMask;

pub const KIND: &str = "segment.sam";

/// Which manifest entries make up the model, and the mask threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct SamConfig {
    pub encoder: String,
    pub decoder: String,
    pub mask_threshold: f32,
    pub batch_size: usize,
}

impl Default for SamConfig {
    fn default() -> Self {
        SamConfig {
            encoder: String::from("segment.sam.encoder"),
            decoder: String::from("segment.sam.decoder"),
            mask_threshold: 0.0,
            batch_size: 1,
        }
    }
}

/// An encoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageEmbedding {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
    pub width: u32,
    pub height: u32,
}

pub struct Sam {
    encoder: Model,
    decoder: Model,
    prep: Preprocessing,
    config: SamConfig,
}

impl Sam {
    /// Loads both halves from a manifest.
    pub fn load(manifest: &Manifest, config: SamConfig) -> Result<Sam> {
        let encoder = Model::from_manifest(manifest, &config.encoder, &Default::default())?;
        let decoder = Model::from_manifest(manifest, &config.decoder, &Default::default())?;
        Sam::from_models(encoder, decoder, config)
    }

    pub fn from_models(encoder: Model, decoder: Model, config: SamConfig) -> Result<Sam> {
        let prep = encoder.preprocessing()?;
        for name in [
            "image_embeddings",
            "point_coords",
            "point_labels",
            "mask_input",
            "has_mask_input",
            "orig_im_size",
        ] {
            if decoder.entry().input(name).is_none() {
                return Err(PerceiveError::Model {
                    model: decoder.name().to_string(),
                    message: format!("decoder entry lacks input `{name}`"),
                });
            }
        }
        if decoder.entry().output("masks").is_none() {
            return Err(PerceiveError::Model {
                model: decoder.name().to_string(),
                message: String::from("decoder entry lacks output `masks`"),
            });
        }
        Ok(Sam {
            encoder,
            decoder,
            prep,
            config,
        })
    }

    /// Longer side of the encoder input.
    fn side(&self) -> u32 {
        self.prep.width.max(self.prep.height)
    }

    /// Encoder input of one frame: resized to the longer side, normalised, zero-padded.
    fn encoder_input(&self, frame: &ImageRef<'_>, out: &mut [f32]) -> Result<()> {
        let side = self.side() as usize;
        let scale = side as f32 / frame.width.max(frame.height) as f32;
        let mut prep = self.prep.clone();
        prep.width = ((frame.width as f32 * scale).round() as u32).clamp(1, side as u32);
        prep.height = ((frame.height as f32 * scale).round() as u32).clamp(1, side as u32);
        let (rw, rh) = (prep.width as usize, prep.height as usize);
        let mut resized = vec![0.0f32; rw * rh * 3];
        prep.write_image(frame, &mut resized)?;
        out.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..3 {
            for y in 0..rh {
                for x in 0..rw {
                    let (src, dst) = match prep.layout {
                        Layout::Nchw => (c * rw * rh + y * rw + x, c * side * side + y * side + x),
                        Layout::Nhwc => ((y * rw + x) * 3 + c, (y * side + x) * 3 + c),
                    };
                    out[dst] = resized[src];
                }
            }
        }
        Ok(())
    }

    /// Image embeddings of each frame.
    pub fn encode(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<ImageEmbedding>> {
        let (input_name, output_name) = self.encoder.io_names()?;
        let side = self.side() as usize;
        let rank = self
            .encoder
            .entry()
            .inputs
            .first()
            .map_or(4, |i| i.shape.len());
        let mut all = Vec::with_capacity(frames.len());
        for range in self.encoder.batches(frames.len(), self.config.batch_size) {
            let batch = &frames[range];
            let per = side * side * 3;
            let mut tensor = vec![0.0f32; per * batch.len()];
            for (frame, slot) in batch.iter().zip(tensor.chunks_mut(per)) {
                self.encoder_input(frame, slot)?;
            }
            let mut shape = match self.prep.layout {
                Layout::Nchw => vec![batch.len(), 3, side, side],
                Layout::Nhwc => vec![batch.len(), side, side, 3],
            };
            if rank == 3 {
                shape.remove(0); // exports that take one un-batched image
            }
            let outputs = self
                .encoder
                .run(&[Input::f32(&input_name, shape, &tensor)])?;
            let embedding = outputs.get(&output_name)?;
            let sm_onnx::TensorData::F32(data) = &embedding.data else {
                return Err(PerceiveError::Model {
                    model: self.encoder.name().to_string(),
                    message: String::from("embeddings are not float32"),
                });
            };
            let per_frame = data.len() / batch.len();
            let mut frame_shape = embedding.shape.clone();
            if let Some(first) = frame_shape.first_mut() {
                *first = 1;
            }
            for (frame, chunk) in batch.iter().zip(data.chunks_exact(per_frame.max(1))) {
                all.push(ImageEmbedding {
                    shape: frame_shape.clone(),
                    data: chunk.to_vec(),
                    width: frame.width,
                    height: frame.height,
                });
            }
        }
        Ok(all)
    }

    /// One mask per box (frame pixels), cut to the box.
    pub fn masks(
        &mut self,
        embedding: &ImageEmbedding,
        boxes: &[[f32; 4]],
    ) -> Result<Vec<BoxMask>> {
        let scale = self.side() as f32 / embedding.width.max(embedding.height) as f32;
        let (w, h) = (embedding.width as usize, embedding.height as usize);
        let mask_input = vec![0.0f32; 256 * 256];
        let orig = [embedding.height as f32, embedding.width as f32];
        let mut out = Vec::with_capacity(boxes.len());
        for b in boxes {
            if !(b[2] > b[0] && b[3] > b[1]) {
                return Err(input(format!("degenerate box {b:?}")));
            }
            let coords = [b[0] * scale, b[1] * scale, b[2] * scale, b[3] * scale];
            let labels = [2.0f32, 3.0];
            let outputs = self.decoder.run(&[
                Input::f32("image_embeddings", embedding.shape.clone(), &embedding.data),
                Input::f32("point_coords", vec![1, 2, 2], &coords),
                Input::f32("point_labels", vec![1, 2], &labels),
                Input::f32("mask_input", vec![1, 1, 256, 256], &mask_input),
                Input::f32("has_mask_input", vec![1], &[0.0]),
                Input::f32("orig_im_size", vec![2], &orig),
            ])?;
            let (shape, masks) = outputs.f32("masks", 4)?;
            let (k, mh, mw) = (shape[1], shape[2], shape[3]);
            if k == 0 || mh == 0 || mw == 0 {
                return Err(PerceiveError::Model {
                    model: self.decoder.name().to_string(),
                    message: format!("empty masks {shape:?}"),
                });
            }
            // Several candidates: the one the decoder rates best.
            let best = match outputs.f32("iou_predictions", 2) {
                Ok((_, iou)) if iou.len() == k => iou
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map_or(0, |(i, _)| i),
                _ => 0,
            };
            let plane = &masks[best * mh * mw..(best + 1) * mh * mw];
            let full = if (mw, mh) == (w, h) {
                plane.to_vec()
            } else {
                resize_plane(plane, mw, mh, w, h)
            };
            out.push(cut_to_box(&full, w, h, *b, self.config.mask_threshold));
        }
        Ok(out)
    }

    /// Masks for every frame's boxes (frames encoded in batches).
    pub fn segment(
        &mut self,
        frames: &[ImageRef<'_>],
        boxes: &[Vec<[f32; 4]>],
    ) -> Result<Vec<Vec<BoxMask>>> {
        if frames.len() != boxes.len() {
            return Err(input(format!(
                "{} box lists for {} frames",
                boxes.len(),
                frames.len()
            )));
        }
        let embeddings = self.encode(frames)?;
        embeddings
            .iter()
            .zip(boxes)
            .map(|(e, b)| self.masks(e, b))
            .collect()
    }
}

fn cut_to_box(full: &[f32], w: usize, h: usize, b: [f32; 4], threshold: f32) -> BoxMask {
    let x0 = b[0].floor().clamp(0.0, w as f32) as usize;
    let y0 = b[1].floor().clamp(0.0, h as f32) as usize;
    let x1 = b[2].ceil().clamp(0.0, w as f32) as usize;
    let y1 = b[3].ceil().clamp(0.0, h as f32) as usize;
    let (bw, bh) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    let mut bits = Vec::with_capacity(bw * bh);
    for y in y0..y0 + bh {
        for x in x0..x0 + bw {
            bits.push(full[y * w + x] > threshold);
        }
    }
    BoxMask {
        x0: x0 as u32,
        y0: y0 as u32,
        width: bw as u32,
        height: bh as u32,
        bits,
    }
}
