//! Command-line interface (clap).

use std::ffi::OsString;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::args::{
    CheckArgs, CleanArgs, LogArgs, RealArgs, ReplayArgs, RunArgs, ScaleArgs, TransportArgs,
};
use crate::Exit;

/// SpatialMind: spatial cognition for small on-device VLMs, as a graph of processes.
#[derive(Debug, Parser)]
#[command(name = "smrun", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a graph (also `smrun GRAPH.toml ...`).
    Run(RunArgs),
    /// Validate a graph without starting anything.
    Check(CheckArgs),
    /// Print a graph as a Mermaid flowchart.
    Graph(CheckArgs),
    /// List every stage kind with its ports and parameters.
    Stages(StagesArgs),
    /// Benchmarks that print JSON.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Render scenes from real room layouts.
    #[command(subcommand)]
    Scene(crate::tools::SceneCommand),
    /// Run a graph on rendered scenes and score it with VSI-Bench's metrics.
    Eval(crate::eval::EvalArgs),
    /// Answer one question over a saved spatial memory.
    Ask(crate::tools::AskArgs),
    /// Ground-truth spatial memories.
    #[command(subcommand)]
    Memory(crate::tools::MemoryCommand),
    /// Remove the shared memory of runs whose smrun is gone (killed with SIGKILL).
    Clean(CleanArgs),
    /// Run a graph with some nodes replaced by their outputs from a recording (`--record`).
    Replay(ReplayArgs),
    /// List a recording's channels, or dump the messages of some of them.
    Log(LogArgs),
}

#[derive(Debug, Args)]
pub struct StagesArgs {
    /// As Markdown tables (the reference section of docs/PIPELINE.md).
    #[arg(long)]
    pub markdown: bool,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// One-way latency of the iceoryx2 zero-copy path against a Unix-socket copy.
    Transport(TransportArgs),
    /// XFeat matching on a stereo pair, against ground-truth disparity when given.
    Match(MatchArgs),
    /// Key frame selection against rendered ground truth (oracle detector).
    Sampler(SamplerArgs),
    /// Viewpoint alignment (MST vs sequential), refinement and fusion on rendered scenes.
    Align(Box<AlignArgs>),
    /// A graph on a real walk (scene directory with gt/poses.json), scored against its
    /// ground-truth poses and reference objects.
    Real(RealArgs),
    /// A graph on the first N frames of one long rendered walk, for each N: wall time,
    /// shared memory and peak RSS as the walk grows.
    Scale(ScaleArgs),
}

#[derive(Debug, Args)]
pub struct AlignArgs {
    /// Rendered scene directories (with gt/).
    #[arg(long, num_args = 1.., required = true)]
    pub scenes: Vec<PathBuf>,
    /// Key frames per scene, spread evenly over the video (both ends included).
    #[arg(long, default_value_t = 16)]
    pub key_frames: usize,
    /// Pixel matcher: xfeat, or oracle (ground-truth correspondences).
    #[arg(long, default_value = "xfeat", value_parser = ["xfeat", "oracle"])]
    pub matcher: String,
    /// Key frame similarity: embed (MobileNetV2 cosine), or oracle (co-visibility).
    #[arg(long, default_value = "embed", value_parser = ["embed", "oracle"])]
    pub similarity: String,
    /// Depth: sensor (simulated sensor depth), or exact (ground-truth depth, an oracle).
    #[arg(long, default_value = "sensor", value_parser = ["sensor", "exact"])]
    pub depth: String,
    /// Triangles each MST pair is checked in (0 = the paper's tree, no check).
    #[arg(long, default_value_t = 2)]
    pub verify_triangles: usize,
    /// Other pairs between two sub-trees each joining pair is checked against (0 = off).
    #[arg(long, default_value_t = 3)]
    pub verify_links: usize,
    /// Predicted rotation standard deviation (degrees) above which a pair joins the tree
    /// only after every more certain pair (0 = the paper's order).
    #[arg(long, default_value_t = 1.0)]
    pub defer_rotation_sigma: f64,
    /// Farthest (in frames) a bridge through ordinary frames reaches from a key frame the
    /// tree left out to an aligned one (0 = no bridges, the paper's tree).
    #[arg(long, default_value_t = 40)]
    pub bridge_gap: u64,
    /// Farthest apart (in frames) two key frames consecutive in time are chained through
    /// the ordinary frames for the pose graph (`align.mst` `odometry_span_s`; default: the
    /// bridge gap).
    #[arg(long)]
    pub odometry_span: Option<u64>,
    /// Check each interior frame of a bridge chain against the direct pair that skips it
    /// (`align.mst` `bridge_verify_hops`).
    #[arg(long, default_value = "off", value_parser = ["on", "off"])]
    pub bridge_verify_hops: String,
    /// Gauss-Newton iterations of the pose-graph variant reported beside the tree as
    /// `mst_pose_graph_ate_m` (0 = not run).
    #[arg(long, default_value_t = 20)]
    pub pose_graph: usize,
    /// Loop pairs aligned per key frame for the pose-graph variant.
    #[arg(long, default_value_t = 0)]
    pub loop_pairs: usize,
    /// The pose-graph variant also fits chains through the ordinary frames between key
    /// frames consecutive in time (`align.mst` `odometry`).
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    pub odometry: String,
    /// View check: pairs of views checked per tree edge (0 = off; default as align.mst).
    #[arg(long)]
    pub view_check: Option<usize>,
    /// View check: colour agreement below which a pair of views disagrees.
    #[arg(long)]
    pub view_colour: Option<f64>,
    /// View check: share of disagreeing pairs that refuses an edge (1 = any agreeing pair
    /// clears it).
    #[arg(long)]
    pub view_share: Option<f64>,
    /// View check: tree edges refused at most.
    #[arg(long)]
    pub view_rounds: Option<usize>,
    /// View check: blamed edges tried per round, the refusal its views agree with most kept
    /// (as align.mst's `view_check_lookahead`; 1 = the first ranked).
    #[arg(long)]
    pub view_lookahead: Option<usize>,
    /// Refine each pair by depth ICP (as align.mst's `icp`).
    #[arg(long, default_value = "off", value_parser = ["on", "off"])]
    pub icp: String,
    /// With --icp on: refuse a pair whose ICP keeps less than this share of the matches'
    /// inliers (as align.mst's `icp_refuse_below`; 0 = never).
    #[arg(long, default_value_t = 0.0)]
    pub icp_refuse_below: f64,
    /// Each match's depth fitted over the (2r+1)^2 pixels of its surface, r = this
    /// (as align.mst's `depth_window`; 0 = the pixel under the keypoint).
    #[arg(long)]
    pub depth_window: Option<usize>,
    /// The fitted depths' error as a share of one sensor pixel's (as align.mst's
    /// `depth_window_noise`).
    #[arg(long)]
    pub depth_window_noise: Option<f64>,
    /// Where each pair's matches come from: the task's object boxes or the whole image
    /// (as align.mst's `match_region`).
    #[arg(long, default_value = "boxes", value_parser = ["boxes", "image"])]
    pub match_region: String,
    /// Print JSON (the only format).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SamplerArgs {
    /// Rendered scene directories (with gt/visibility.json and questions.jsonl).
    #[arg(long, num_args = 1.., required = true)]
    pub scenes: Vec<PathBuf>,
    /// Fraction of frames the iterative search may score.
    #[arg(long, default_value_t = 0.25)]
    pub scored_fraction: f64,
    /// Pixel threshold for relevance and for the oracle detector.
    #[arg(long, default_value_t = 1000)]
    pub min_pixels: u64,
    /// Count only target frames as relevant (drop cues).
    #[arg(long)]
    pub targets_only: bool,
    /// Also report the paper's rule with each departure added one at a time.
    #[arg(long)]
    pub ablation: bool,
    /// Key frame budget B_t of the budgeted figures (iterative.budget, uniform.budget); 0 = none.
    #[arg(long, default_value_t = 24)]
    pub budget: usize,
    /// Print JSON (the only format).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct MatchArgs {
    #[arg(long)]
    pub left: PathBuf,
    #[arg(long)]
    pub right: PathBuf,
    /// Ground-truth disparity (.npz with float32 `arr_0`, left image pixels).
    #[arg(long)]
    pub disparity: Option<PathBuf>,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Print JSON (the only format).
    #[arg(long)]
    pub json: bool,
}

const VERBS: &[&str] = &[
    "run", "check", "graph", "stages", "bench", "scene", "memory", "eval", "ask", "clean",
    "replay", "log", "help",
];

/// `smrun GRAPH.toml ...` is `smrun run GRAPH.toml ...`.
pub fn normalise_args(args: impl Iterator<Item = OsString>) -> Vec<OsString> {
    let mut v: Vec<OsString> = args.collect();
    if let Some(first) = v.get(1).and_then(|a| a.to_str()) {
        // A word that is neither a command nor anything like a file is left to clap, which
        // names it and suggests the command it resembles (`chek` -> `check`).
        let path = std::path::Path::new(first);
        let file_like = first.contains(std::path::MAIN_SEPARATOR)
            || path.extension().is_some()
            || path.exists();
        if !first.starts_with('-') && !VERBS.contains(&first) && file_like {
            v.insert(1, OsString::from("run"));
        }
    }
    v
}

pub fn bench(cmd: BenchCommand) -> Result<(), Exit> {
    match cmd {
        BenchCommand::Transport(a) => crate::run::bench_transport(&a),
        BenchCommand::Sampler(a) => {
            let _ = a.json;
            let scenes = crate::eval::collect_scenes(&a.scenes)?;
            let mut cfg = sm_sampler::BenchConfig {
                min_pixels: a.min_pixels,
                scored_fraction: Some(a.scored_fraction),
                budget: a.budget,
                ..Default::default()
            };
            if a.ablation {
                cfg.variants = sm_sampler::eval::ablation_variants();
            }
            let opts = sm_bench::sampler_dirs::SceneBenchOptions {
                targets_only: a.targets_only,
                ..Default::default()
            };
            let r = sm_bench::sampler_dirs::bench_scene_dirs(&scenes, &cfg, &opts)
                .map_err(|e| Exit::usage(e.to_string()))?;
            println!(
                "{}",
                serde_json::to_string(&r).map_err(|e| Exit::failure(e.to_string()))?
            );
            Ok(())
        }
        BenchCommand::Match(a) => {
            let _ = a.json;
            let r = sm_perceive::matching::bench_match(
                &a.left,
                &a.right,
                a.disparity.as_deref(),
                sm_perceive::matching::XFeatConfig::default(),
                a.repeats.max(1),
            )
            .map_err(|e| Exit::usage(e.to_string()))?;
            println!(
                "{}",
                serde_json::to_string(&r).map_err(|e| Exit::failure(e.to_string()))?
            );
            Ok(())
        }
        BenchCommand::Real(a) => {
            let _ = a.run.json;
            crate::bench_real::bench_real(&a)
        }
        BenchCommand::Scale(a) => {
            let _ = a.run.json;
            crate::bench_scale::bench_scale(&a)
        }
        BenchCommand::Align(a) => {
            let _ = a.json;
            if let Some(k) = a.depth_window_noise {
                if !(k > 0.0 && k <= 1.0) {
                    return Err(Exit::usage(format!(
                        "--depth-window-noise must be in (0, 1], got {k}"
                    )));
                }
            }
            let defer_rotation_sigma_deg = sm_align::tree::defer_rotation_sigma_from_deg(
                a.defer_rotation_sigma,
            )
            .ok_or_else(|| {
                Exit::usage(format!(
                    "--defer-rotation-sigma must be >= 0 degrees, got {}",
                    a.defer_rotation_sigma
                ))
            })?;
            use sm_bench::align_dirs::{BenchMatcher, BenchSimilarity, DirBenchOptions};
            let opts = DirBenchOptions {
                key_frames: a.key_frames.max(2),
                matcher: if a.matcher == "oracle" {
                    BenchMatcher::Oracle
                } else {
                    BenchMatcher::XFeat
                },
                similarity: if a.similarity == "oracle" {
                    BenchSimilarity::Oracle
                } else {
                    BenchSimilarity::Embedding
                },
                depth: if a.depth == "exact" {
                    sm_bench::align_input::DepthChoice::Exact
                } else {
                    sm_bench::align_input::DepthChoice::Sensor
                },
                verify_triangles: a.verify_triangles,
                verify_links: a.verify_links,
                defer_rotation_sigma_deg,
                bridge: sm_align::BridgeParams {
                    max_gap_frames: a.bridge_gap,
                    max_odometry_frames: a.odometry_span.unwrap_or(a.bridge_gap),
                    verify_hops: a.bridge_verify_hops == "on",
                    ..sm_align::BridgeParams::default()
                },
                pose_graph_iterations: a.pose_graph,
                loop_pairs_per_frame: a.loop_pairs,
                odometry: a.odometry == "on",
                view_check: {
                    let d = sm_align::view_check::ViewCheckParams::default();
                    sm_align::view_check::ViewCheckParams {
                        pairs_per_edge: a.view_check.unwrap_or(d.pairs_per_edge),
                        min_colour_ratio: a.view_colour.unwrap_or(d.min_colour_ratio),
                        min_disagreeing_share: a.view_share.unwrap_or(d.min_disagreeing_share),
                        lookahead: a.view_lookahead.unwrap_or(d.lookahead),
                        ..d
                    }
                },
                view_check_rounds: a
                    .view_rounds
                    .unwrap_or(sm_align::view_check::VIEW_CHECK_ROUNDS),
                icp: (a.icp == "on").then(|| sm_align::icp::IcpParams {
                    refuse_below_support: a.icp_refuse_below,
                    ..sm_align::icp::IcpParams::default()
                }),
                depth_window_px: a
                    .depth_window
                    .unwrap_or(DirBenchOptions::default().depth_window_px),
                depth_window_noise: a
                    .depth_window_noise
                    .unwrap_or(DirBenchOptions::default().depth_window_noise),
                match_region: sm_align::pairwise::MatchRegion::parse(&a.match_region)
                    .unwrap_or(sm_align::pairwise::MatchRegion::Boxes),
                ..DirBenchOptions::default()
            };
            let r = sm_bench::align_dirs::bench_scene_dirs(&a.scenes, &opts)
                .map_err(|e| Exit::failure(e.to_string()))?;
            println!("{}", r.to_json());
            Ok(())
        }
    }
}
