//! The memory-building stage as a process: `refine.geometry` (binary `sm-refine`). The
//! algorithms live in the library; this module binds them to ports and writes the
//! artefacts (`objects.json`, `memory.json`).

pub(crate) mod descriptors;
mod refine;

pub use descriptors::{DESCRIPTORS, REFINE_GEOMETRY};
pub use refine::RefineGeometry;
