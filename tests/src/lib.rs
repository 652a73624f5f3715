//! Integration tests live in tests/; see tests/common.
