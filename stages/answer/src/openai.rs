//! `vlm.openai`: any OpenAI-compatible chat endpoint (llama.cpp's server, Ollama, vLLM),
//! through `sm-openai`'s client: the memory is rendered (BEV PNG and text), sent with the
//! shared prompt, and the reply parsed.

use std::time::Instant;

use sm_bev::{render_prompt, BevOptions, PromptFormat, RasterError, VisualPrompt};
use sm_memory::Memory;
use sm_openai::{ChatClient, ChatConfig, ChatError};

use crate::prompt::build_prompt;
use crate::{parse_reply, AnswerOutput, Answerer, Ask, Parsed};

/// Backend name in `answer.json`.
pub const BACKEND: &str = "vlm.openai";

/// The endpoint, and how the memory is shown to it.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenAiConfig {
    /// Connection and generation settings.
    pub chat: ChatConfig,
    /// How the memory is shown.
    pub format: PromptFormat,
    pub bev: BevOptions,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        OpenAiConfig {
            chat: ChatConfig::default(),
            format: PromptFormat::BevText,
            bev: BevOptions::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum VlmError {
    #[error(transparent)]
    Chat(#[from] ChatError),
    #[error("rendering the visual prompt: {0}")]
    Render(#[from] RasterError),
}

/// The chat client and answerer.
#[derive(Debug, Clone)]
pub struct OpenAiAnswerer {
    config: OpenAiConfig,
    client: ChatClient,
}

impl OpenAiAnswerer {
    pub fn new(config: OpenAiConfig) -> Self {
        OpenAiAnswerer {
            client: ChatClient::new(config.chat.clone()),
            config,
        }
    }

    /// The full chat-completions URL requests go to.
    pub fn url(&self) -> &str {
        self.client.url()
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.config
    }

    /// The request body for a prompt and an optional PNG.
    pub fn request_body(&self, prompt: &str, png: Option<&[u8]>) -> serde_json::Value {
        self.client.request_body(prompt, png)
    }

    /// Send one chat request (with retries) and return the reply text.
    pub fn chat(&self, prompt: &str, png: Option<&[u8]>) -> Result<String, VlmError> {
        Ok(self.client.chat(prompt, png)?)
    }

    /// Render the memory, prompt the endpoint, parse the reply.
    pub fn try_answer(&self, memory: &Memory, ask: &Ask) -> Result<(String, Parsed), VlmError> {
        let vp = render_prompt(memory, self.config.format, &self.config.bev, &[])?;
        self.answer_prompt(&vp, ask)
    }

    /// Prompt the endpoint with an already rendered visual prompt.
    pub fn answer_prompt(
        &self,
        vp: &VisualPrompt,
        ask: &Ask,
    ) -> Result<(String, Parsed), VlmError> {
        let prompt = build_prompt(ask, &vp.text, vp.png.is_some());
        let raw = self.chat(&prompt, vp.png.as_deref())?;
        let parsed = parse_reply(&raw, &ask.options);
        Ok((raw, parsed))
    }
}

impl Answerer for OpenAiAnswerer {
    fn backend(&self) -> &str {
        BACKEND
    }

    fn answer(&self, memory: &Memory, ask: &Ask) -> AnswerOutput {
        let t0 = Instant::now();
        AnswerOutput::from_attempt(BACKEND, t0, self.try_answer(memory, ask))
    }
}
