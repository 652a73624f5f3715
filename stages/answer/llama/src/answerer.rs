//! `LlamaAnswerer`: the shared prompt, put through the model's chat template, decoded by
//! an embedded llama.cpp under a grammar that only admits a parseable answer.

use std::num::NonZeroU32;
use std::time::Instant;

use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::context::LlamaContext;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::{LlamaChatMessage, LlamaChatTemplate, LlamaModel};
use llama_cpp_2::sampling::LlamaSampler;
use sm_answer::prompt::build_prompt;
use sm_answer::{parse_reply, AnswerOutput, Answerer, Ask, Parsed};
use sm_bev::{render_prompt, PromptFormat};
use sm_memory::Memory;

use crate::grammar::{answer_grammar, ROOT};
use crate::model::{backend, load_model};
use crate::{LlamaConfig, LlamaError};

/// Backend name in `answer.json`.
pub const BACKEND: &str = "vlm.llama";

/// A loaded model ready to answer. Each answer runs in a fresh context (the KV cache is
/// not kept between questions), so answers do not depend on what was asked before.
pub struct LlamaAnswerer {
    // Declared before `model`: the projector refers to the model and must go first.
    #[cfg(feature = "mtmd")]
    vision: Option<crate::vision::Vision>,
    model: LlamaModel,
    template: LlamaChatTemplate,
    config: LlamaConfig,
}

impl std::fmt::Debug for LlamaAnswerer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LlamaAnswerer")
            .field("config", &self.config)
            .field("template", &self.template)
            .finish_non_exhaustive()
    }
}

impl LlamaAnswerer {
    /// Load the model (and the projector, when configured).
    pub fn new(config: LlamaConfig) -> Result<Self, LlamaError> {
        config.validate()?;
        #[cfg(not(feature = "mtmd"))]
        if let Some(path) = &config.mmproj {
            return Err(LlamaError::NoImageSupport { path: path.clone() });
        }
        let model = load_model(&config.model)?;
        let template = match &config.chat_template {
            Some(name) => LlamaChatTemplate::new(name).map_err(|e| e.to_string()),
            None => model.chat_template(None).map_err(|e| e.to_string()),
        }
        .map_err(|message| LlamaError::Template {
            path: config.model.clone(),
            message,
        })?;
        #[cfg(feature = "mtmd")]
        let vision = match &config.mmproj {
            Some(path) => Some(crate::vision::Vision::load(path, &model, config.threads)?),
            None => None,
        };
        Ok(LlamaAnswerer {
            #[cfg(feature = "mtmd")]
            vision,
            model,
            template,
            config,
        })
    }

    pub fn config(&self) -> &LlamaConfig {
        &self.config
    }

    /// The loaded model (for inspecting its vocabulary).
    pub fn model(&self) -> &LlamaModel {
        &self.model
    }

    /// Whether the BEV image reaches the model (an mmproj is loaded and the format has one).
    pub fn sees_image(&self) -> bool {
        #[cfg(feature = "mtmd")]
        {
            self.vision.is_some() && self.config.format != PromptFormat::Text
        }
        #[cfg(not(feature = "mtmd"))]
        {
            false
        }
    }

    /// The full prompt after the chat template, with the media marker where the image goes
    /// when [`sees_image`](Self::sees_image).
    pub fn chat_prompt(
        &self,
        memory: &Memory,
        ask: &Ask,
    ) -> Result<(String, Option<Vec<u8>>), LlamaError> {
        let image = self.sees_image();
        let format = if image {
            self.config.format
        } else {
            PromptFormat::Text
        };
        let vp = render_prompt(memory, format, &self.config.bev, &[])?;
        let mut content = build_prompt(ask, &vp.text, image);
        if image {
            content = format!("{}\n{content}", crate::vision::marker());
        }
        let message = LlamaChatMessage::new("user".into(), content)
            .map_err(|e| LlamaError::Context(format!("prompt: {e}")))?;
        let text = self
            .model
            .apply_chat_template(&self.template, &[message], true)
            .map_err(|e| LlamaError::Template {
                path: self.config.model.clone(),
                message: e.to_string(),
            })?;
        Ok((text, if image { vp.png } else { None }))
    }

    /// Render, prompt, generate, parse: the reply text and the parsed answer.
    pub fn try_answer(&self, memory: &Memory, ask: &Ask) -> Result<(String, Parsed), LlamaError> {
        let (prompt, png) = self.chat_prompt(memory, ask)?;
        let n_ctx = self.config.n_ctx;
        let threads = self.config.threads as i32;
        let params = LlamaContextParams::default()
            .with_n_ctx(NonZeroU32::new(n_ctx))
            .with_n_batch(n_ctx)
            .with_n_threads(threads)
            .with_n_threads_batch(threads);
        let mut ctx = self
            .model
            .new_context(backend()?, params)
            .map_err(|e| LlamaError::Context(e.to_string()))?;
        let t_prompt = Instant::now();
        let n_past = match png {
            Some(png) => self.eval_image_prompt(&mut ctx, &prompt, &png)?,
            None => self.eval_text_prompt(&mut ctx, &prompt)?,
        };
        let grammar = self.config.grammar.then(|| answer_grammar(&ask.options));
        let prompt_ms = t_prompt.elapsed().as_secs_f64() * 1e3;
        let t_gen = Instant::now();
        let raw = self.generate(&mut ctx, n_past, grammar.as_deref())?;
        tracing::info!(
            "vlm.llama: prompt of {n_past} positions decoded in {prompt_ms:.0} ms, reply {raw:?} in {:.0} ms",
            t_gen.elapsed().as_secs_f64() * 1e3
        );
        let parsed = parse_reply(&raw, &ask.options);
        Ok((raw, parsed))
    }

    fn check_fits(&self, tokens: usize) -> Result<(), LlamaError> {
        if tokens + self.config.max_tokens as usize > self.config.n_ctx as usize {
            return Err(LlamaError::PromptTooLong {
                tokens,
                max_tokens: self.config.max_tokens,
                n_ctx: self.config.n_ctx,
            });
        }
        Ok(())
    }

    /// Decode the templated prompt in one batch; returns the next position.
    fn eval_text_prompt(&self, ctx: &mut LlamaContext, prompt: &str) -> Result<i32, LlamaError> {
        // The template wrote the special tokens as text: parse them.
        let tokens = self.model.vocab().tokenize(prompt.as_bytes(), true, true);
        if tokens.is_empty() {
            return Err(LlamaError::Decode("the prompt has no tokens".into()));
        }
        self.check_fits(tokens.len())?;
        let mut batch = LlamaBatch::new(tokens.len(), 1);
        batch
            .add_sequence(&tokens, 0, false)
            .map_err(|e| LlamaError::Decode(e.to_string()))?;
        ctx.decode(&mut batch)
            .map_err(|e| LlamaError::Decode(e.to_string()))?;
        i32::try_from(tokens.len()).map_err(|_| LlamaError::Decode("prompt too long".into()))
    }

    #[cfg(feature = "mtmd")]
    fn eval_image_prompt(
        &self,
        ctx: &mut LlamaContext,
        prompt: &str,
        png: &[u8],
    ) -> Result<i32, LlamaError> {
        let vision = self
            .vision
            .as_ref()
            .ok_or_else(|| LlamaError::Image("no mmproj loaded".into()))?;
        vision.eval(ctx, prompt, png, self.config.n_ctx, |n| self.check_fits(n))
    }

    #[cfg(not(feature = "mtmd"))]
    fn eval_image_prompt(
        &self,
        _: &mut LlamaContext,
        _: &str,
        _: &[u8],
    ) -> Result<i32, LlamaError> {
        Err(LlamaError::Image(
            "built without the `mtmd` feature: images are not supported".into(),
        ))
    }

    /// Sample up to `max_tokens` after position `n_past`, stopping at end of generation.
    fn generate(
        &self,
        ctx: &mut LlamaContext,
        n_past: i32,
        grammar: Option<&str>,
    ) -> Result<String, LlamaError> {
        let mut chain = Vec::new();
        if let Some(g) = grammar {
            let sampler =
                LlamaSampler::grammar(&self.model, g, ROOT).map_err(|e| LlamaError::Grammar {
                    grammar: g.to_string(),
                    message: e.to_string(),
                })?;
            chain.push(sampler);
        }
        if self.config.temperature > 0.0 {
            chain.push(LlamaSampler::temp(self.config.temperature));
            chain.push(LlamaSampler::dist(self.config.seed));
        } else {
            chain.push(LlamaSampler::greedy());
        }
        let mut sampler = LlamaSampler::chain_simple(chain);
        let vocab = self.model.vocab();
        let mut bytes = Vec::new();
        let mut batch = LlamaBatch::new(1, 1);
        for pos in (n_past..).take(self.config.max_tokens as usize) {
            // Samples from the last output's logits and feeds the token to the grammar.
            let token = sampler.sample(ctx, -1);
            if vocab.is_eog(token) {
                break;
            }
            vocab.token_to_piece_into(token, &mut bytes, false, None);
            batch.clear();
            batch
                .add(token, pos, &[0], true)
                .map_err(|e| LlamaError::Decode(e.to_string()))?;
            ctx.decode(&mut batch)
                .map_err(|e| LlamaError::Decode(e.to_string()))?;
        }
        Ok(String::from_utf8_lossy(&bytes).trim().to_string())
    }
}

impl Answerer for LlamaAnswerer {
    fn backend(&self) -> &str {
        BACKEND
    }

    fn answer(&self, memory: &Memory, ask: &Ask) -> AnswerOutput {
        let t0 = Instant::now();
        let mut out = AnswerOutput::from_attempt(BACKEND, t0, self.try_answer(memory, ask));
        if out.parsed == Parsed::Unknown && out.error.is_none() {
            out.error = Some(format!(
                "no answer could be read from the reply {:?}",
                out.raw
            ));
        }
        out
    }
}
