//! sm-grounding
