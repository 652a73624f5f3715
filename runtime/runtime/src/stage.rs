//! The stage API: a stage is one [`Stage`] impl; [`stage_main`] turns a set of them into a
//! process that `smrun` starts as `<binary> --node <node.json>`.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::rc::Rc;
use std::time::Instant;

use anyhow::Context;
use serde::de::DeserializeOwned;
use sm_graph::NodeConfig;

use crate::error::{is_stop, TransportError};
use crate::frame_store::{FrameStoreReader, FrameStoreWriter};
use crate::held::Held;
use crate::iox::Transport;
use crate::params::decode_params;
use crate::pubsub::{InputPort, OutputOptions, OutputPort};
use crate::reqres::{ClientPort, ServerPort};
use crate::signal::{install_stop_handler, stop_requested};
use crate::stats::Meter;

/// Exit code for bad invocation or bad parameters.
pub const EXIT_USAGE: u8 = 2;
/// Exit code for a stage that failed while running.
pub const EXIT_FAILURE: u8 = 1;

/// One stage kind. Adding a stage = this impl + a `StageDescriptor` + one [`entry`] line in a
/// binary's [`stage_main`] call.
pub trait Stage: Sized {
    /// The typed parameters (`serde`, `deny_unknown_fields`), decoded from `NodeConfig.params`.
    type Params: DeserializeOwned;

    /// Builds the stage from its parameters, before any port exists (load models here).
    fn new(params: Self::Params, config: &NodeConfig) -> anyhow::Result<Self>;

    /// Sizing of this stage's outputs (large messages, frame stores); defaults fit small
    /// messages that grow on demand.
    fn port_options(&self) -> PortOptions {
        PortOptions::default()
    }

    /// Does the work: take ports from `ctx`, receive until the inputs end, send, return.
    /// Returning (or dropping an output) ends that output's stream for its consumers.
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()>;
}

/// Per-output sizing chosen by a stage.
#[derive(Debug, Clone, Default)]
pub struct PortOptions {
    outputs: BTreeMap<String, OutputOptions>,
    /// Bounded frame stores: port -> the window each reader keeps.
    windows: BTreeMap<String, usize>,
}

impl PortOptions {
    /// Sizes stream output `port`.
    pub fn output(mut self, port: &str, options: OutputOptions) -> Self {
        self.outputs.insert(port.to_string(), options);
        self
    }

    /// Makes stream output `port` a frame store of `capacity` frames of at most
    /// `max_message_bytes` (meta + pixels) each: consumers may hold every frame at once.
    pub fn frame_store(self, port: &str, capacity: usize, max_message_bytes: usize) -> Self {
        self.output(port, FrameStoreWriter::options(capacity, max_message_bytes))
    }

    /// Makes stream output `port` a bounded frame store: each reader keeps at most `window`
    /// frames in shared memory and fetches the others again by index from the source, which
    /// answers them ([`FrameStoreWriter::serve`], [`crate::frame_store::finish_serving`]).
    pub fn frame_store_window(
        mut self,
        port: &str,
        window: usize,
        max_message_bytes: usize,
    ) -> Self {
        self.windows.insert(port.to_string(), window.max(2));
        self.output(
            port,
            FrameStoreWriter::window_options(window, max_message_bytes),
        )
    }

    pub(crate) fn get(&self, port: &str) -> OutputOptions {
        self.outputs.get(port).copied().unwrap_or_default()
    }
}

// Boxed: the ports are large and taken once, so the indirection costs nothing.
enum OutSlot {
    Stream(Box<OutputPort>),
    Server(Box<ServerPort>),
}

enum InSlot {
    Stream(Box<InputPort>),
    Client(Box<ClientPort>),
}

/// What a running stage can reach: its configuration and its ports.
pub struct StageContext {
    config: NodeConfig,
    outputs: BTreeMap<String, OutSlot>,
    inputs: BTreeMap<String, InSlot>,
    /// Bounded frame stores' fetch services, by store port.
    fetch_servers: BTreeMap<String, ServerPort>,
    /// Per stream input: how many messages it may hold at once.
    input_limits: BTreeMap<String, usize>,
    /// Inputs of bounded stores that ended: kept subscribed until the stage ends, so that
    /// their source keeps answering fetches ([`crate::Held::fetch`]).
    parked: Rc<RefCell<Vec<InputPort>>>,
    meter: Meter,
    // Dropped last: ports hold the node's resources.
    transport: Rc<Transport>,
}

impl std::fmt::Debug for StageContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StageContext")
            .field("id", &self.config.id)
            .finish()
    }
}

impl StageContext {
    /// Creates every port of `config`: outputs first (they never wait), then inputs (they
    /// wait for their producers), so that no wiring, cycles included, can deadlock.
    pub fn new(config: NodeConfig, options: &PortOptions) -> Result<Self, TransportError> {
        let transport = Transport::new(&config.iceoryx_prefix, &node_name(&config))?;
        let meter = Meter::new();
        let mut outputs = BTreeMap::new();
        for (port, wire) in &config.outputs {
            let consumers = wire.consumers as usize;
            let slot = if wire.service_port {
                OutSlot::Server(Box::new(ServerPort::create(
                    &transport,
                    &meter,
                    port,
                    &wire.service,
                    consumers,
                    options.get(port),
                    crate::reqres::ServerExtras {
                        tap: wire.tap,
                        answers: wire.answers.as_deref(),
                        held_answers: 0,
                    },
                )?))
            } else {
                OutSlot::Stream(Box::new(OutputPort::create(
                    &transport,
                    &meter,
                    port,
                    &wire.service,
                    consumers,
                    options.get(port),
                )?))
            };
            outputs.insert(port.clone(), slot);
        }
        let mut fetch_servers = BTreeMap::new();
        for (port, &window) in &options.windows {
            let Some(wire) = config.outputs.get(port) else {
                continue;
            };
            tracing::debug!("{port}: bounded store, readers keep {window} frames");
            let service = crate::frame_store::fetch_service(&wire.service);
            let server = ServerPort::create(
                &transport,
                &meter,
                &format!("{port}/fetch"),
                &service,
                wire.consumers as usize,
                options.get(port),
                crate::reqres::ServerExtras {
                    held_answers: crate::held::FETCHED_AT_ONCE + 2,
                    ..Default::default()
                },
            )?;
            fetch_servers.insert(port.clone(), server);
        }
        let mut inputs = BTreeMap::new();
        let mut input_limits = BTreeMap::new();
        for (port, wire) in &config.inputs {
            let slot = if wire.service_port {
                InSlot::Client(Box::new(ClientPort::open(
                    &transport,
                    &meter,
                    port,
                    &wire.service,
                )?))
            } else {
                InSlot::Stream(Box::new(InputPort::open(
                    &transport,
                    &meter,
                    port,
                    &wire.service,
                )?))
            };
            if let InSlot::Stream(p) = &slot {
                input_limits.insert(port.clone(), p.max_borrowed());
            }
            inputs.insert(port.clone(), slot);
        }
        Ok(StageContext {
            config,
            outputs,
            inputs,
            fetch_servers,
            input_limits,
            parked: Rc::default(),
            meter,
            transport: Rc::new(transport),
        })
    }

    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    /// Node id from the graph.
    pub fn id(&self) -> &str {
        &self.config.id
    }

    /// The run's output folder.
    pub fn out_dir(&self) -> &Path {
        &self.config.out_dir
    }

    /// True once SIGTERM/SIGINT arrived: return from `run` promptly.
    pub fn should_stop(&self) -> bool {
        stop_requested()
    }

    /// True when input `port` is wired.
    pub fn has_input(&self, port: &str) -> bool {
        self.inputs.contains_key(port)
    }

    /// Takes stream output `port`.
    pub fn output(&mut self, port: &str) -> Result<OutputPort, TransportError> {
        match self.outputs.remove(port) {
            Some(OutSlot::Stream(p)) => Ok(*p),
            Some(OutSlot::Server(s)) => {
                self.outputs.insert(port.to_string(), OutSlot::Server(s));
                Err(TransportError::WrongPortKind {
                    port: port.to_string(),
                    expected: "stream output",
                    actual: "server",
                })
            }
            None => Err(self.missing(port, self.config.outputs.contains_key(port))),
        }
    }

    /// Takes stream input `port`.
    pub fn input(&mut self, port: &str) -> Result<InputPort, TransportError> {
        match self.inputs.remove(port) {
            Some(InSlot::Stream(p)) => Ok(*p),
            Some(InSlot::Client(c)) => {
                self.inputs.insert(port.to_string(), InSlot::Client(c));
                Err(TransportError::WrongPortKind {
                    port: port.to_string(),
                    expected: "stream input",
                    actual: "client",
                })
            }
            None => Err(self.missing(port, self.config.inputs.contains_key(port))),
        }
    }

    /// Takes stream input `port` when it is wired (optional inputs).
    pub fn optional_input(&mut self, port: &str) -> Result<Option<InputPort>, TransportError> {
        if self.config.inputs.contains_key(port) {
            self.input(port).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Takes service output `port` (this stage answers requests).
    pub fn server(&mut self, port: &str) -> Result<ServerPort, TransportError> {
        match self.outputs.remove(port) {
            Some(OutSlot::Server(s)) => Ok(*s),
            Some(OutSlot::Stream(p)) => {
                self.outputs.insert(port.to_string(), OutSlot::Stream(p));
                Err(TransportError::WrongPortKind {
                    port: port.to_string(),
                    expected: "server",
                    actual: "stream output",
                })
            }
            None => Err(self.missing(port, self.config.outputs.contains_key(port))),
        }
    }

    /// Takes service input `port` (this stage sends requests).
    pub fn client(&mut self, port: &str) -> Result<ClientPort, TransportError> {
        match self.inputs.remove(port) {
            Some(InSlot::Client(c)) => Ok(*c),
            Some(InSlot::Stream(p)) => {
                self.inputs.insert(port.to_string(), InSlot::Stream(p));
                Err(TransportError::WrongPortKind {
                    port: port.to_string(),
                    expected: "client",
                    actual: "stream input",
                })
            }
            None => Err(self.missing(port, self.config.inputs.contains_key(port))),
        }
    }

    /// Takes stream output `port` as a frame store writer (size it with
    /// [`PortOptions::frame_store`]).
    pub fn frame_store_writer(&mut self, port: &str) -> Result<FrameStoreWriter, TransportError> {
        let fetch = self.fetch_servers.remove(port);
        self.output(port)
            .map(|p| FrameStoreWriter::new(p, self.config.iceoryx_prefix.clone(), fetch))
    }

    /// A [`Held`] for the frame store behind stream input `port`: it keeps what it is given
    /// and, when the store is bounded, lets the oldest frames go beyond the input's window
    /// and fetches any frame again by index on request. An input the graph does not wire
    /// gives a plain `Held`.
    pub fn held(&self, port: &str) -> Held {
        let (Some(wire), Some(&limit)) =
            (self.config.inputs.get(port), self.input_limits.get(port))
        else {
            return Held::default();
        };
        Held::fetching(crate::held::Fetcher::new(
            self.transport.clone(),
            self.meter.clone(),
            port,
            &crate::frame_store::fetch_service(&wire.service),
            // Room for the next message while the window is full.
            limit.saturating_sub(2).max(1),
        ))
    }

    pub(crate) fn parking(&self) -> Rc<RefCell<Vec<InputPort>>> {
        self.parked.clone()
    }

    /// Takes stream input `port` as a frame store reader (random access by frame index).
    pub fn frame_store_reader(&mut self, port: &str) -> Result<FrameStoreReader, TransportError> {
        self.input(port).map(FrameStoreReader::new)
    }

    /// Counters of this node's ports.
    pub fn meter(&self) -> &Meter {
        &self.meter
    }

    /// The process's iceoryx2 transport (for ports outside the graph, e.g. benchmarks).
    pub fn transport(&self) -> &Transport {
        &self.transport
    }

    fn missing(&self, port: &str, declared: bool) -> TransportError {
        if declared {
            TransportError::PortTaken(port.to_string())
        } else {
            TransportError::NoSuchPort(port.to_string())
        }
    }

    /// Closes every port the stage did not take (ending those streams).
    fn close_untaken(&mut self) {
        self.outputs.clear();
        self.inputs.clear();
    }
}

/// iceoryx2 node names are short; the run id and node id identify the process.
fn node_name(config: &NodeConfig) -> String {
    let mut name = format!("sm/{}/{}", config.run_id, config.id);
    name.truncate(120);
    name
}

/// A stage kind hosted by a binary (see [`entry`]).
#[derive(Clone, Copy)]
pub struct StageEntry {
    pub kind: &'static str,
    run: fn(NodeConfig) -> ExitCode,
}

impl std::fmt::Debug for StageEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StageEntry")
            .field("kind", &self.kind)
            .finish()
    }
}

/// Hosts stage `S` under `kind`.
pub fn entry<S: Stage>(kind: &'static str) -> StageEntry {
    StageEntry {
        kind,
        run: run_stage::<S>,
    }
}

/// Entry point of a stage binary: parses `--node PATH`, reads the node configuration,
/// dispatches on its kind and runs the stage. Exit codes: 0 done (or stopped by
/// SIGTERM/SIGINT), 1 stage failure, 2 bad invocation or parameters.
pub fn stage_main(entries: &[StageEntry]) -> ExitCode {
    init_tracing();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = match parse_node_arg(&args) {
        Ok(p) => p,
        Err(msg) => {
            let kinds: Vec<&str> = entries.iter().map(|e| e.kind).collect();
            eprintln!(
                "error: {msg}\nusage: {} --node NODE.json   (hosts kinds: {})",
                binary_name(),
                kinds.join(", ")
            );
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let config = match read_node_config(&path) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e:#}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let Some(entry) = entries.iter().find(|e| e.kind == config.kind) else {
        let kinds: Vec<&str> = entries.iter().map(|e| e.kind).collect();
        tracing::error!(
            "node '{}': binary {} does not host stage kind '{}' (hosts: {})",
            config.id,
            binary_name(),
            config.kind,
            kinds.join(", ")
        );
        return ExitCode::from(EXIT_USAGE);
    };
    install_stop_handler();
    (entry.run)(config)
}

fn binary_name() -> String {
    std::env::args()
        .next()
        .map(|a| a.rsplit('/').next().unwrap_or("stage").to_string())
        .unwrap_or_default()
}

fn parse_node_arg(args: &[String]) -> Result<PathBuf, String> {
    let mut path = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--node" {
            path = Some(it.next().ok_or("--node needs a path")?.clone());
        } else if let Some(p) = a.strip_prefix("--node=") {
            path = Some(p.to_string());
        } else {
            return Err(format!("unexpected argument '{a}'"));
        }
    }
    path.map(PathBuf::from)
        .ok_or_else(|| "missing --node PATH".to_string())
}

/// Reads a node configuration file.
pub fn read_node_config(path: &Path) -> anyhow::Result<NodeConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading node config {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing node config {}", path.display()))
}

/// Tracing to stderr, `RUST_LOG` honoured (default `info`), no colours: the supervisor
/// prefixes each line with the node id.
pub fn init_tracing() {
    init_tracing_with(&[]);
}

/// [`init_tracing`] with `directives` added to the filter (e.g. `"some::target=off"` for a
/// library line that a process knows to be noise).
pub fn init_tracing_with(directives: &[tracing_subscriber::filter::Directive]) {
    use tracing_subscriber::EnvFilter;
    let mut filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    for d in directives {
        filter = filter.add_directive(d.clone());
    }
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_target(false)
        .try_init();
}

fn run_stage<S: Stage>(config: NodeConfig) -> ExitCode {
    let params = match decode_params::<S::Params>(&config.id, &config.kind, &config.params) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let started = Instant::now();
    let mut stage = match S::new(params, &config) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("node '{}': failed to start: {}", config.id, chain(&e));
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    let options = stage.port_options();
    let mut ctx = match StageContext::new(config.clone(), &options) {
        Ok(c) => c,
        Err(TransportError::Stopped) => {
            write_stats_logged(&config, &Meter::new(), started, "stopped".into());
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            tracing::error!("node '{}': creating ports: {e}", config.id);
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    let result = stage.run(&mut ctx);
    drop(stage);
    ctx.close_untaken();
    let (code, outcome) = match &result {
        Ok(()) => (ExitCode::SUCCESS, "ok".to_string()),
        Err(e) if is_stop(e) => {
            tracing::info!("stopped by signal");
            (ExitCode::SUCCESS, "stopped".to_string())
        }
        Err(e) => {
            // Reported at once, and no lingering: the graph fails with this node, and its
            // consumers may be waiting for inputs that will never come, so waiting for them
            // to let go would stall the run and leave another node to be blamed.
            tracing::error!("node '{}' failed: {}", config.id, chain(e));
            (ExitCode::from(EXIT_FAILURE), format!("error: {}", chain(e)))
        }
    };
    // Every port is dropped now: keep the closed outputs alive until their consumers have
    // read them (see `OutputPort`).
    if result.is_ok() {
        if let Err(e) = crate::pubsub::linger() {
            if !matches!(e, TransportError::Stopped) {
                tracing::warn!("waiting for consumers to finish reading: {e}");
            }
        }
    }
    write_stats_logged(&config, ctx.meter(), started, outcome);
    code
}

/// An error and its causes, `: `-separated, each cause left out when the text before it
/// already says it (errors that print their source would otherwise repeat it).
pub fn chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

fn write_stats_logged(config: &NodeConfig, meter: &Meter, started: Instant, outcome: String) {
    let stats = meter.node_stats(&config.id, &config.kind, started.elapsed(), outcome);
    let dir = config.out_dir.join("nodes");
    let path = dir.join(format!("{}.json", config.id));
    let result = std::fs::create_dir_all(&dir)
        .and_then(|_| serde_json::to_vec_pretty(&stats).map_err(std::io::Error::other))
        .and_then(|bytes| std::fs::write(&path, bytes));
    if let Err(e) = result {
        tracing::error!("writing {}: {e}", path.display());
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn an_error_chain_says_each_cause_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("bad png: {0}")]
        struct Decode(#[source] std::io::Error);
        let io = std::io::Error::other("invalid signature");
        let e = anyhow::Error::new(Decode(io)).context("reading frame 0");
        assert_eq!(chain(&e), "reading frame 0: bad png: invalid signature");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(chain(&plain), "outer: inner");
    }

    use super::*;

    #[test]
    fn node_arg_forms() {
        let a = |v: &[&str]| parse_node_arg(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(a(&["--node", "x.json"]), Ok(PathBuf::from("x.json")));
        assert_eq!(a(&["--node=y.json"]), Ok(PathBuf::from("y.json")));
        assert_eq!(a(&[]), Err("missing --node PATH".to_string()));
        assert_eq!(a(&["--node"]), Err("--node needs a path".to_string()));
        assert_eq!(
            a(&["--bogus"]),
            Err("unexpected argument '--bogus'".to_string())
        );
    }
}
