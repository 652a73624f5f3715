//! The pixel matcher a stage uses: the matcher service on input `matches` (a stage of its
//! own, `match.xfeat`), XFeat in this process (features once per frame), or the
//! ground-truth `matches.oracle` of a rendered scene, which must be named in every output.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Isometry3;
use sm_messages::{matches_from_values, CameraIntrinsics, MatchRequest, MatchResponse};
use sm_runtime::{ClientPort, StageContext};
use sm_scene_format::SceneDir;
use sm_vision::matching::XFeatConfig;
use sm_vision::RgbImage;

use sm_geometry::camera::DepthView;
use sm_geometry::error::AlignError;
use sm_geometry::kabsch::from_mat4;
use sm_geometry::matching::{FeatureCache, MatchCache, MatchResult, XFEAT_KIND};
use sm_geometry::oracle::{oracle_matches, OracleFrame};

/// Kind name of the oracle matcher.
pub const ORACLE_KIND: &str = "matches.oracle";

/// Pixel spacing and noise of the oracle's correspondences (about XFeat's density on a
/// 640x480 frame, and its sub-pixel error).
const ORACLE_STRIDE_PX: usize = 8;
const ORACLE_NOISE_PX: f64 = 0.5;

/// The matcher parameters every `sm-align` kind takes.
#[derive(Debug, Clone, PartialEq)]
pub struct MatcherParams {
    /// Input `matches` is wired: the matcher service answers.
    pub service: bool,
    pub matcher: String,
    pub scene: PathBuf,
    pub top_k: i64,
    pub min_cosine: f64,
    pub detection_threshold: f64,
}

/// Ground truth a rendered scene gives the oracle.
struct OracleScene {
    dir: SceneDir,
    world_from_camera: Vec<Isometry3<f64>>,
    gt_depth: HashMap<u64, Vec<f32>>,
}

enum Backend {
    XFeat(Box<FeatureCache>),
    Oracle(Box<OracleScene>),
    /// The service's client once [`StageMatcher::connect`] took it, and the kind its
    /// answers name.
    Service(Option<Box<ClientPort>>, String),
}

/// Matches between frames by index, cached per unordered pair.
pub struct StageMatcher {
    backend: Backend,
    cache: MatchCache,
}

impl StageMatcher {
    /// Loads XFeat or opens the oracle's scene (in `Stage::new`, before any port exists).
    pub fn load(p: &MatcherParams) -> anyhow::Result<Self> {
        let backend = match p.matcher.as_str() {
            "oracle" if p.service => anyhow::bail!(
                "parameter matcher = \"oracle\" and input `matches` name two matchers: leave `matches` unwired for the oracle"
            ),
            _ if p.service => Backend::Service(None, XFEAT_KIND.to_string()),
            "xfeat" => {
                anyhow::ensure!(
                    p.top_k >= 1,
                    "parameter top_k must be >= 1, got {}",
                    p.top_k
                );
                anyhow::ensure!(
                    (-1.0..=1.0).contains(&p.min_cosine),
                    "parameter min_cosine must be in [-1, 1], got {}",
                    p.min_cosine
                );
                let config = XFeatConfig {
                    top_k: usize::try_from(p.top_k).context("parameter top_k is too large")?,
                    min_cosine: p.min_cosine as f32,
                    detection_threshold: p.detection_threshold as f32,
                    ..XFeatConfig::default()
                };
                Backend::XFeat(Box::new(
                    FeatureCache::load(config).context("loading match.xfeat")?,
                ))
            }
            "oracle" => {
                anyhow::ensure!(
                    !p.scene.as_os_str().is_empty(),
                    "matcher = \"oracle\" needs the rendered scene: set parameter `scene`"
                );
                let dir = SceneDir::open(&p.scene)
                    .with_context(|| format!("opening scene {}", p.scene.display()))?;
                let poses = dir
                    .poses()
                    .context("reading gt/poses.json")?
                    .context("the oracle matcher needs gt/poses.json")?;
                let world_from_camera = poses
                    .iter()
                    .map(|p| from_mat4(&p.world_from_camera))
                    .collect::<Result<_, _>>()
                    .context("gt/poses.json")?;
                Backend::Oracle(Box::new(OracleScene {
                    dir,
                    world_from_camera,
                    gt_depth: HashMap::new(),
                }))
            }
            other => anyhow::bail!("parameter matcher must be xfeat or oracle, got {other:?}"),
        };
        Ok(Self {
            backend,
            cache: MatchCache::default(),
        })
    }

    /// Takes the client of input `matches` when the service answers (after `load`, once
    /// the stage runs).
    pub fn connect(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        if let Backend::Service(client, _) = &mut self.backend {
            *client = Some(Box::new(ctx.client("matches")?));
        }
        Ok(())
    }

    /// Lets the service go: it serves until every client has gone.
    pub fn disconnect(&mut self) {
        if let Backend::Service(client, _) = &mut self.backend {
            *client = None;
        }
    }

    /// Stage kind of the matcher (`match.xfeat`, `matches.oracle`).
    pub fn kind(&self) -> &str {
        match &self.backend {
            Backend::XFeat(_) => XFEAT_KIND,
            Backend::Oracle(_) => ORACLE_KIND,
            Backend::Service(_, kind) => kind,
        }
    }

    pub fn is_oracle(&self) -> bool {
        matches!(self.backend, Backend::Oracle(_))
    }

    /// Matches `(pixel in a, pixel in b, score)` between frames `a` and `b`.
    /// `image_of` gives a frame's pixels (XFeat only; each frame once).
    pub fn matches<I>(
        &mut self,
        a: u64,
        b: u64,
        camera: &CameraIntrinsics,
        image_of: I,
    ) -> MatchResult
    where
        I: Fn(u64) -> Result<RgbImage, AlignError>,
    {
        let backend = &mut self.backend;
        self.cache.get(a, b, |lo, hi| match backend {
            Backend::XFeat(x) => x.match_pair(lo, hi, image_of),
            Backend::Oracle(o) => o.matches(lo, hi, camera),
            Backend::Service(client, kind) => {
                let client = client.as_deref_mut().ok_or_else(|| {
                    AlignError::InvalidInput("the matcher service is not connected".into())
                })?;
                ask(client, lo, hi, kind)
            }
        })
    }
}

/// The matches of `(a, b)` from the service; its error, or an answer that does not add
/// up, ends the alignment.
fn ask(client: &mut ClientPort, a: u64, b: u64, kind: &mut String) -> MatchResult {
    let service =
        |e: String| AlignError::Model(format!("match service ({}): {e}", client_name(a, b)));
    let response = client
        .call(&MatchRequest { a, b })
        .map_err(|e| service(e.to_string()))?;
    let meta: MatchResponse = response.meta().map_err(|e| service(e.to_string()))?;
    if let Some(e) = meta.error {
        return Err(service(e));
    }
    if (meta.a, meta.b) != (a, b) {
        return Err(service(format!(
            "answered for frames {} and {}",
            meta.a, meta.b
        )));
    }
    let values = response.blob_f32().map_err(|e| service(e.to_string()))?;
    let matches = matches_from_values(values, meta.matches).ok_or_else(|| {
        service(format!(
            "{} values for {} matches",
            values.len(),
            meta.matches
        ))
    })?;
    *kind = meta.matcher;
    Ok(matches)
}

fn client_name(a: u64, b: u64) -> String {
    format!("frames {a} and {b}")
}

impl OracleScene {
    fn gt_depth(&mut self, i: u64) -> Result<(), AlignError> {
        if self.gt_depth.contains_key(&i) {
            return Ok(());
        }
        let idx =
            usize::try_from(i).map_err(|_| AlignError::InvalidInput(format!("frame index {i}")))?;
        let d = self
            .dir
            .gt_depth(idx)
            .map_err(|e| AlignError::InvalidInput(format!("scene: {e}")))?
            .ok_or_else(|| {
                AlignError::InvalidInput(format!("scene has no gt/depth for frame {i}"))
            })?;
        self.gt_depth.insert(i, d);
        Ok(())
    }

    fn matches(&mut self, a: u64, b: u64, camera: &CameraIntrinsics) -> MatchResult {
        self.gt_depth(a)?;
        self.gt_depth(b)?;
        let frame = |i: u64| -> Result<OracleFrame<'_>, AlignError> {
            let pose = usize::try_from(i)
                .ok()
                .and_then(|i| self.world_from_camera.get(i))
                .ok_or_else(|| {
                    AlignError::InvalidInput(format!("scene has no pose for frame {i}"))
                })?;
            let depth = self
                .gt_depth
                .get(&i)
                .ok_or_else(|| AlignError::InvalidInput(format!("no gt depth for frame {i}")))?;
            Ok(OracleFrame {
                intrinsics: *camera,
                depth: DepthView::new(camera.width, camera.height, depth)?,
                world_from_camera: *pose,
            })
        };
        let seed = 0x0AC1E ^ (a << 32) ^ b;
        Ok(oracle_matches(
            &frame(a)?,
            &frame(b)?,
            ORACLE_STRIDE_PX,
            ORACLE_NOISE_PX,
            seed,
        ))
    }
}

/// The provenance of a memory: `pipeline`, plus every oracle that fed it
/// (`pipeline+detect.oracle+matches.oracle`), so that no oracle result passes as a model's.
pub fn oracle_provenance<'a, I>(sources: I) -> String
where
    I: IntoIterator<Item = &'a str>,
{
    let mut oracles: Vec<&str> = sources
        .into_iter()
        .filter(|s| s.contains("oracle"))
        .collect();
    oracles.sort_unstable();
    oracles.dedup();
    std::iter::once("pipeline")
        .chain(oracles)
        .collect::<Vec<_>>()
        .join("+")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn provenance_names_each_oracle_once() {
        assert_eq!(
            oracle_provenance(["detect.centernet", "match.xfeat"]),
            "pipeline"
        );
        assert_eq!(
            oracle_provenance([
                "detect.oracle",
                "match.xfeat",
                "detect.oracle",
                "depth:oracle"
            ]),
            "pipeline+depth:oracle+detect.oracle"
        );
    }
}
