//! `grounding.vlm`: the same [`Grounding`] from a VLM's JSON reply. The VLM call is
//! `sm-openai`'s chat client; this module writes the prompt and reads the reply.

use serde_json::Value;
use sm_messages::{Grounding, WeightedLabel};

use crate::embed::{LabelMapper, TextEmbedder};
use crate::lexical::target_weight;
use crate::GroundingError;

/// The task-grounding prompt of Section 3.1 / Figure 6 for a question and the sampled frames
/// that accompany it.
pub fn vlm_prompt(question: &str, vocabulary: &[String], frames: usize) -> String {
    format!(
        "You see {frames} frames sampled from an indoor video and a question about it.\n\
         Question: {question}\n\
         List the target objects the question mentions, most relevant first, and up to 6 cue \
         objects that are related to the task and can serve as spatial landmarks, each with a \
         relevance weight between 0 and 1.\n\
         Use only these object names: {}.\n\
         Reply with JSON only, exactly in this form:\n\
         {{\"targets\": [{{\"object\": \"<name>\", \"weight\": <0..1>}}], \
         \"cues\": [{{\"object\": \"<name>\", \"weight\": <0..1>}}]}}",
        vocabulary.join(", ")
    )
}

/// One object of a reply, before vocabulary mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplyObject {
    pub name: String,
    pub weight: Option<f64>,
}

/// The parsed reply.
#[derive(Debug, Clone, PartialEq)]
pub struct VlmReply {
    pub targets: Vec<ReplyObject>,
    pub cues: Vec<ReplyObject>,
}

fn malformed(reason: impl Into<String>, reply: &str) -> GroundingError {
    let excerpt: String = reply.chars().take(160).collect();
    GroundingError::MalformedReply {
        reason: reason.into(),
        excerpt,
    }
}

/// The first balanced `{…}` of the text (VLMs wrap JSON in prose or code fences).
fn json_object(text: &str) -> Option<&str> {
    let start = text.find('{')?;
    let mut depth = 0usize;
    let mut in_string = false;
    let mut escaped = false;
    for (i, c) in text[start..].char_indices() {
        if in_string {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_string = true,
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&text[start..start + i + 1]);
                }
            }
            _ => {}
        }
    }
    None
}

fn objects(list: &Value, field: &str, reply: &str) -> Result<Vec<ReplyObject>, GroundingError> {
    let items = list
        .as_array()
        .ok_or_else(|| malformed(format!("\"{field}\" is not a list"), reply))?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| match item {
            Value::String(s) if !s.trim().is_empty() => Ok(ReplyObject {
                name: s.trim().to_string(),
                weight: None,
            }),
            Value::Object(map) => {
                let name = ["object", "name", "label"]
                    .iter()
                    .find_map(|k| map.get(*k).and_then(Value::as_str))
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .ok_or_else(|| {
                        malformed(format!("{field}[{i}] has no \"object\" name"), reply)
                    })?;
                let weight = match ["weight", "relevance", "score"]
                    .iter()
                    .find_map(|k| map.get(*k))
                {
                    None | Some(Value::Null) => None,
                    Some(v) => {
                        let w = v.as_f64().ok_or_else(|| {
                            malformed(format!("{field}[{i}] weight {v} is not a number"), reply)
                        })?;
                        if !(0.0..=1.0).contains(&w) {
                            return Err(malformed(
                                format!("{field}[{i}] weight {w} is outside [0, 1]"),
                                reply,
                            ));
                        }
                        Some(w)
                    }
                };
                Ok(ReplyObject {
                    name: name.to_string(),
                    weight,
                })
            }
            other => Err(malformed(
                format!("{field}[{i}] is {other}, expected a name or an object"),
                reply,
            )),
        })
        .collect()
}

/// Reads a reply: `{"targets": [...], "cues": [...]}` where each entry is a name or
/// `{"object": name, "weight": w}`; `cues` may be missing, `targets` may not.
pub fn parse_vlm_reply(reply: &str) -> Result<VlmReply, GroundingError> {
    let body = json_object(reply).ok_or_else(|| malformed("no JSON object in the reply", reply))?;
    let value: Value =
        serde_json::from_str(body).map_err(|e| malformed(format!("invalid JSON: {e}"), reply))?;
    let targets = value
        .get("targets")
        .ok_or_else(|| malformed("missing \"targets\"", reply))?;
    let targets = objects(targets, "targets", reply)?;
    let cues = match value.get("cues") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => objects(v, "cues", reply)?,
    };
    Ok(VlmReply { targets, cues })
}

/// Parses a reply and maps its names onto the detector vocabulary. Targets keep the VLM's
/// order with rank weights; cue weights are the VLM's (0.5 when absent), capped below the
/// lowest target weight so targets stay ranked first. Names matching no label with at least
/// `min_score` are dropped.
pub fn vlm_grounding<E: TextEmbedder>(
    reply: &str,
    mapper: &mut LabelMapper<E>,
    min_score: f64,
) -> Result<Grounding, GroundingError> {
    let parsed = parse_vlm_reply(reply)?;
    let mut targets: Vec<WeightedLabel> = Vec::new();
    for t in &parsed.targets {
        let m = mapper.best_label(&t.name)?;
        if m.score >= min_score && !targets.iter().any(|x| x.label == m.label) {
            targets.push(WeightedLabel {
                label: m.label,
                phrase: t.name.clone(),
                weight: target_weight(targets.len()),
            });
        }
    }
    let cap = target_weight(usize::MAX) - 0.05;
    let mut cues: Vec<WeightedLabel> = Vec::new();
    for c in &parsed.cues {
        let m = mapper.best_label(&c.name)?;
        if m.score >= min_score
            && !targets.iter().any(|x| x.label == m.label)
            && !cues.iter().any(|x| x.label == m.label)
        {
            cues.push(WeightedLabel {
                label: m.label,
                phrase: c.name.clone(),
                weight: c.weight.unwrap_or(0.5).min(cap),
            });
        }
    }
    cues.sort_by(|a, b| b.weight.total_cmp(&a.weight));
    Ok(Grounding { targets, cues })
}
