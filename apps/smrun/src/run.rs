//! `smrun run`, `check` and `graph`: from a graph file to supervised processes.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use sm_graph::{Graph, Override, Registry};
use sm_supervisor::{LaunchSpec, RunOptions, SupervisorError};

use crate::args::{CheckArgs, ReplayArgs, RunArgs, TransportArgs};
use crate::registry::registry;
use crate::Exit;

fn parse_overrides(set: &[String]) -> Result<Vec<Override>, Exit> {
    set.iter()
        .map(|s| Override::parse(s).map_err(|e| Exit::usage(e.to_string())))
        .collect()
}

fn load(path: &Path, registry: &Registry, overrides: &[Override]) -> Result<Graph, Exit> {
    sm_graph::load_graph(path, registry, overrides).map_err(|e| Exit::usage(e.to_string()))
}

pub fn check(args: &CheckArgs) -> Result<(), Exit> {
    let registry = registry();
    let mut overrides = parse_overrides(&args.set)?;
    let mut g = load(&args.graph, &registry, &overrides)?;
    if let Some(input) = &args.input {
        overrides.extend(input_overrides(&g, &args.graph, input)?);
        g = load(&args.graph, &registry, &overrides)?;
    }
    crate::preflight::check_paths(&g, &registry, args.input.is_some())?;
    if args.input.is_some() {
        crate::preflight::check_scene_inputs(&g, &registry)?;
    }
    let hosts = sm_graph::hosts_with_nodes(&g);
    if hosts.len() > 1 {
        let per_host: Vec<String> = hosts
            .iter()
            .map(|h| format!("{} on {h}", g.nodes.iter().filter(|n| n.host == *h).count()))
            .collect();
        println!(
            "{}: ok ({} nodes: {})",
            args.graph.display(),
            g.nodes.len(),
            per_host.join(", ")
        );
    } else {
        println!("{}: ok ({} nodes)", args.graph.display(), g.nodes.len());
    }
    Ok(())
}

/// The overrides `--input PATH` makes: the graph's declared input parameters set to PATH.
fn input_overrides(header: &Graph, graph: &Path, input: &Path) -> Result<Vec<Override>, Exit> {
    if header.input_params.is_empty() {
        return Err(Exit::usage(format!(
            "--input: graph {} declares no input parameter ([graph] input = \"NODE.PARAM\")",
            graph.display()
        )));
    }
    if !input.exists() {
        return Err(Exit::usage(format!(
            "--input {}: no such file or directory",
            input.display()
        )));
    }
    let abs = std::path::absolute(input).unwrap_or_else(|_| input.to_path_buf());
    header
        .input_params
        .iter()
        .map(|target| {
            let value = toml::Value::String(abs.to_string_lossy().into_owned());
            Override::from_target(target, value, &format!("--input {}", input.display()))
                .map_err(|e| Exit::usage(e.to_string()))
        })
        .collect()
}

pub fn graph(args: &CheckArgs) -> Result<(), Exit> {
    let overrides = parse_overrides(&args.set)?;
    let g = load(&args.graph, &registry(), &overrides)?;
    print!("{}", sm_graph::mermaid(&g));
    Ok(())
}

/// Short id that keeps concurrent runs' services and shared memory apart.
/// The binary of the bridge between hosts (`runtime/bridge`).
const BRIDGE_BINARY: &str = "sm-bridge";

fn new_run_id() -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let mixed = (nanos as u64) ^ ((std::process::id() as u64) << 40);
    format!("{:08x}", (mixed ^ (mixed >> 29)) as u32)
}

fn default_out_dir(graph: &Graph, run_id: &str) -> PathBuf {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("runs").join(format!("{}-{secs}-{run_id}", graph.name))
}

/// Where stage binaries live: next to `smrun`, then each folder of `SM_STAGE_PATH`.
fn stage_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
    {
        dirs.push(dir);
    }
    if let Some(extra) = std::env::var_os("SM_STAGE_PATH") {
        dirs.extend(std::env::split_paths(&extra));
    }
    dirs
}

pub(crate) fn find_binary(name: &str) -> Option<PathBuf> {
    stage_dirs()
        .into_iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The question handed to a graph: its text plus, when the graph's query node has those
/// parameters, the options, the question type and the id.
#[derive(Debug, Clone, Default)]
pub struct QuerySpec {
    pub text: String,
    pub options: Vec<String>,
    pub question_type: Option<String>,
    pub id: Option<String>,
}

/// One graph run, as the CLI or `smrun eval` asks for it.
#[derive(Debug, Clone, Default)]
pub struct RunRequest {
    pub graph: PathBuf,
    pub set: Vec<String>,
    pub input: Option<PathBuf>,
    pub query: Option<QuerySpec>,
    pub out: Option<PathBuf>,
    pub timeout: Option<Duration>,
    /// `--stall-timeout` (`None`: the supervisor's default; zero: never).
    pub stall_timeout: Option<Duration>,
    /// `--stopped-timeout` (`None`: the supervisor's default; zero: never).
    pub stopped_timeout: Option<Duration>,
    /// Send node output to `OUT/log.txt` instead of the terminal, and draw nothing.
    pub quiet: bool,
    /// Record every message.
    pub record: Option<crate::record::RecordRequest>,
    /// Run some nodes from a recording instead.
    pub replay: Option<crate::record::ReplayRequest>,
    /// `--host`: start the nodes placed on this host and its bridge to the others.
    pub host: Option<String>,
}

/// The run a bench asks for: `graph` on `input` asked `query`, quiet (node output to
/// `OUT/log.txt`), nothing recorded.
pub fn bench_request(
    graph: &Path,
    set: Vec<String>,
    input: &Path,
    query: &str,
    out: &Path,
    timeout: Option<u64>,
) -> RunRequest {
    RunRequest {
        graph: graph.to_path_buf(),
        set,
        input: Some(input.to_path_buf()),
        query: Some(QuerySpec {
            text: query.to_string(),
            ..Default::default()
        }),
        out: Some(out.to_path_buf()),
        timeout: timeout.map(Duration::from_secs),
        stall_timeout: None,
        stopped_timeout: None,
        quiet: true,
        record: None,
        replay: None,
        host: None,
    }
}

pub fn run(args: &RunArgs) -> Result<(), Exit> {
    let out_dir = execute(&request(args))?;
    print_answer(&out_dir);
    Ok(())
}

/// The run `smrun run` (or `smrun replay`) asks for.
pub fn request(args: &RunArgs) -> RunRequest {
    RunRequest {
        graph: args.graph.clone(),
        set: args.set.clone(),
        input: args.input.clone(),
        query: args.query.clone().map(|text| QuerySpec {
            text,
            options: args.options.clone(),
            ..Default::default()
        }),
        out: args.out.clone(),
        timeout: args.timeout.map(Duration::from_secs),
        stall_timeout: Some(Duration::from_secs(args.stall_timeout)),
        stopped_timeout: Some(Duration::from_secs(args.stopped_timeout)),
        quiet: false,
        record: args.record.as_ref().map(|f| crate::record::RecordRequest {
            file: f.clone().unwrap_or_default(),
            compression: sm_record::Compression::parse(&args.record_compression)
                .unwrap_or_default(),
        }),
        replay: None,
        host: args.host.clone(),
    }
}

/// Validates, launches and supervises a graph; returns its output folder.
pub fn execute(req: &RunRequest) -> Result<PathBuf, Exit> {
    let registry = registry();
    let mut overrides = parse_overrides(&req.set)?;
    // `--input` and `--query` set the parameters the graph names; read the header first.
    let header = load(&req.graph, &registry, &overrides)?;
    if let Some(input) = &req.input {
        overrides.extend(input_overrides(&header, &req.graph, input)?);
    }
    if let Some(q) = &req.query {
        let target = header.query_param.as_deref().ok_or_else(|| {
            Exit::usage(format!(
                "--query: graph {} declares no query parameter ([graph] query = \"NODE.PARAM\")",
                req.graph.display()
            ))
        })?;
        let mut push = |target: &str, value: toml::Value, arg: &str| -> Result<(), Exit> {
            overrides.push(
                Override::from_target(target, value, arg)
                    .map_err(|e| Exit::usage(e.to_string()))?,
            );
            Ok(())
        };
        push(target, toml::Value::String(q.text.clone()), "--query")?;
        let node = target.split_once('.').map(|(n, _)| n).unwrap_or_default();
        let has = |param: &str| {
            header
                .nodes
                .iter()
                .find(|n| n.id == node)
                .is_some_and(|n| n.params.get(param).is_some())
        };
        if !q.options.is_empty() {
            if !has("options") {
                return Err(Exit::usage(format!(
                    "--option: query node \"{node}\" has no parameter \"options\""
                )));
            }
            let list =
                toml::Value::Array(q.options.iter().cloned().map(toml::Value::String).collect());
            push(&format!("{node}.options"), list, "--option")?;
        }
        if let (Some(t), true) = (&q.question_type, has("question_type")) {
            push(
                &format!("{node}.question_type"),
                toml::Value::String(t.clone()),
                "question_type",
            )?;
        }
        if let (Some(id), true) = (&q.id, has("id")) {
            push(&format!("{node}.id"), toml::Value::String(id.clone()), "id")?;
        }
    }
    let graph = load(&req.graph, &registry, &overrides)?;
    let host = crate::preflight::host_to_start(
        &graph,
        req.host.as_deref(),
        req.record.is_some() || req.replay.is_some(),
    )?;
    // A replay opens its recording and knows its replayed nodes before anything else: their
    // inputs (a scene folder, say) are not read, so only the live nodes' are checked.
    let replay = req
        .replay
        .as_ref()
        .map(|r| crate::record::prepare_replay(r, &graph))
        .transpose()?;
    let live = match &replay {
        Some(r) => crate::record::without(&graph, &r.nodes),
        None => graph.clone(),
    };
    // Only what this host runs reads its files here.
    let mut local = live.clone();
    if let Some(h) = &host {
        local.nodes.retain(|n| &n.host == h);
    }
    crate::preflight::check_paths(&local, &registry, true)?;
    crate::preflight::check_scene_inputs(&local, &registry)?;
    let record = req
        .record
        .as_ref()
        .map(|r| crate::record::record_target(&r.file))
        .transpose()?;

    let run_id = new_run_id();
    let out_dir = req
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(&graph, &run_id));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create output folder {}", out_dir.display()))?;
    let out_dir = std::fs::canonicalize(&out_dir)
        .with_context(|| format!("cannot resolve {}", out_dir.display()))?;
    let prefix = sm_supervisor::run_prefix(&run_id, std::process::id());
    let configs = match &host {
        Some(h) => sm_graph::host_configs(&graph, &registry, h, &run_id, &out_dir, &prefix),
        None => sm_graph::node_configs(&graph, &registry, &run_id, &out_dir, &prefix),
    };
    let record = record.zip(req.record.as_ref()).map(|(path, r)| {
        (
            path.unwrap_or_else(|| out_dir.join("run.mcap")),
            r.compression,
        )
    });
    let configs = crate::record::launch_configs(
        configs,
        &graph,
        &req.graph,
        replay.as_ref(),
        record.as_ref().map(|(p, c)| (p.as_path(), *c)),
        req.quiet,
    )?;

    let mut specs = Vec::new();
    for cfg in configs {
        let companion = cfg.kind == sm_graph::BRIDGE_KIND;
        let binary = if cfg.kind == sm_record::RECORDER_KIND || cfg.kind == sm_record::REPLAYER_KIND
        {
            sm_record::BINARY
        } else if companion {
            BRIDGE_BINARY
        } else if let Some(desc) = registry.get(&cfg.kind) {
            desc.binary
        } else {
            continue;
        };
        let program = find_binary(binary).ok_or_else(|| {
            Exit::usage(format!(
                "stage binary `{}` for node \"{}\" ({}) not found next to smrun or in SM_STAGE_PATH; build it with `cargo build --workspace --bins`",
                binary, cfg.id, cfg.kind
            ))
        })?;
        let mut spec = LaunchSpec::new(cfg, program);
        spec.companion = companion;
        specs.push(spec);
    }

    let mut opts = RunOptions::new(&out_dir);
    opts.timeout = req.timeout;
    if let Some(stall) = req.stall_timeout {
        opts.liveness.stall_after = (!stall.is_zero()).then_some(stall);
    }
    if let Some(stopped) = req.stopped_timeout {
        opts.liveness.stopped_after = (!stopped.is_zero()).then_some(stopped);
    }
    let cleanup_prefix = prefix.clone();
    opts.cleanup = Some(Box::new(move || {
        sm_runtime::remove_stale_nodes(&cleanup_prefix)
            .map(|_| ())
            .map_err(|e| e.into())
    }));
    let progress = if req.quiet {
        let log = std::sync::Mutex::new(
            std::fs::File::create(out_dir.join("log.txt"))
                .with_context(|| format!("cannot create {}/log.txt", out_dir.display()))?,
        );
        opts.on_log = Some(Box::new(move |line| {
            use std::io::Write;
            if let Ok(mut f) = log.lock() {
                let _ = writeln!(f, "[{}] {}", line.node, line.line);
            }
        }));
        opts.on_progress = Some(Box::new(|_, _| {}));
        None
    } else {
        let on = host
            .as_ref()
            .map(|h| format!(" on host \"{h}\" with its bridge to the other hosts"))
            .unwrap_or_default();
        eprintln!(
            "smrun: graph \"{}\"{on} ({} nodes), output in {}",
            graph.name,
            specs.len(),
            out_dir.display()
        );
        attach_progress(&mut opts)
    };

    let result = sm_supervisor::run_graph(&specs, &opts);
    if let Some(p) = progress {
        p.clear().ok();
    }
    match result {
        Ok(report) => {
            if !req.quiet {
                eprintln!("smrun: done; stats in {}", report.stats_path.display());
            }
            Ok(out_dir)
        }
        Err(e) => {
            if let Some(r) = e.report() {
                eprintln!("smrun: stats in {}", r.stats_path.display());
            }
            let code = match &e {
                SupervisorError::InvalidSpec(_) => 2,
                other => other.exit_code(),
            };
            Err(Exit {
                code: u8::try_from(code).unwrap_or(1),
                message: e.to_string(),
            })
        }
    }
}

/// Draws one progress line per stage on a terminal; plain lines otherwise.
fn attach_progress(opts: &mut RunOptions) -> Option<MultiProgress> {
    if !std::io::stderr().is_terminal() {
        opts.on_progress = Some(Box::new(|node, p| {
            eprintln!("[{node}] progress: {}", p.to_line());
        }));
        return None;
    }
    let multi = MultiProgress::new();
    let bars: std::rc::Rc<std::cell::RefCell<std::collections::BTreeMap<String, ProgressBar>>> =
        Default::default();
    let style = ProgressStyle::with_template("{prefix:>12} {bar:30} {pos}/{len} {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    let m = multi.clone();
    let b = bars.clone();
    opts.on_progress = Some(Box::new(move |node, p| {
        let mut bars = b.borrow_mut();
        let bar = bars.entry(node.to_string()).or_insert_with(|| {
            let bar = m.add(ProgressBar::new(0));
            bar.set_style(style.clone());
            bar.set_prefix(node.to_string());
            bar
        });
        if let Some(total) = p.total {
            bar.set_length(total);
        }
        bar.set_position(p.done);
        bar.set_message(p.stage.clone());
    }));
    let m = multi.clone();
    opts.on_log = Some(Box::new(move |line| {
        let _ = m.println(format!("[{}] {}", line.node, line.line));
    }));
    Some(multi)
}

pub fn print_answer(out_dir: &Path) {
    let path = out_dir.join("answer.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return;
    };
    match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(v) => {
            let parsed = v.get("parsed").map(|p| p.to_string()).unwrap_or_default();
            let raw = v.get("raw").and_then(|r| r.as_str()).unwrap_or_default();
            println!("answer: {parsed}\n{raw}");
        }
        Err(e) => eprintln!("smrun: cannot read {}: {e}", path.display()),
    }
}

/// Runs the transport benchmark binary of sm-runtime (producer and consumer are two
/// processes it starts itself) and passes its JSON through. With `--zenoh`, runs sm-zenoh's
/// benchmark after it (one at a time, so that neither competes with the other for the
/// cores) and prints both reports as one object, `{"iceoryx2": ..., "zenoh": ...}`.
pub fn bench_transport(args: &TransportArgs) -> Result<(), Exit> {
    let command = |name: &str| -> Result<std::process::Command, Exit> {
        let program = find_binary(name).ok_or_else(|| {
            Exit::usage(format!("`{name}` not found next to smrun or in SM_STAGE_PATH; build it with `cargo build --release --workspace --bins`"))
        })?;
        let mut cmd = std::process::Command::new(&program);
        if let Some(sizes) = &args.sizes {
            cmd.arg("--sizes").arg(sizes);
        }
        if let Some(scale) = args.scale {
            cmd.arg("--scale").arg(scale.to_string());
        }
        if args.json || args.zenoh {
            cmd.arg("--json");
        }
        Ok(cmd)
    };
    if !args.zenoh {
        let name = "sm-bench-transport";
        let mut cmd = command(name)?;
        let status = cmd
            .status()
            .with_context(|| format!("cannot start {}", Path::new(cmd.get_program()).display()))?;
        return if status.success() {
            Ok(())
        } else {
            Err(Exit::failure(format!("{name} failed: {status}")))
        };
    }
    // Both commands are found before either runs: a missing one fails at once.
    let mut runs = Vec::new();
    for (field, name) in [
        ("iceoryx2", "sm-bench-transport"),
        ("zenoh", "sm-bench-zenoh"),
    ] {
        runs.push((field, name, command(name)?));
    }
    let mut combined = serde_json::Map::new();
    for (field, name, mut cmd) in runs {
        let out = cmd
            .stderr(std::process::Stdio::inherit())
            .output()
            .with_context(|| format!("cannot start {}", Path::new(cmd.get_program()).display()))?;
        if !out.status.success() {
            return Err(Exit::failure(format!("{name} failed: {}", out.status)));
        }
        let report: serde_json::Value = serde_json::from_slice(&out.stdout)
            .with_context(|| format!("{name} printed no JSON report"))?;
        combined.insert(field.to_string(), report);
    }
    println!("{}", serde_json::Value::Object(combined));
    Ok(())
}

/// `smrun replay`: a run whose replayed nodes publish from the recording.
pub fn replay(args: &ReplayArgs) -> Result<(), Exit> {
    let mut req = request(&args.run);
    req.replay = Some(crate::record::ReplayRequest {
        recording: args.recording.clone(),
        selection: crate::record::Selection::from_args(
            &args.from,
            args.upstream_of.as_deref(),
            &args.changed,
        )?,
    });
    let out_dir = execute(&req)?;
    print_answer(&out_dir);
    Ok(())
}
