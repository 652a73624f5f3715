//! What the llama backend loads and how it generates.

use std::path::PathBuf;

use sm_bev::{BevOptions, PromptFormat};

use crate::LlamaError;

/// Loading and generation settings. Defaults suit a small instruct model on a CPU.
#[derive(Debug, Clone, PartialEq)]
pub struct LlamaConfig {
    /// The GGUF model.
    pub model: PathBuf,
    /// A multimodal projector GGUF: when set (and built with `mtmd`), the BEV image goes
    /// to the model too.
    pub mmproj: Option<PathBuf>,
    /// Context length in tokens: the prompt plus `max_tokens` must fit.
    pub n_ctx: u32,
    /// Most tokens generated per answer.
    pub max_tokens: u32,
    /// CPU threads for llama.cpp.
    pub threads: u32,
    /// Sampling seed (only used when `temperature > 0`).
    pub seed: u32,
    /// 0 decodes greedily (deterministic); above 0 samples with `seed`.
    pub temperature: f32,
    /// Constrain the reply to an option letter / a number (GBNF). Off, the model writes
    /// free text and the shared reply parser reads it.
    pub grammar: bool,
    /// How the memory is shown; without an mmproj only the text block is used.
    pub format: PromptFormat,
    pub bev: BevOptions,
    /// A llama.cpp template name (`chatml`, `llama3`, ...) instead of the model's own.
    pub chat_template: Option<String>,
}

impl LlamaConfig {
    /// Defaults for `model`.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        LlamaConfig {
            model: model.into(),
            mmproj: None,
            n_ctx: 4096,
            max_tokens: 16,
            threads: default_threads(),
            seed: 0,
            temperature: 0.0,
            grammar: true,
            format: PromptFormat::BevText,
            bev: BevOptions::default(),
            chat_template: None,
        }
    }

    /// Rejects settings llama.cpp would fail on later with a vaguer message.
    pub fn validate(&self) -> Result<(), LlamaError> {
        let bad = |m: &str| Err(LlamaError::Config(m.to_string()));
        if self.n_ctx < 64 {
            return bad("n_ctx must be at least 64");
        }
        if self.max_tokens == 0 || self.max_tokens >= self.n_ctx {
            return bad("max_tokens must be at least 1 and below n_ctx");
        }
        if self.threads == 0 || i32::try_from(self.threads).is_err() {
            return bad("threads must be at least 1");
        }
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return bad("temperature must be a finite number >= 0");
        }
        if self.mmproj.is_none() && self.format == PromptFormat::Points {
            return Err(LlamaError::ImageFormatWithoutMmproj);
        }
        Ok(())
    }
}

/// All cores up to 8 (a small model gains nothing from more).
pub fn default_threads() -> u32 {
    std::thread::available_parallelism().map_or(2, |n| n.get().min(8) as u32)
}
