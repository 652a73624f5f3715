//! sm-align
