//! `vlm.llama`: an embedded llama.cpp answerer (through the `llama-cpp-2` crate).
//!
//! It loads a GGUF model, shows it the same prompt as `vlm.openai` (the memory's text
//! block, the question, its options; `sm_answer::prompt`) through the model's own chat
//! template, and decodes greedily (or with a fixed seed) under a GBNF grammar that only
//! admits one of the option letters, or a number, so that even a 135M model's reply always
//! parses. With the `mtmd` feature and an `mmproj` file the BEV image goes in too.
//!
//! Kept in its own crate because it builds llama.cpp; `smrun` knows the stage kind from
//! `sm_answer::stage::LLAMA` without linking it.
//!
//! - [`LlamaAnswerer`]: the `sm_answer::Answerer` backend.
//! - [`grammar`]: the answer grammars.
//! - [`stage`]: the `vlm.llama` stage and the standalone `ask` command.

pub mod answerer;
pub mod config;
pub mod error;
pub mod grammar;
pub mod model;
pub mod stage;
pub mod vision;

pub use answerer::{LlamaAnswerer, BACKEND};
pub use config::LlamaConfig;
pub use error::LlamaError;
pub use model::{backend, check_gguf};

/// Where `tools/fetch-smollm2.sh` puts the SmolLM2-135M model, relative to the repository.
pub const SMOLLM2_PATH: &str = ".cache/models/SmolLM2-135M-Instruct.Q4_1.gguf";
