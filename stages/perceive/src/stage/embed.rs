//! `embed.mobilenetv2` as a stage: embeddings of the final key frames (in batches of
//! `batch`) and their cosine similarity matrix, one `Similarity` message.

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_runtime::{Stage, StageContext};

use super::artefacts::write_json;
use super::held::rgb_view;
use super::keyframed::gather;
use super::service::{batches, positive};
use crate::embed::{similarity_matrix, Embedder};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbedParams {
    pub batch: i64,
}

pub struct Embed {
    embedder: Embedder,
    batch: usize,
}

impl Stage for Embed {
    type Params = EmbedParams;

    fn new(p: EmbedParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let batch = positive("batch", p.batch)?;
        let embedder = Embedder::load(batch).context("loading embed.mobilenetv2")?;
        Ok(Embed { embedder, batch })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut out = ctx.output("similarity")?;
        let mut g = gather(ctx, None)?;
        let mut embeddings = Vec::with_capacity(g.targets.len());
        let targets = g.targets.clone();
        for batch in batches(&targets, self.batch) {
            g.fetch(batch)?;
            let views = batch
                .iter()
                .map(|&i| {
                    g.frames
                        .get(i)
                        .with_context(|| format!("key frame {i} is not in the frame store"))
                        .and_then(rgb_view)
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            embeddings.extend(self.embedder.embed(&views)?);
            for &i in batch {
                g.frames.release(i);
            }
        }
        drop(g.frames);
        let similarity = similarity_matrix(&g.targets, &embeddings)?;
        out.send(&similarity)?;
        out.close()?;
        let path = write_json(
            ctx.out_dir(),
            &format!("{}.similarity.json", ctx.id()),
            &similarity,
        )?;
        tracing::info!(
            "similarity of {} key frames -> {}",
            g.targets.len(),
            path.display()
        );
        Ok(())
    }
}
