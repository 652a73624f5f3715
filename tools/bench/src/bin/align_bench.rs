//! `align-bench --scenes DIR... [--key-frames N] [--matcher xfeat|oracle]
//! [--similarity embed|oracle] [--depth sensor|exact] [--verify-triangles N]
//! [--bridge-gap FRAMES] [--bridge-verify-hops on|off] [--view-check PAIRS] [--view-colour RATIO] [--view-share SHARE] [--view-rounds N] [--view-lookahead N] [--icp on|off] [--pose-graph ITERATIONS] [--odometry on|off] [--chain-rotation-sigma K] [--loop-pairs N] [--depth-window PX] [--depth-window-noise SHARE] [--key-frame-list
//! I,J,...]` (0 = no bridge frames / no view check / the tree without pose-graph refinement; the list replaces
//! evenly spaced key frames, e.g. to replay a pipeline run's key frames): the same report as
//! `smrun bench align --json`, in a small binary that builds in release without the rest of
//! smrun.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use sm_bench::align_dirs::{bench_scene_dirs, BenchMatcher, BenchSimilarity, DirBenchOptions};
use sm_bench::align_input::DepthChoice;

fn parse(args: &[String]) -> anyhow::Result<(Vec<PathBuf>, DirBenchOptions)> {
    let mut opts = DirBenchOptions::default();
    let mut scenes = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let value = |i: usize| {
            args.get(i + 1)
                .with_context(|| format!("{} needs a value", args[i]))
        };
        match args[i].as_str() {
            "--scenes" => {
                while i + 1 < args.len() && !args[i + 1].starts_with("--") {
                    scenes.push(PathBuf::from(&args[i + 1]));
                    i += 1;
                }
            }
            "--key-frames" => {
                opts.key_frames = value(i)?.parse().context("--key-frames")?;
                i += 1;
            }
            "--matcher" => {
                opts.matcher = match value(i)?.as_str() {
                    "xfeat" => BenchMatcher::XFeat,
                    "oracle" => BenchMatcher::Oracle,
                    v => bail!("--matcher must be xfeat or oracle, got {v}"),
                };
                i += 1;
            }
            "--similarity" => {
                opts.similarity = match value(i)?.as_str() {
                    "embed" => BenchSimilarity::Embedding,
                    "oracle" => BenchSimilarity::Oracle,
                    v => bail!("--similarity must be embed or oracle, got {v}"),
                };
                i += 1;
            }
            "--depth" => {
                opts.depth = match value(i)?.as_str() {
                    "sensor" => DepthChoice::Sensor,
                    "exact" => DepthChoice::Exact,
                    v => bail!("--depth must be sensor or exact, got {v}"),
                };
                i += 1;
            }
            "--verify-triangles" => {
                opts.verify_triangles = value(i)?.parse().context("--verify-triangles")?;
                i += 1;
            }
            "--verify-links" => {
                opts.verify_links = value(i)?.parse().context("--verify-links")?;
                i += 1;
            }
            "--defer-rotation-sigma" => {
                let v: f64 = value(i)?
                    .parse()
                    .context("--defer-rotation-sigma takes degrees")?;
                opts.defer_rotation_sigma_deg = sm_align::tree::defer_rotation_sigma_from_deg(v)
                    .with_context(|| {
                        format!("--defer-rotation-sigma must be >= 0 degrees, got {v}")
                    })?;
                i += 1;
            }
            "--key-frame-list" => {
                let list = value(i)?
                    .split(',')
                    .map(|x| x.trim().parse::<usize>())
                    .collect::<Result<Vec<_>, _>>()
                    .context("--key-frame-list takes comma-separated frame indices")?;
                opts.key_frame_list = Some(list);
                i += 1;
            }
            "--view-check" => {
                opts.view_check.pairs_per_edge = value(i)?.parse().context("--view-check")?;
                i += 1;
            }
            "--view-colour" => {
                opts.view_check.min_colour_ratio = value(i)?.parse().context("--view-colour")?;
                i += 1;
            }
            "--icp" => {
                opts.icp = match value(i)?.as_str() {
                    "on" => Some(sm_align::icp::IcpParams::default()),
                    "off" => None,
                    v => bail!("--icp must be on or off, got {v}"),
                };
                i += 1;
            }
            "--icp-min-points" => {
                let n = value(i)?
                    .parse()
                    .context("--icp-min-points takes a count")?;
                icp_of(&mut opts, "--icp-min-points")?.min_points = n;
                i += 1;
            }
            "--icp-max-move" => {
                let v = value(i)?;
                let (deg, m) = v
                    .split_once(',')
                    .and_then(|(d, m)| Some((d.parse().ok()?, m.parse().ok()?)))
                    .with_context(|| format!("--icp-max-move takes DEG,METRES, got {v}"))?;
                let ip = icp_of(&mut opts, "--icp-max-move")?;
                (ip.max_rotation_deg, ip.max_translation_m) = (deg, m);
                i += 1;
            }
            "--icp-refuse-below" => {
                let share = value(i)?
                    .parse()
                    .context("--icp-refuse-below takes a share")?;
                icp_of(&mut opts, "--icp-refuse-below")?.refuse_below_support = share;
                i += 1;
            }
            "--view-lookahead" => {
                opts.view_check.lookahead = value(i)?
                    .parse()
                    .context("--view-lookahead takes a count of edges")?;
                i += 1;
            }
            "--view-rounds" => {
                opts.view_check_rounds = value(i)?.parse().context("--view-rounds")?;
                i += 1;
            }
            "--view-share" => {
                opts.view_check.min_disagreeing_share =
                    value(i)?.parse().context("--view-share")?;
                i += 1;
            }
            "--pose-graph" => {
                opts.pose_graph_iterations = value(i)?.parse().context("--pose-graph")?;
                i += 1;
            }
            "--odometry" => {
                opts.odometry = match value(i)?.as_str() {
                    "on" => true,
                    "off" => false,
                    v => bail!("--odometry must be on or off, got {v}"),
                };
                i += 1;
            }
            "--chain-rotation-sigma" => {
                let k: f64 = value(i)?
                    .parse()
                    .context("--chain-rotation-sigma takes a factor")?;
                if !(k.is_finite() && k >= 0.0) {
                    bail!("--chain-rotation-sigma must be >= 0, got {k}");
                }
                opts.chain_rotation_sigma_factor = k;
                i += 1;
            }
            "--loop-pairs" => {
                opts.loop_pairs_per_frame = value(i)?.parse().context("--loop-pairs")?;
                i += 1;
            }
            "--bridge-verify-hops" => {
                opts.bridge.verify_hops = match value(i)?.as_str() {
                    "on" => true,
                    "off" => false,
                    v => bail!("--bridge-verify-hops must be on or off, got {v}"),
                };
                i += 1;
            }
            "--bridge-gap" => {
                opts.bridge.max_gap_frames = value(i)?.parse().context("--bridge-gap")?;
                opts.bridge.max_odometry_frames = opts.bridge.max_gap_frames;
                i += 1;
            }
            "--depth-window" => {
                opts.depth_window_px = value(i)?
                    .parse()
                    .context("--depth-window takes a radius in pixels")?;
                i += 1;
            }
            "--depth-window-noise" => {
                let k: f64 = value(i)?
                    .parse()
                    .context("--depth-window-noise takes a share")?;
                if !(k > 0.0 && k <= 1.0) {
                    bail!("--depth-window-noise must be in (0, 1], got {k}");
                }
                opts.depth_window_noise = k;
                i += 1;
            }
            "--json" => {}
            other => bail!("unknown argument {other}"),
        }
        i += 1;
    }
    if scenes.is_empty() {
        bail!("usage: align-bench --scenes DIR... [--key-frames N] [--matcher xfeat|oracle] [--similarity embed|oracle] [--depth sensor|exact]");
    }
    opts.key_frames = opts.key_frames.max(2);
    Ok((scenes, opts))
}

fn main() -> ExitCode {
    // `RUST_LOG=sm_align=debug` shows the view check's verdicts and trials per scene.
    sm_runtime::stage::init_tracing();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let run = || -> anyhow::Result<String> {
        let (scenes, opts) = parse(&args)?;
        Ok(bench_scene_dirs(&scenes, &opts)?.to_json())
    };
    match run() {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The ICP parameters a `--icp-*` flag tunes; `--icp on` must come first.
fn icp_of<'o>(
    opts: &'o mut DirBenchOptions,
    flag: &str,
) -> anyhow::Result<&'o mut sm_align::icp::IcpParams> {
    opts.icp
        .as_mut()
        .with_context(|| format!("{flag} needs --icp on before it"))
}
