//! Shared helpers for the integration tests: repository data files.

#![allow(dead_code)]

use std::path::PathBuf;

use sm_perceive::{load_rgb, RgbImage};

pub fn data(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(relative)
}

pub fn image(relative: &str) -> RgbImage {
    load_rgb(&data(relative)).unwrap_or_else(|e| panic!("{relative}: {e}"))
}

/// The cup (with its handle) in `coffee.png`, by eye: x 170-410, y 15-305.
pub const COFFEE_CUP: [f32; 4] = [170.0, 15.0, 410.0, 305.0];
