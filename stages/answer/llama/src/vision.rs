//! The BEV image through llama.cpp's multimodal library (`mtmd`): a projector GGUF turns
//! the PNG into embeddings placed where the media marker stands in the prompt.

/// The text that marks where the image goes in the prompt.
pub fn marker() -> &'static str {
    #[cfg(feature = "mtmd")]
    {
        llama_cpp_2::mtmd::mtmd_default_marker()
    }
    #[cfg(not(feature = "mtmd"))]
    {
        "<__media__>"
    }
}

#[cfg(feature = "mtmd")]
pub use with_mtmd::Vision;

#[cfg(feature = "mtmd")]
mod with_mtmd {
    use std::path::Path;
    use std::sync::Mutex;

    use llama_cpp_2::context::LlamaContext;
    use llama_cpp_2::model::LlamaModel;
    use llama_cpp_2::mtmd::{MtmdBitmap, MtmdContext, MtmdContextParams, MtmdInputText};

    use crate::model::check_gguf;
    use crate::LlamaError;

    /// A loaded projector. Encoding is not thread-safe, hence the lock.
    pub struct Vision {
        ctx: Mutex<MtmdContext>,
    }

    impl Vision {
        pub fn load(path: &Path, model: &LlamaModel, threads: u32) -> Result<Self, LlamaError> {
            check_gguf(path).map_err(|e| match e {
                LlamaError::ModelMissing { path } => LlamaError::MmprojLoad {
                    message: "no such file".into(),
                    path,
                },
                other => other,
            })?;
            let name = path.to_str().ok_or_else(|| LlamaError::MmprojLoad {
                path: path.to_path_buf(),
                message: "path is not UTF-8".into(),
            })?;
            let params = MtmdContextParams {
                use_gpu: false,
                print_timings: false,
                n_threads: threads as i32,
                ..MtmdContextParams::default()
            };
            let ctx = MtmdContext::init_from_file(name, model, &params).map_err(|e| {
                LlamaError::MmprojLoad {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                }
            })?;
            if !ctx.support_vision() {
                return Err(LlamaError::NoVision {
                    path: path.to_path_buf(),
                });
            }
            Ok(Vision {
                ctx: Mutex::new(ctx),
            })
        }

        /// Tokenise the templated prompt with the image at its marker, check it fits, and
        /// decode it into `llama`; returns the next position.
        pub fn eval(
            &self,
            llama: &mut LlamaContext,
            prompt: &str,
            png: &[u8],
            n_batch: u32,
            fits: impl Fn(usize) -> Result<(), LlamaError>,
        ) -> Result<i32, LlamaError> {
            let mut ctx = self
                .ctx
                .lock()
                .map_err(|_| LlamaError::Image("projector lock poisoned".into()))?;
            let bitmap = MtmdBitmap::from_buffer(&ctx, png, false)
                .map_err(|e| LlamaError::Image(format!("decoding the BEV PNG: {e}")))?;
            let text = MtmdInputText {
                text: prompt.to_string(),
                add_special: true,
                parse_special: true,
            };
            let chunks = ctx
                .tokenize(text, &[&bitmap])
                .map_err(|e| LlamaError::Image(format!("tokenising the image prompt: {e}")))?;
            fits(chunks.total_tokens())?;
            chunks
                .eval_chunks(&mut ctx, llama, 0, 0, n_batch as i32, true)
                .map_err(|e| LlamaError::Decode(e.to_string()))
        }
    }
}
