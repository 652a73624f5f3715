//! Answerers (the VLM stage): each backend turns a spatial memory and a question into the
//! raw reply, the parsed answer (option letter or number) and its latency.
//!
//! - [`geometric`]: `answer.geometric`, deterministic reasoning over the memory.
//! - [`openai`]: `vlm.openai`, any OpenAI-compatible chat endpoint fed the visual prompt.
//!
//! [`prompt::build_prompt`] is the one prompt builder shared by the VLM backends, and
//! [`parse_reply`] the one reply parser.

use serde_json::{json, Value};
use sm_memory::Memory;

pub mod geometric;
pub mod openai;
pub mod options;
pub mod prompt;
pub mod question;

pub use geometric::{AnswerError, GeometricAnswerer};
pub use openai::{OpenAiAnswerer, OpenAiConfig, VlmError};
pub use options::{first_number, first_option_letter, parse_options, Choice};
pub use question::{parse_question, Query, QuestionError};
pub use sm_openai::{ChatConfig, ChatError};

/// One question to answer.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Ask {
    pub question: String,
    /// Options as VSI-Bench writes them (`"A. chair"`); empty for numeric questions.
    pub options: Vec<String>,
}

impl Ask {
    pub fn new(question: impl Into<String>, options: &[&str]) -> Self {
        Ask {
            question: question.into(),
            options: options.iter().map(|s| s.to_string()).collect(),
        }
    }
}

/// A parsed answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Parsed {
    /// Multiple choice.
    Letter(char),
    /// Numeric.
    Number(f64),
    /// A free-form answer to a question asked without options (e.g. "left").
    Text(String),
    /// No answer could be derived; scores 0.
    Unknown,
}

impl Parsed {
    /// JSON form: letter and text as strings, number as a number, unknown as null.
    pub fn to_json(&self) -> Value {
        match self {
            Parsed::Letter(c) => Value::String(c.to_string()),
            Parsed::Number(v) => json!(v),
            Parsed::Text(t) => Value::String(t.clone()),
            Parsed::Unknown => Value::Null,
        }
    }
}

/// What every backend returns.
#[derive(Debug, Clone, PartialEq)]
pub struct AnswerOutput {
    pub raw: String,
    pub parsed: Parsed,
    /// Wall-clock latency of answering, milliseconds.
    pub ms: f64,
    /// Backend kind, e.g. `answer.geometric`.
    pub backend: String,
    /// Why the answer is unknown, when it is.
    pub error: Option<String>,
}

impl AnswerOutput {
    /// The output of one answering attempt that started at `started`: a failure becomes an
    /// "unknown" answer carrying its error, so every backend reports failures alike.
    pub fn from_attempt<E: std::fmt::Display>(
        backend: &str,
        started: std::time::Instant,
        attempt: Result<(String, Parsed), E>,
    ) -> Self {
        let (raw, parsed, error) = match attempt {
            Ok((raw, parsed)) => (raw, parsed, None),
            Err(e) => (
                format!("unknown ({e})"),
                Parsed::Unknown,
                Some(e.to_string()),
            ),
        };
        AnswerOutput {
            raw,
            parsed,
            ms: started.elapsed().as_secs_f64() * 1e3,
            backend: backend.to_string(),
            error,
        }
    }

    /// `{"answer": PARSED, "raw": TEXT, "ms": t, "backend": ..., "error": ...}`.
    pub fn to_json(&self) -> Value {
        let mut v = json!({
            "answer": self.parsed.to_json(),
            "raw": self.raw,
            "ms": self.ms,
            "backend": self.backend,
        });
        if let Some(e) = &self.error {
            v["error"] = Value::String(e.clone());
        }
        v
    }

    /// The runtime message for `answer.json` / the answer port.
    pub fn to_message(&self, question_id: Option<String>, question: &str) -> sm_messages::Answer {
        sm_messages::Answer {
            question_id,
            question: question.to_string(),
            raw: self.raw.clone(),
            parsed: match self.parsed {
                Parsed::Unknown => None,
                ref p => Some(p.to_json()),
            },
            ms: self.ms,
            backend: self.backend.clone(),
        }
    }
}

/// A swappable answering backend. Answering never panics on bad input: failures come back
/// as [`Parsed::Unknown`] with `error` set.
pub trait Answerer {
    /// Stage kind, e.g. `answer.geometric`.
    fn backend(&self) -> &str;
    fn answer(&self, memory: &Memory, ask: &Ask) -> AnswerOutput;
}

/// Backend kinds this crate provides (short names `geometric` and `openai` also work).
pub const BACKENDS: [&str; 2] = [geometric::BACKEND, openai::BACKEND];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown answer backend `{0}` (expected one of: answer.geometric, vlm.openai)")]
pub struct UnknownBackend(pub String);

/// The backend for a stage kind; `openai` configures `vlm.openai`.
pub fn backend(
    kind: &str,
    openai: &OpenAiConfig,
) -> Result<Box<dyn Answerer + Send + Sync>, UnknownBackend> {
    match kind.trim() {
        "answer.geometric" | "geometric" => Ok(Box::new(GeometricAnswerer)),
        "vlm.openai" | "openai" => Ok(Box::new(OpenAiAnswerer::new(openai.clone()))),
        other => Err(UnknownBackend(other.to_string())),
    }
}

/// Read the answer out of a backend's free-text reply: the first option letter when the
/// question has options, else the first number.
pub fn parse_reply(reply: &str, options: &[String]) -> Parsed {
    if options.is_empty() {
        return first_number(reply).map_or(Parsed::Unknown, Parsed::Number);
    }
    let choices = parse_options(options);
    let letters: Vec<char> = choices.iter().map(|c| c.letter).collect();
    if let Some(l) = first_option_letter(reply, &letters) {
        return Parsed::Letter(l);
    }
    // A reply that names an option's text instead of its letter ("the sofa").
    let lower = reply.to_lowercase();
    let mut hits = choices
        .iter()
        .filter(|c| !c.text.is_empty() && contains_word(&lower, &c.text.to_lowercase()));
    match (hits.next(), hits.next()) {
        (Some(c), None) => Parsed::Letter(c.letter),
        _ => Parsed::Unknown,
    }
}

fn contains_word(hay: &str, needle: &str) -> bool {
    hay.match_indices(needle).any(|(i, _)| {
        let before = hay[..i].chars().next_back();
        let after = hay[i + needle.len()..].chars().next();
        !before.is_some_and(char::is_alphanumeric) && !after.is_some_and(char::is_alphanumeric)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reply_parsing() {
        let opts: Vec<String> = ["A. chair", "B. sofa", "C. tv", "D. bed"]
            .map(String::from)
            .to_vec();
        assert_eq!(parse_reply("B.", &opts), Parsed::Letter('B'));
        assert_eq!(parse_reply("I think the sofa.", &opts), Parsed::Letter('B'));
        assert_eq!(parse_reply("chair or sofa", &opts), Parsed::Unknown);
        assert_eq!(parse_reply("2.5 m", &[]), Parsed::Number(2.5));
        assert_eq!(parse_reply("no", &[]), Parsed::Unknown);
        assert_eq!(Parsed::Unknown.to_json(), Value::Null);
    }

    #[test]
    fn backends_by_name() {
        let cfg = OpenAiConfig::default();
        assert_eq!(
            backend("geometric", &cfg).unwrap().backend(),
            "answer.geometric"
        );
        assert_eq!(backend("vlm.openai", &cfg).unwrap().backend(), "vlm.openai");
        assert!(backend("vlm.llama", &cfg).is_err());
        let out = AnswerOutput {
            raw: "B. tv".into(),
            parsed: Parsed::Letter('B'),
            ms: 1.5,
            backend: "answer.geometric".into(),
            error: None,
        };
        let j = out.to_json();
        assert_eq!(j["answer"], "B");
        assert_eq!(j["raw"], "B. tv");
        let msg = out.to_message(Some("q1".into()), "Which?");
        assert_eq!(msg.parsed, Some(Value::String("B".into())));
    }
}
pub mod stage;
