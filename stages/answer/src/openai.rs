//! `vlm.openai`: any OpenAI-compatible chat endpoint (llama.cpp's server, Ollama, vLLM).
//!
//! POST `{base}/chat/completions` with the shared prompt and, for image formats, the BEV
//! PNG as a base64 `data:` URL; timeouts, retries with exponential back-off on transport
//! errors, 429 and 5xx; a clear error when the endpoint is down. Plain HTTP only: this
//! build carries no TLS stack (local servers do not need one).

use std::thread::sleep;
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{json, Value};
use sm_memory::Memory;
use sm_rasterise::{render_prompt, BevOptions, PromptFormat, RasterError, VisualPrompt};

use crate::prompt::build_prompt;
use crate::{parse_reply, AnswerOutput, Answerer, Ask, Parsed};

/// Backend name in `answer.json`.
pub const BACKEND: &str = "vlm.openai";

/// Connection and generation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenAiConfig {
    /// `http://host:port`, `.../v1` or the full `.../v1/chat/completions`.
    pub base_url: String,
    pub model: String,
    /// Sent as `Authorization: Bearer ...` when set.
    pub api_key: Option<String>,
    /// Whole-request timeout (connect, send, generate, read).
    pub timeout: Duration,
    pub connect_timeout: Duration,
    /// Extra attempts after the first.
    pub retries: u32,
    /// Wait before the first retry; doubled for each further one.
    pub backoff: Duration,
    pub max_tokens: u32,
    pub temperature: f64,
    /// How the memory is shown.
    pub format: PromptFormat,
    pub bev: BevOptions,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        OpenAiConfig {
            base_url: "http://127.0.0.1:8080".into(),
            model: "default".into(),
            api_key: None,
            timeout: Duration::from_secs(120),
            connect_timeout: Duration::from_secs(5),
            retries: 2,
            backoff: Duration::from_millis(500),
            max_tokens: 64,
            temperature: 0.0,
            format: PromptFormat::BevText,
            bev: BevOptions::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum VlmError {
    #[error(
        "OpenAI-compatible endpoint {url} is down or unreachable ({attempts} attempts): {message}"
    )]
    Unreachable {
        url: String,
        attempts: u32,
        message: String,
    },
    #[error(
        "OpenAI-compatible endpoint {url} did not answer within {timeout:?} ({attempts} attempts)"
    )]
    Timeout {
        url: String,
        timeout: Duration,
        attempts: u32,
    },
    #[error("OpenAI-compatible endpoint {url} answered HTTP {status}: {body}")]
    Http {
        url: String,
        status: u16,
        body: String,
    },
    #[error("OpenAI-compatible endpoint {url} sent a reply without a message: {message}")]
    BadReply { url: String, message: String },
    #[error("{url}: https needs a TLS build; use a plain http:// endpoint")]
    NoTls { url: String },
    #[error("rendering the visual prompt: {0}")]
    Render(#[from] RasterError),
}

/// The chat client and answerer.
#[derive(Debug, Clone)]
pub struct OpenAiAnswerer {
    config: OpenAiConfig,
    url: String,
    agent: ureq::Agent,
}

impl OpenAiAnswerer {
    pub fn new(config: OpenAiConfig) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(config.timeout))
            .timeout_connect(Some(config.connect_timeout))
            .http_status_as_error(false)
            .build()
            .into();
        OpenAiAnswerer {
            url: completions_url(&config.base_url),
            config,
            agent,
        }
    }

    /// The full chat-completions URL requests go to.
    pub fn url(&self) -> &str {
        &self.url
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.config
    }

    /// The request body for a prompt and an optional PNG.
    pub fn request_body(&self, prompt: &str, png: Option<&[u8]>) -> Value {
        let content = match png {
            Some(bytes) => {
                let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                json!([
                    {"type": "text", "text": prompt},
                    {"type": "image_url", "image_url": {"url": format!("data:image/png;base64,{b64}")}}
                ])
            }
            None => Value::String(prompt.to_string()),
        };
        json!({
            "model": self.config.model,
            "messages": [{"role": "user", "content": content}],
            "max_tokens": self.config.max_tokens,
            "temperature": self.config.temperature,
            "stream": false,
        })
    }

    /// Send one chat request (with retries) and return the reply text.
    pub fn chat(&self, prompt: &str, png: Option<&[u8]>) -> Result<String, VlmError> {
        if self.url.starts_with("https://") {
            return Err(VlmError::NoTls {
                url: self.url.clone(),
            });
        }
        let body = self.request_body(prompt, png).to_string();
        let attempts = self.config.retries + 1;
        let mut wait = self.config.backoff;
        let mut last: Option<VlmError> = None;
        for attempt in 1..=attempts {
            match self.once(&body, attempt) {
                Ok(text) => return Ok(text),
                Err((e, retryable)) => {
                    if !retryable || attempt == attempts {
                        return Err(e);
                    }
                    last = Some(e);
                    sleep(wait);
                    wait = wait.saturating_mul(2);
                }
            }
        }
        Err(last.unwrap_or_else(|| VlmError::Unreachable {
            url: self.url.clone(),
            attempts,
            message: "no attempt made".into(),
        }))
    }

    /// One attempt; the flag says whether retrying may help.
    fn once(&self, body: &str, attempt: u32) -> Result<String, (VlmError, bool)> {
        let mut req = self
            .agent
            .post(&self.url)
            .header("Content-Type", "application/json");
        if let Some(key) = &self.config.api_key {
            req = req.header("Authorization", format!("Bearer {key}"));
        }
        let mut resp = match req.send(body) {
            Ok(r) => r,
            Err(ureq::Error::Timeout(_)) => {
                return Err((
                    VlmError::Timeout {
                        url: self.url.clone(),
                        timeout: self.config.timeout,
                        attempts: attempt,
                    },
                    true,
                ))
            }
            Err(e) => {
                return Err((
                    VlmError::Unreachable {
                        url: self.url.clone(),
                        attempts: attempt,
                        message: e.to_string(),
                    },
                    true,
                ))
            }
        };
        let status = resp.status().as_u16();
        let text = resp.body_mut().read_to_string().map_err(|e| {
            let timeout = matches!(e, ureq::Error::Timeout(_));
            let err = if timeout {
                VlmError::Timeout {
                    url: self.url.clone(),
                    timeout: self.config.timeout,
                    attempts: attempt,
                }
            } else {
                VlmError::BadReply {
                    url: self.url.clone(),
                    message: e.to_string(),
                }
            };
            (err, true)
        })?;
        if status != 200 {
            let retryable = status == 429 || status >= 500;
            let body: String = text.chars().take(300).collect();
            return Err((
                VlmError::Http {
                    url: self.url.clone(),
                    status,
                    body,
                },
                retryable,
            ));
        }
        reply_text(&text).map_err(|message| {
            (
                VlmError::BadReply {
                    url: self.url.clone(),
                    message,
                },
                false,
            )
        })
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

/// `.../chat/completions` from a base URL.
pub fn completions_url(base: &str) -> String {
    let b = base.trim().trim_end_matches('/');
    if b.ends_with("/chat/completions") {
        b.to_string()
    } else if b.ends_with("/v1") {
        format!("{b}/chat/completions")
    } else {
        format!("{b}/v1/chat/completions")
    }
}

/// The assistant message of a chat-completions reply (string content, or the text parts
/// of an array content).
pub fn reply_text(body: &str) -> Result<String, String> {
    let v: Value = serde_json::from_str(body).map_err(|e| format!("not JSON: {e}"))?;
    let content = v
        .pointer("/choices/0/message/content")
        .ok_or_else(|| "no choices[0].message.content".to_string())?;
    match content {
        Value::String(s) => Ok(s.clone()),
        Value::Array(parts) => Ok(parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join("")),
        other => Err(format!("content is {other}, expected text")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_and_replies() {
        assert_eq!(
            completions_url("http://h:1"),
            "http://h:1/v1/chat/completions"
        );
        assert_eq!(
            completions_url("http://h:1/v1/"),
            "http://h:1/v1/chat/completions"
        );
        assert_eq!(
            completions_url("http://h:1/v1/chat/completions"),
            "http://h:1/v1/chat/completions"
        );
        assert_eq!(
            reply_text(r#"{"choices":[{"message":{"role":"assistant","content":"B."}}]}"#).unwrap(),
            "B."
        );
        assert_eq!(
            reply_text(r#"{"choices":[{"message":{"content":[{"type":"text","text":"3.5"}]}}]}"#)
                .unwrap(),
            "3.5"
        );
        assert!(reply_text(r#"{"error":"x"}"#).is_err());
    }
}
