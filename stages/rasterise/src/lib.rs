//! sm-rasterise
