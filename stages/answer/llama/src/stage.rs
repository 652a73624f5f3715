//! `vlm.llama` as a stage (the run loop and `answer.json` are sm-answer's) and the
//! standalone `ask` command.

use std::path::PathBuf;

use anyhow::Context;
use serde::Deserialize;
use sm_answer::Answerer;
use sm_graph::NodeConfig;
use sm_runtime::{Stage, StageContext};

use crate::{LlamaAnswerer, LlamaConfig};

/// The stage kind.
pub const KIND: &str = "vlm.llama";

/// Parameters as `sm_answer::stage::LLAMA` declares them (defaults filled in by smrun;
/// relative `model` / `mmproj` paths in a graph file are taken from the graph's folder).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LlamaParams {
    pub model: String,
    pub mmproj: String,
    pub n_ctx: u32,
    pub max_tokens: u32,
    /// 0 = automatic.
    pub threads: u32,
    pub seed: u32,
    pub temperature: f64,
    pub grammar: bool,
    pub format: String,
    pub chat_template: String,
}

impl LlamaParams {
    pub fn to_config(&self) -> anyhow::Result<LlamaConfig> {
        anyhow::ensure!(!self.model.trim().is_empty(), "parameter model is empty");
        let mut c = LlamaConfig::new(self.model.trim());
        c.mmproj = (!self.mmproj.trim().is_empty()).then(|| PathBuf::from(self.mmproj.trim()));
        c.n_ctx = self.n_ctx;
        c.max_tokens = self.max_tokens;
        if self.threads > 0 {
            c.threads = self.threads;
        }
        c.seed = self.seed;
        c.temperature = self.temperature as f32;
        c.grammar = self.grammar;
        c.format = self.format.parse()?;
        c.chat_template =
            (!self.chat_template.trim().is_empty()).then(|| self.chat_template.trim().to_string());
        Ok(c)
    }
}

/// The stage: loads the model once in `new`, answers the graph's question in `run`.
pub struct Llama {
    answerer: LlamaAnswerer,
}

impl Stage for Llama {
    type Params = LlamaParams;
    fn new(p: LlamaParams, _: &NodeConfig) -> anyhow::Result<Self> {
        let config = p.to_config()?;
        let answerer = LlamaAnswerer::new(config).context("loading vlm.llama")?;
        Ok(Llama { answerer })
    }
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        sm_answer::stage::answer_graph(ctx, &self.answerer)
    }
}

/// `sm-vlm-llama ask`: one question over a saved memory, printed like `smrun ask`.
#[derive(Debug, Clone, clap::Args)]
pub struct AskArgs {
    /// GGUF model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Multimodal projector GGUF (needs the `mtmd` build).
    #[arg(long)]
    pub mmproj: Option<PathBuf>,
    /// A saved spatial memory (memory.json).
    #[arg(long)]
    pub memory: PathBuf,
    /// The question.
    #[arg(long)]
    pub question: String,
    /// A multiple-choice option, e.g. "A. chair" (repeat for each).
    #[arg(long = "option")]
    pub options: Vec<String>,
    /// Print `{"answer": PARSED, "raw": TEXT, "ms": t, ...}`.
    #[arg(long)]
    pub json: bool,
    #[arg(long, default_value_t = 4096)]
    pub n_ctx: u32,
    #[arg(long, default_value_t = 16)]
    pub max_tokens: u32,
    /// CPU threads (0 = all cores, at most 8).
    #[arg(long, default_value_t = 0)]
    pub threads: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// 0 = greedy decoding.
    #[arg(long, default_value_t = 0.0)]
    pub temperature: f64,
    /// Let the model write free text instead of constraining it to a letter / number.
    #[arg(long)]
    pub no_grammar: bool,
    #[arg(long, default_value = "bev+text", value_parser = ["bev+text", "text", "points"])]
    pub format: String,
}

/// Runs `ask`; the output line (JSON or the raw reply) is returned for printing.
pub fn ask(a: &AskArgs) -> anyhow::Result<String> {
    let memory = sm_memory::Memory::load(&a.memory)
        .with_context(|| format!("loading {}", a.memory.display()))?;
    let params = LlamaParams {
        model: a.model.to_string_lossy().into_owned(),
        mmproj: a
            .mmproj
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_default(),
        n_ctx: a.n_ctx,
        max_tokens: a.max_tokens,
        threads: a.threads,
        seed: a.seed,
        temperature: a.temperature,
        grammar: !a.no_grammar,
        format: a.format.clone(),
        chat_template: String::new(),
    };
    let answerer = LlamaAnswerer::new(params.to_config()?)?;
    let ask = sm_answer::Ask {
        question: a.question.clone(),
        options: a.options.clone(),
    };
    let out = answerer.answer(&memory, &ask);
    Ok(if a.json {
        out.to_json().to_string()
    } else {
        out.raw
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> LlamaParams {
        LlamaParams {
            model: "m.gguf".into(),
            mmproj: " ".into(),
            n_ctx: 512,
            max_tokens: 4,
            threads: 0,
            seed: 7,
            temperature: 0.0,
            grammar: true,
            format: "text".into(),
            chat_template: String::new(),
        }
    }

    #[test]
    fn params_become_a_config() {
        let c = params().to_config().unwrap();
        assert_eq!(c.model, PathBuf::from("m.gguf"));
        assert_eq!(c.mmproj, None);
        assert_eq!((c.n_ctx, c.max_tokens, c.seed), (512, 4, 7));
        assert!(c.threads >= 1);
        assert_eq!(c.format, sm_bev::PromptFormat::Text);
        assert_eq!(c.chat_template, None);
        let mut p = params();
        p.format = "sketch".into();
        assert!(p.to_config().is_err());
        p = params();
        p.model = "".into();
        assert!(p.to_config().is_err());
    }

    #[test]
    fn stage_descriptor_matches_params() {
        // Every declared parameter decodes into LlamaParams, and the kind and binary agree.
        let d = sm_answer::stage::LLAMA;
        assert_eq!(d.kind, KIND);
        assert_eq!(d.binary, "sm-vlm-llama");
        let mut obj = sm_graph::default_params(&d).expect("descriptor defaults");
        obj["model"] = serde_json::json!("m.gguf");
        let p: LlamaParams = serde_json::from_value(obj).unwrap();
        assert_eq!(p.format, "bev+text");
        assert!(p.grammar);
        assert_eq!(p.n_ctx, 4096);
    }
}
