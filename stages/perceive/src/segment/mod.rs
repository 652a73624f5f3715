//! Promptable segmentation (`segment.sam`).

mod sam;

pub use sam::{Sam, SamConfig, KIND};
