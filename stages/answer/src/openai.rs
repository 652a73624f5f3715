//! `vlm.openai` (being written).
