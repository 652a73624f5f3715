//! sm-sink-rerun
