//! The pose-estimation stages as processes: `align.mst` and `align.sequential` (binary
//! `sm-align`). The algorithms live in the library; these modules bind them to ports and
//! write the artefacts (`poses.json`, `tree.json`).

mod align;
pub(crate) mod descriptors;

pub use align::{AlignMst, AlignSequential};
pub use descriptors::{ALIGN_MST, ALIGN_SEQUENTIAL, DESCRIPTORS};
