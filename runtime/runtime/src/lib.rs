//! sm-runtime
