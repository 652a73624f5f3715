//! sm-source
