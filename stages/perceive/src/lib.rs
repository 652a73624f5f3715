//! sm-perceive
