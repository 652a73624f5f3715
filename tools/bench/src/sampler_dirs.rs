//! `smrun bench sampler --scenes DIR...`: every question of every rendered scene folder is
//! grounded the way `grounding.lexical` does it in the pipeline (MiniLM over the scene's own
//! labels, which is what `detect.oracle` reports, cues from the oracle detections of a few
//! sampled frames), then every sampler runs on that grounding ([`bench_sampler`]).

use std::path::{Path, PathBuf};

use serde::Serialize;
use sm_grounding::{
    sample_positions, LabelMapper, LexicalGrounder, LexicalParams, MiniLm, SYNONYM_PRIOR,
};

use sm_sampler::detect::{Detector, OracleDetector};
use sm_sampler::eval::{bench_sampler, BenchConfig, BenchReport, BenchScene};
use sm_sampler::scene_dir::load_scene;
use sm_sampler::SamplerError;

/// Grounding settings of the scene benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneBenchOptions {
    /// Frames scored by the oracle for cue objects per question (`grounding.lexical`'s
    /// `sample_frames`).
    pub sample_frames: usize,
    /// Drop the cues (targets only), to measure what cues add.
    pub targets_only: bool,
    /// Seed of the grounding frame samples (question `q` of the run uses `seed + q`).
    pub seed: u64,
    /// Histogram bins per channel for SIMILARITY.
    pub hist_bins: usize,
}

impl Default for SceneBenchOptions {
    fn default() -> Self {
        Self {
            sample_frames: 4,
            targets_only: false,
            seed: 11,
            hist_bins: 8,
        }
    }
}

/// The JSON of `smrun bench sampler`: [`BenchReport`] (`samplers`, `detector`, `scenes`,
/// `warm_transitions`) plus what it ran on.
#[derive(Debug, Clone, Serialize)]
pub struct SceneBenchReport {
    #[serde(flatten)]
    pub report: BenchReport,
    /// Scene folders used.
    pub scene_dirs: usize,
    /// Folders without `gt/visibility.json`.
    pub skipped: Vec<String>,
    /// Questions benchmarked (those whose grounding found a target or a cue).
    pub questions: usize,
    /// Questions dropped because grounding found nothing to look for.
    pub ungrounded: usize,
    pub min_pixels: u64,
    pub cues: bool,
    pub w_target: f64,
    pub w_cue: f64,
    pub scored_fraction_asked: Option<f64>,
}

fn grounding_error(e: sm_grounding::GroundingError) -> SamplerError {
    SamplerError::Grounding(e.to_string())
}

/// Rendered scene folders read and grounded, one [`BenchScene`] per grounded question.
#[derive(Debug, Clone)]
pub struct GroundedScenes {
    pub scenes: Vec<BenchScene>,
    /// Scene folders used.
    pub scene_dirs: usize,
    /// Folders without `gt/visibility.json`.
    pub skipped: Vec<String>,
    /// Questions dropped because grounding found nothing to look for.
    pub ungrounded: usize,
}

/// Reads rendered scene folders and grounds every question the way `grounding.lexical`
/// does in the pipeline. Loads MiniLM once from the project's models folder.
pub fn ground_scene_dirs(
    dirs: &[PathBuf],
    cfg: &BenchConfig,
    options: &SceneBenchOptions,
) -> Result<GroundedScenes, SamplerError> {
    let mut embedder = Some(MiniLm::load().map_err(grounding_error)?);
    let mut scenes = Vec::new();
    let mut skipped = Vec::new();
    let mut used = 0usize;
    let mut ungrounded = 0usize;
    let mut question_no = 0u64;
    for dir in dirs {
        if !dir.join("gt/visibility.json").is_file() {
            skipped.push(dir.display().to_string());
            continue;
        }
        used += 1;
        let scene = load_scene(dir, cfg.params.window, options.hist_bins)?;
        let model = embedder
            .take()
            .ok_or_else(|| SamplerError::Grounding("text encoder lost".into()))?;
        let mapper = LabelMapper::new(model, scene.labels.clone(), SYNONYM_PRIOR)
            .map_err(grounding_error)?;
        let mut grounder = LexicalGrounder::new(mapper, LexicalParams::default());
        let mut oracle = OracleDetector {
            visibility: scene.visibility.clone(),
            min_pixels: cfg.min_pixels,
        };
        let grounded = ground_questions(
            dir,
            &scene,
            &mut grounder,
            &mut oracle,
            options,
            &mut question_no,
        );
        embedder = Some(grounder.mapper.into_embedder());
        let grounded = grounded?;
        ungrounded += scene.questions.len() - grounded.len();
        scenes.extend(grounded);
    }
    Ok(GroundedScenes {
        scenes,
        scene_dirs: used,
        skipped,
        ungrounded,
    })
}

/// Runs the sampler benchmark on rendered scene folders (the scene tool's output).
pub fn bench_scene_dirs(
    dirs: &[PathBuf],
    cfg: &BenchConfig,
    options: &SceneBenchOptions,
) -> Result<SceneBenchReport, SamplerError> {
    let grounded = ground_scene_dirs(dirs, cfg, options)?;
    let report = bench_sampler(&grounded.scenes, cfg)?;
    Ok(SceneBenchReport {
        report,
        scene_dirs: grounded.scene_dirs,
        skipped: grounded.skipped,
        questions: grounded.scenes.len(),
        ungrounded: grounded.ungrounded,
        min_pixels: cfg.min_pixels,
        cues: !options.targets_only,
        w_target: cfg.params.w_target,
        w_cue: cfg.params.w_cue,
        scored_fraction_asked: cfg.scored_fraction,
    })
}

fn ground_questions(
    dir: &Path,
    scene: &sm_sampler::scene_dir::SceneData,
    grounder: &mut LexicalGrounder<MiniLm>,
    oracle: &mut OracleDetector,
    options: &SceneBenchOptions,
    question_no: &mut u64,
) -> Result<Vec<BenchScene>, SamplerError> {
    let n = scene.visibility.len();
    let mut out = Vec::new();
    for q in &scene.questions {
        let sampled = sample_positions(n, options.sample_frames, options.seed + *question_no);
        *question_no += 1;
        let dets = oracle.detect(&sampled)?;
        let mut g = grounder
            .ground(&q.question, &dets)
            .map_err(|e| SamplerError::Grounding(format!("{}: {}: {e}", dir.display(), q.id)))?
            .grounding;
        if options.targets_only {
            g.cues.clear();
        }
        if g.targets.is_empty() && g.cues.is_empty() {
            continue;
        }
        out.push(BenchScene {
            name: q.id.clone(),
            visibility: scene.visibility.clone(),
            grounding: g,
            similarity: scene.similarity.clone(),
            fps: scene.fps,
            instances: scene.instances.clone(),
        });
    }
    Ok(out)
}
