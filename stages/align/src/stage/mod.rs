//! The alignment stages as processes: `align.mst`, `align.sequential` and `refine.geometry`
//! (binary `sm-align`). The algorithms live in the library; these modules bind them to
//! ports and write the artefacts (`poses.json`, `tree.json`, `objects.json`).

mod align;
pub(crate) mod descriptors;
mod held;
mod matcher;
mod refine;

pub use align::{AlignMst, AlignSequential};
pub use descriptors::{ALIGN_MST, ALIGN_SEQUENTIAL, DESCRIPTORS, REFINE_GEOMETRY};
pub use matcher::oracle_provenance;
pub use refine::RefineGeometry;
