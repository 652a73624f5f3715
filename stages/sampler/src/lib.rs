//! sm-sampler
