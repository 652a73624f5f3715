//! Task grounding for SpatialMind (Section 3.1): from a question, ranked target objects and
//! weighted cue objects in the detector's vocabulary.
//!
//! - [`parse_question`]: VSI-Bench templates and free-form requests → object phrases.
//! - [`WordPiece`] + [`MiniLm`]: all-MiniLM-L6-v2 sentence embeddings through `sm-onnx`.
//! - [`LabelMapper`]: phrase → nearest vocabulary label by embedding (small synonym prior).
//! - [`LexicalGrounder`] (`grounding.lexical`) and [`vlm_grounding`] (`grounding.vlm`): the
//!   two swappable ways of producing a [`sm_messages::Grounding`].

pub mod embed;
pub mod lexical;
pub mod minilm;
pub mod parse;
pub mod stage;
pub mod vlm;
pub mod wordpiece;

use std::path::{Path, PathBuf};

pub use embed::{
    cosine, l2_normalise, LabelMapper, LabelMatch, MatchVia, TextEmbedder, SYNONYM_PRIOR,
};
pub use lexical::{
    ranked_labels, sample_positions, target_weight, GroundingResult, LexicalGrounder, LexicalParams,
};
pub use minilm::{minilm_entry, MiniLm, MINILM_DIM, MINILM_NAME, MINILM_SHA256};
pub use parse::{
    free_form_phrases, parse_question, split_questions, ObjectPhrase, ParsedQuestion, PhraseRole,
    QuestionKind,
};
pub use vlm::{parse_vlm_reply, vlm_grounding, vlm_prompt, ReplyObject, VlmReply};
pub use wordpiece::{Encoding, WordPiece};

/// Errors of task grounding.
#[derive(Debug, thiserror::Error)]
pub enum GroundingError {
    #[error("reading {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("tokenizer: {0}")]
    Tokenizer(String),
    #[error("text encoder: {0}")]
    Onnx(#[from] sm_onnx::OnnxError),
    #[error("embedding: {0}")]
    Embedding(String),
    #[error("vocabulary: {0}")]
    Vocabulary(String),
    #[error("malformed VLM reply ({reason}); reply starts: {excerpt:?}")]
    MalformedReply { reason: String, excerpt: String },
}

/// Reads a label file (one label a line, e.g. `models/coco80_labels.txt`).
pub fn read_labels(path: &Path) -> Result<Vec<String>, GroundingError> {
    let text = std::fs::read_to_string(path).map_err(|e| GroundingError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let labels: Vec<String> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_string)
        .collect();
    if labels.is_empty() {
        return Err(GroundingError::Vocabulary(format!(
            "{} has no labels",
            path.display()
        )));
    }
    Ok(labels)
}

/// `grounding.lexical` with MiniLM over the COCO-80 vocabulary of the models folder.
pub fn lexical_grounder(params: LexicalParams) -> Result<LexicalGrounder<MiniLm>, GroundingError> {
    let dir = MiniLm::models_dir()?;
    let labels = read_labels(&dir.join("coco80_labels.txt"))?;
    let mapper = LabelMapper::new(MiniLm::load()?, labels, SYNONYM_PRIOR)?;
    Ok(LexicalGrounder::new(mapper, params))
}
