//! The answerers as stages: query + memory in, answer out (and `OUT/answer.json`).

use std::time::Duration;

use anyhow::Context;
use serde::Deserialize;
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_memory::Memory;
use sm_messages::Query;
use sm_runtime::{Event, Stage, StageContext};

use crate::openai::{OpenAiAnswerer, OpenAiConfig};
use crate::{Answerer, Ask, GeometricAnswerer};
use sm_openai::ChatConfig;

const INPUTS: &[PortDecl] = &[
    PortDecl::input("query", "Query", "the question"),
    PortDecl::input("memory", "Memory", "the spatial memory"),
    PortDecl::optional(
        "image",
        "MemoryImage",
        "the rasterised prompt (waited for, so the answer follows it)",
    ),
];
const OUTPUTS: &[PortDecl] = &[PortDecl::output(
    "answer",
    "Answer",
    "raw text, parsed answer and latency",
)];

pub const GEOMETRIC: StageDescriptor = StageDescriptor {
    kind: "answer.geometric",
    binary: "sm-answer",
    doc: "Deterministic reasoner that answers every VSI-Bench question type from the memory",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: &[],
};

pub const OPENAI: StageDescriptor = StageDescriptor {
    kind: "vlm.openai",
    binary: "sm-answer",
    doc: "Any OpenAI-compatible chat endpoint (llama.cpp server, Ollama, vLLM) fed the BEV image and text",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: &[
        ParamDecl::new("base_url", ParamType::String, Some("\"http://127.0.0.1:8080\""), "endpoint (http only)"),
        ParamDecl::new("model", ParamType::String, Some("\"default\""), "model name sent in the request"),
        ParamDecl::new("api_key_env", ParamType::String, Some("\"OPENAI_API_KEY\""), "environment variable holding the API key (unset = none)"),
        ParamDecl::new("timeout_s", ParamType::Float, Some("120.0"), "whole-request timeout"),
        ParamDecl::new("retries", ParamType::Int, Some("2"), "extra attempts after the first").range(0.0, u32::MAX as f64),
        ParamDecl::new("format", ParamType::Enum(&["bev+text", "text", "points"]), Some("\"bev+text\""), "prompt format"),
    ],
};

/// `vlm.llama` lives in its own crate (sm-vlm-llama, which builds llama.cpp); its
/// descriptor is here so that `smrun` validates graphs using it without linking llama.cpp.
pub const LLAMA: StageDescriptor = StageDescriptor {
    kind: "vlm.llama",
    binary: "sm-vlm-llama",
    doc: "Embedded llama.cpp model (GGUF) fed the memory text (and the BEV image with an mmproj), answer constrained by a grammar",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: &[
        ParamDecl::new("model", ParamType::Path, None, "GGUF model file"),
        ParamDecl::new("mmproj", ParamType::Path, Some("\"\""), "multimodal projector GGUF for the BEV image (needs the `mtmd` build; empty = text only)"),
        ParamDecl::new("n_ctx", ParamType::Int, Some("4096"), "context length in tokens (prompt + answer)").range(64.0, u32::MAX as f64),
        ParamDecl::new("max_tokens", ParamType::Int, Some("16"), "most tokens generated").range(1.0, u32::MAX as f64),
        ParamDecl::new("threads", ParamType::Int, Some("0"), "CPU threads (0 = all cores, at most 8)").range(0.0, i32::MAX as f64),
        ParamDecl::new("seed", ParamType::Int, Some("0"), "sampling seed (used when temperature > 0)").range(0.0, u32::MAX as f64),
        ParamDecl::new("temperature", ParamType::Float, Some("0.0"), "0 = greedy decoding").min(0.0),
        ParamDecl::new("grammar", ParamType::Bool, Some("true"), "constrain the reply to an option letter / a number"),
        ParamDecl::new("format", ParamType::Enum(&["bev+text", "text", "points"]), Some("\"bev+text\""), "prompt format (without an mmproj only the text block is used)"),
        ParamDecl::new("chat_template", ParamType::String, Some("\"\""), "llama.cpp template name instead of the model's own (empty = the model's)"),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[GEOMETRIC, OPENAI, LLAMA];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenAiParams {
    pub base_url: String,
    pub model: String,
    pub api_key_env: String,
    pub timeout_s: f64,
    pub retries: u32,
    pub format: String,
}

/// Reads the query and the last memory, answers, publishes and writes `answer.json`.
/// Public so that answerers in other crates (`vlm.llama`) run the same loop.
pub fn answer_graph(ctx: &mut StageContext, answerer: &dyn Answerer) -> anyhow::Result<()> {
    let mut out = ctx.output("answer")?;
    // The last question and the last memory; the image (the BEV prompt) is what the
    // memory says, drawn: it is taken so that its producer never waits, not used here.
    let mut events = ctx.events(&["query", "memory", "image"])?;
    let mut query: Option<Query> = None;
    let mut memory: Option<Memory> = None;
    while let Some(event) = events.recv()? {
        match event {
            Event::Input {
                port: "query",
                message,
            } => query = Some(message.meta()?),
            Event::Input {
                port: "memory",
                message,
            } => memory = Some(message.meta()?),
            // Said as soon as it is known: the producer's failure is the reason, and the
            // graph is stopped soon after it.
            Event::InputEnded { port: "query" } if query.is_none() => {
                anyhow::bail!("no question arrived on input `query`")
            }
            Event::InputEnded { port: "memory" } if memory.is_none() => {
                anyhow::bail!("no memory arrived on input `memory`")
            }
            Event::Input { .. } | Event::InputEnded { .. } => {}
        }
    }
    drop(events);
    let query = query.context("no question arrived on input `query`")?;
    let memory = memory.context("no memory arrived on input `memory`")?;
    let ask = Ask {
        question: query.text.clone(),
        options: query.options.clone(),
    };
    let result = answerer.answer(&memory, &ask);
    let msg = result.to_message(query.id.clone(), &query.text);
    let mut json = result.to_json();
    // The file is a function of the memory and the question, so that a run (a replayed one
    // too) reproduces it byte for byte: the latency, a measurement, is on the `answer` port
    // and in the log line below.
    if let Some(fields) = json.as_object_mut() {
        fields.remove("ms");
    }
    json["question"] = serde_json::Value::String(query.text.clone());
    json["options"] = serde_json::json!(query.options);
    json["parsed"] = json["answer"].clone();
    json["question_id"] = serde_json::json!(query.id);
    let path = ctx.out_dir().join("answer.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&json)?)
        .with_context(|| format!("writing {}", path.display()))?;
    tracing::info!("answer: {} ({:.1} ms)", result.raw, result.ms);
    out.send(&msg)?;
    Ok(())
}

pub struct Geometric;

impl Stage for Geometric {
    type Params = NoParams;
    fn new(_: NoParams, _: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Geometric)
    }
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        answer_graph(ctx, &GeometricAnswerer)
    }
}

pub struct OpenAi {
    answerer: OpenAiAnswerer,
}

impl Stage for OpenAi {
    type Params = OpenAiParams;
    fn new(p: OpenAiParams, _: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(p.timeout_s > 0.0, "parameter timeout_s must be > 0");
        let config = OpenAiConfig {
            chat: ChatConfig {
                base_url: p.base_url,
                model: p.model,
                api_key: std::env::var(&p.api_key_env).ok().filter(|k| !k.is_empty()),
                timeout: Duration::from_secs_f64(p.timeout_s),
                retries: p.retries,
                ..ChatConfig::default()
            },
            format: p.format.parse()?,
            ..OpenAiConfig::default()
        };
        Ok(OpenAi {
            answerer: OpenAiAnswerer::new(config),
        })
    }
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        answer_graph(ctx, &self.answerer)
    }
}
