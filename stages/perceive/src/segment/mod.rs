//! Object segmentation backends with their own masks: promptable SAM (`segment.sam`) and
//! the ground-truth instance masks of a rendered scene (`segment.oracle`). The depth
//! cluster (`segment.depth`) lives in [`crate::objects`].

mod oracle;
mod sam;

pub use oracle::{oracle_masks, OracleMask, KIND as ORACLE_KIND};
pub use sam::{Sam, SamConfig, KIND};
