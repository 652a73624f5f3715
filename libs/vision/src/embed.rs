//! `embed.mobilenetv2`: 1280-d ImageNet MobileNetV2 image embeddings, L2-normalised, and
//! the cosine similarity matrix of the key frames (the weights of the alignment tree).

use sm_messages::Similarity;
use sm_onnx::{ImageRef, Input, Manifest, Model, Preprocessing};

use crate::error::{input, Result, VisionError};

pub const KIND: &str = "embed.mobilenetv2";

pub struct Embedder {
    model: Model,
    prep: Preprocessing,
    batch_size: usize,
}

impl Embedder {
    /// Loads `embed.mobilenetv2` from the project's manifest.
    pub fn load(batch_size: usize) -> Result<Embedder> {
        let manifest = Manifest::discover()?;
        Embedder::from_model(
            Model::from_manifest(&manifest, KIND, &Default::default())?,
            batch_size,
        )
    }

    pub fn from_model(model: Model, batch_size: usize) -> Result<Embedder> {
        let prep = model.preprocessing()?;
        Ok(Embedder {
            model,
            prep,
            batch_size,
        })
    }

    /// One unit-length embedding per frame.
    pub fn embed(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<Vec<f32>>> {
        let (input_name, output_name) = self.model.io_names()?;
        let mut all = Vec::with_capacity(frames.len());
        for range in self.model.batches(frames.len(), self.batch_size) {
            let batch = &frames[range];
            let tensor = self.prep.batch_tensor(batch)?;
            let outputs = self.model.run(&[Input::f32(
                &input_name,
                self.prep.batch_shape(batch.len()),
                &tensor,
            )])?;
            let (shape, values) = outputs.f32(&output_name, 2)?;
            if shape[0] != batch.len() || shape[1] == 0 {
                return Err(VisionError::Model {
                    model: KIND.to_string(),
                    message: format!("embedding shape {shape:?}"),
                });
            }
            all.extend(values.chunks_exact(shape[1]).map(l2_normalised));
        }
        Ok(all)
    }
}

/// The vector scaled to unit length (zero stays zero).
pub fn l2_normalised(v: &[f32]) -> Vec<f32> {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 {
        v.iter().map(|x| x / norm).collect()
    } else {
        v.to_vec()
    }
}

/// Cosine similarity of two vectors.
pub fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum();
    let na: f64 = a.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    if na > 0.0 && nb > 0.0 {
        dot / (na * nb)
    } else {
        0.0
    }
}

/// Row-major cosine similarity matrix of the key frames' embeddings.
pub fn similarity_matrix(indices: &[u64], embeddings: &[Vec<f32>]) -> Result<Similarity> {
    if indices.len() != embeddings.len() {
        return Err(input(format!(
            "{} frame indices for {} embeddings",
            indices.len(),
            embeddings.len()
        )));
    }
    let n = indices.len();
    let mut matrix = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            let c = cosine(&embeddings[i], &embeddings[j]);
            matrix[i * n + j] = c;
            matrix[j * n + i] = c;
        }
    }
    Ok(Similarity {
        indices: indices.to_vec(),
        matrix,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrix_is_symmetric_with_unit_diagonal() {
        let e = vec![
            l2_normalised(&[1.0, 0.0]),
            l2_normalised(&[1.0, 1.0]),
            vec![0.0, 2.0],
        ];
        let s = similarity_matrix(&[3, 5, 9], &e).expect("ok");
        assert!((s.matrix[0] - 1.0).abs() < 1e-9 && (s.matrix[4] - 1.0).abs() < 1e-9);
        assert!((s.matrix[1] - 0.5f64.sqrt()).abs() < 1e-6);
        assert_eq!(s.matrix[2], s.matrix[6]);
        assert!(similarity_matrix(&[1], &e).is_err());
    }
}
