//! The arguments of the verbs that live in their own modules (run, check, replay, log, clean,
//! bench real, bench transport): each verb's module takes its arguments from here, and
//! `cli` only parses and dispatches, so no verb imports the parser.

use std::path::PathBuf;

use clap::Args;

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("replayed").required(true).args(["from", "upstream_of", "changed"])))]
pub struct ReplayArgs {
    /// The recording (`smrun GRAPH --record`).
    #[arg(value_name = "RUN.mcap")]
    pub recording: PathBuf,
    #[command(flatten)]
    pub run: RunArgs,
    /// Nodes that do not run: their outputs are published from the recording.
    #[arg(long, value_delimiter = ',', value_name = "NODE[,NODE...]")]
    pub from: Vec<String>,
    /// Replay every node that NODE depends on, directly or through others.
    #[arg(long, value_name = "NODE")]
    pub upstream_of: Option<String>,
    /// Run these nodes and every node that reads them, directly or through others; replay
    /// the rest.
    #[arg(long, value_delimiter = ',', value_name = "NODE[,NODE...]")]
    pub changed: Vec<String>,
}

#[derive(Debug, Args)]
pub struct LogArgs {
    /// The recording.
    #[arg(value_name = "RUN.mcap")]
    pub recording: PathBuf,
    /// Dump the messages of this node's channels.
    #[arg(long)]
    pub node: Option<String>,
    /// Dump the messages of this port's channels.
    #[arg(long)]
    pub port: Option<String>,
    /// As JSON (the channel list), or JSON lines (one message each).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct CleanArgs {
    /// List what would be removed, remove nothing.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The graph file.
    pub graph: PathBuf,
    /// Override a parameter: NODE.PARAM=VALUE (VALUE is TOML, or a bare string).
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    /// Input scene directory or video (sets the parameter named by the graph's `input`).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// The question (sets the parameter named by the graph's `query`).
    #[arg(long)]
    pub query: Option<String>,
    /// A multiple-choice option for --query, e.g. "A. chair" (repeat for each).
    #[arg(long = "option", requires = "query")]
    pub options: Vec<String>,
    /// Output folder (default: a new folder under runs/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop the graph and fail after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<u64>,
    /// Stop the graph when no node has used CPU for this many seconds (a deadlock, every
    /// node waiting on another); 0 = never.
    #[arg(long, value_name = "SECONDS", default_value_t = 300)]
    pub stall_timeout: u64,
    /// Stop the graph when a node has been stopped (SIGSTOP, SIGTSTP) for this many
    /// seconds, naming it; 0 = never (to pause a node on purpose).
    #[arg(long, value_name = "SECONDS", default_value_t = 4)]
    pub stopped_timeout: u64,
    /// Record every message that crosses an edge to FILE (MCAP; default OUT/run.mcap).
    #[arg(long, value_name = "FILE")]
    pub record: Option<Option<PathBuf>>,
    /// Chunk compression of --record: lz4 about halves the file for some CPU.
    #[arg(long, default_value = "none", value_parser = ["none", "lz4"], requires = "record")]
    pub record_compression: String,
    /// Start only the nodes the graph places on host NAME, and the bridge that carries
    /// their edges to the other hosts (each host runs its own smrun with its own --host).
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The graph file.
    pub graph: PathBuf,
    /// Override a parameter: NODE.PARAM=VALUE.
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    /// Also check the input a run would get (`check`: the scene directory's camera.json,
    /// frame sizes and numbering, and depth/ if the graph needs it).
    #[arg(long)]
    pub input: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct RealArgs {
    /// The walk: a scene directory with gt/poses.json.
    #[arg(long)]
    pub scene: PathBuf,
    /// The graph to run.
    #[arg(long, default_value = "graphs/real.toml")]
    pub graph: PathBuf,
    /// Reference objects measured from the walk (e.g. data/real-reference/office/objects.json).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    #[command(flatten)]
    pub run: BenchRunArgs,
}

/// How a bench runs its graph: overrides, the question, where, for how long.
#[derive(Debug, Args)]
pub struct BenchRunArgs {
    /// Override a parameter: NODE.PARAM=VALUE.
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    /// The question the graph is asked.
    #[arg(long, default_value = "How many chair(s) are in this room?")]
    pub query: String,
    /// Output folder (default: a temporary folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop a run and fail after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<u64>,
    /// Print JSON (the only format).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TransportArgs {
    /// Print JSON (the only format).
    #[arg(long)]
    pub json: bool,
    /// Payload sizes in bytes, comma-separated (default 8,4096,409600,6220800,33554432).
    #[arg(long)]
    pub sizes: Option<String>,
    /// Scales the number of messages per size (1.0 = the default counts).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Also measure Zenoh over TCP loopback (`sm-bench-zenoh`, run after the iceoryx2
    /// benchmark) and print one JSON object `{"iceoryx2": ..., "zenoh": ...}`.
    #[arg(long)]
    pub zenoh: bool,
}

#[derive(Debug, Args)]
pub struct ScaleArgs {
    /// Walk lengths in frames, comma-separated: the graph runs on the first N frames of one
    /// long walk for each N.
    #[arg(long, value_delimiter = ',', required = true, value_name = "N[,N...]")]
    pub frames: Vec<u64>,
    /// The graph to run (its `source.scene` node reads the walk).
    #[arg(long, default_value = "graphs/demo.toml")]
    pub graph: PathBuf,
    /// The VSI-Bench layout the walk goes through.
    #[arg(long, default_value = "41069025")]
    pub layout: String,
    /// VSI-Bench meta-info file holding the layout.
    #[arg(long, default_value = "data/vsibench/arkitscenes_meta_info_val.json")]
    pub vsibench: PathBuf,
    /// The rendered walk: reused when it holds enough frames, rendered there when absent
    /// (default: scenes-out/scale/LAYOUT-MAXFRAMES).
    #[arg(long)]
    pub walk: Option<PathBuf>,
    /// Seed of the rendering.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    // One run folder per length goes under `--out`.
    #[command(flatten)]
    pub run: BenchRunArgs,
}
