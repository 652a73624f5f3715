//! sm-scene
