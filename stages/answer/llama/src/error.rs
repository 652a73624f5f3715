//! Why the llama backend could not load or answer. Every file error names the file, so a
//! graph that points at the wrong path says which one.

use std::path::PathBuf;

use sm_bev::RasterError;

#[derive(Debug, thiserror::Error)]
pub enum LlamaError {
    #[error("model file {} does not exist (for SmolLM2-135M run tools/fetch-smollm2.sh)", path.display())]
    ModelMissing { path: PathBuf },
    #[error("model file {} is not readable: {source}", path.display())]
    ModelUnreadable {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("model file {} is not a GGUF file (starts with {magic:02x?}, expected \"GGUF\")", path.display())]
    NotGguf { path: PathBuf, magic: Vec<u8> },
    #[error("llama.cpp could not load the model {}: {message}", path.display())]
    ModelLoad { path: PathBuf, message: String },
    #[error(
        "mmproj {} given, but sm-vlm-llama was built without images: rebuild with `--features mtmd`",
        path.display()
    )]
    NoImageSupport { path: PathBuf },
    #[error("llama.cpp could not load the mmproj {}: {message}", path.display())]
    MmprojLoad { path: PathBuf, message: String },
    #[error("mmproj {} has no vision encoder", path.display())]
    NoVision { path: PathBuf },
    #[error(
        "prompt format `points` is an image only: give an `mmproj` (or use `text` / `bev+text`)"
    )]
    ImageFormatWithoutMmproj,
    #[error("bad llama configuration: {0}")]
    Config(String),
    #[error("llama.cpp backend: {0}")]
    Backend(String),
    #[error("model {} has no usable chat template: {message}", path.display())]
    Template { path: PathBuf, message: String },
    #[error(
        "the prompt is {tokens} tokens; with max_tokens {max_tokens} it does not fit n_ctx {n_ctx}"
    )]
    PromptTooLong {
        tokens: usize,
        max_tokens: u32,
        n_ctx: u32,
    },
    #[error("llama.cpp context: {0}")]
    Context(String),
    #[error("llama.cpp decode: {0}")]
    Decode(String),
    #[error("grammar rejected by llama.cpp ({message}):\n{grammar}")]
    Grammar { grammar: String, message: String },
    #[error("image prompt: {0}")]
    Image(String),
    #[error("rendering the visual prompt: {0}")]
    Render(#[from] RasterError),
}
