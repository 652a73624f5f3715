//! sm-answer
