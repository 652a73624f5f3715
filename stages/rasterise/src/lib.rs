//! `rasterise.bev`: the stage that turns the spatial memory into its visual prompt (a BEV
//! image and the text block). The drawing itself is `sm-bev`'s, re-exported here.

pub use sm_bev::*;

pub mod stage;
