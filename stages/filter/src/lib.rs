//! sm-filter
