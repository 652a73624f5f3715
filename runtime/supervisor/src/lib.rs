//! sm-supervisor
