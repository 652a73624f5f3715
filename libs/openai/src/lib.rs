//! sm-openai: one client for OpenAI-compatible chat endpoints (llama.cpp's server, Ollama,
//! vLLM), shared by the answerer (`vlm.openai`) and the VLM grounding (`grounding.vlm`).
//!
//! POST `{base}/chat/completions` with a prompt and, optionally, one PNG as a base64 `data:`
//! URL; timeouts, retries with exponential back-off on transport errors, 429 and 5xx; a clear
//! error when the endpoint is down. Plain HTTP only: this build carries no TLS stack (local
//! servers do not need one).

use std::thread::sleep;
use std::time::Duration;

use base64::Engine;
use serde_json::{json, Value};

/// Connection and generation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatConfig {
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
}

impl Default for ChatConfig {
    fn default() -> Self {
        ChatConfig {
            base_url: "http://127.0.0.1:8080".into(),
            model: "default".into(),
            api_key: None,
            timeout: Duration::from_secs(120),
            connect_timeout: Duration::from_secs(5),
            retries: 2,
            backoff: Duration::from_millis(500),
            max_tokens: 64,
            temperature: 0.0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ChatError {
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
}

/// A chat endpoint with its settings.
#[derive(Debug, Clone)]
pub struct ChatClient {
    config: ChatConfig,
    url: String,
    agent: ureq::Agent,
}

impl ChatClient {
    pub fn new(config: ChatConfig) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(config.timeout))
            .timeout_connect(Some(config.connect_timeout))
            .http_status_as_error(false)
            .build()
            .into();
        ChatClient {
            url: completions_url(&config.base_url),
            config,
            agent,
        }
    }

    /// The full chat-completions URL requests go to.
    pub fn url(&self) -> &str {
        &self.url
    }

    pub fn config(&self) -> &ChatConfig {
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
    pub fn chat(&self, prompt: &str, png: Option<&[u8]>) -> Result<String, ChatError> {
        if self.url.starts_with("https://") {
            return Err(ChatError::NoTls {
                url: self.url.clone(),
            });
        }
        let body = self.request_body(prompt, png).to_string();
        let attempts = self.config.retries + 1;
        let mut wait = self.config.backoff;
        let mut last: Option<ChatError> = None;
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
        Err(last.unwrap_or_else(|| ChatError::Unreachable {
            url: self.url.clone(),
            attempts,
            message: "no attempt made".into(),
        }))
    }

    /// One attempt; the flag says whether retrying may help.
    fn once(&self, body: &str, attempt: u32) -> Result<String, (ChatError, bool)> {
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
                    ChatError::Timeout {
                        url: self.url.clone(),
                        timeout: self.config.timeout,
                        attempts: attempt,
                    },
                    true,
                ))
            }
            Err(e) => {
                return Err((
                    ChatError::Unreachable {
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
                ChatError::Timeout {
                    url: self.url.clone(),
                    timeout: self.config.timeout,
                    attempts: attempt,
                }
            } else {
                ChatError::BadReply {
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
                ChatError::Http {
                    url: self.url.clone(),
                    status,
                    body,
                },
                retryable,
            ));
        }
        reply_text(&text).map_err(|message| {
            (
                ChatError::BadReply {
                    url: self.url.clone(),
                    message,
                },
                false,
            )
        })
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
