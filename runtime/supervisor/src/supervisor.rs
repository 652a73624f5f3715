//! The supervision loop: start every node, forward its output, notice the first failure or
//! signal, stop the rest (SIGTERM, then SIGKILL after the grace period), clean up and write
//! `stats.json`.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use crate::cleanup::{process_alive, remove_prefixed_files, remove_stale_runs, resident_bytes};
use crate::error::{NodeFailure, SupervisorError};
use crate::event::{Event, Stream, Usage};
use crate::liveness::{self, ProcSample, Verdict, Watch};
use crate::output::{LogLine, Progress, Tail};
use crate::process::{spawn_node, Child};
use crate::signals::SignalGuard;
use crate::spec::{LaunchSpec, RunOptions};
use crate::stats::{
    apply_counters, read_counters, NodeStats, Outcome, RunReport, RunStats, Totals,
};
use crate::status::{signal_name, ExitStatus};

/// Where the supervisor writes a node's configuration: `OUT/nodes/<id>.node.json`.
pub fn node_config_path(out_dir: &Path, id: &str) -> PathBuf {
    out_dir.join("nodes").join(format!("{id}.node.json"))
}

/// Where a node writes its own counters at exit: `OUT/nodes/<id>.json`.
pub fn node_counters_path(out_dir: &Path, id: &str) -> PathBuf {
    out_dir.join("nodes").join(format!("{id}.json"))
}

/// How often the loop wakes to check signals and deadlines when no output arrives.
const TICK: Duration = Duration::from_millis(25);
/// How often the liveness check reads `/proc`.
const LIVENESS_EVERY: Duration = Duration::from_secs(1);
/// How often the run's shared memory is measured (`totals.shm_peak_bytes`).
const SHM_SAMPLE_EVERY: Duration = Duration::from_millis(200);
/// How long the nodes a failed node feeds may go on before they are stopped: enough to see
/// their inputs end and fail of their own, which names them as its consequences.
const SETTLE: Duration = Duration::from_secs(1);
/// How long to wait for a dead node's pipes to close (a grandchild may hold them open).
const PIPE_LINGER: Duration = Duration::from_secs(1);
/// How long a failed node's stop waits for the rest of its stderr: its exit can be seen
/// before the reader threads have passed on the last lines it wrote, which say why.
const LAST_LINES_WAIT: Duration = Duration::from_millis(200);

/// Runs every node as its own process and waits until all have ended.
///
/// Success means every node exited 0. The first node that exits non-zero or dies by a
/// signal, a node that cannot be started, SIGINT/SIGTERM to the supervisor (with
/// `handle_signals`) or the timeout stops all other nodes: SIGTERM to each node's process
/// group, SIGKILL after `opts.grace`; a second signal escalates to SIGKILL at once. The
/// nodes a failed node feeds get their SIGTERM up to 1 s later, so that those failing on
/// the inputs it ended are named as its consequences.
/// `stats.json` is written in every case once nodes were started.
pub fn run_graph(nodes: &[LaunchSpec], opts: &RunOptions) -> Result<RunReport, SupervisorError> {
    validate(nodes)?;
    prepare_out_dir(nodes, &opts.out_dir)?;
    let prefixes: BTreeSet<&str> = nodes
        .iter()
        .map(|n| n.config.iceoryx_prefix.as_str())
        .collect();
    let mut removed_files = clean_transport(opts, &prefixes);

    let mut signals = if opts.handle_signals {
        Some(
            SignalGuard::install().map_err(|source| SupervisorError::Io {
                what: "install signal handlers for",
                path: PathBuf::from("SIGINT/SIGTERM"),
                source,
            })?,
        )
    } else {
        None
    };

    let run_started = Instant::now();
    let mut run = Run::new(nodes, opts);
    let (events, rx) = mpsc::channel();
    for (index, spec) in nodes.iter().enumerate() {
        if run.stop.is_some() {
            break; // a signal arrived or an early node already failed
        }
        let config_path = node_config_path(&opts.out_dir, &spec.config.id);
        match spawn_node(index, spec, &config_path, &events) {
            Ok(child) => run.started(index, child),
            Err(err) => run.begin_stop(Reason::Spawn { index, error: err }),
        }
        run.poll_signals(signals.as_mut());
    }
    drop(events);
    run.supervise(&rx, signals.as_mut(), run_started);
    drop(signals);

    removed_files.extend(clean_transport(opts, &prefixes));
    let wall_s = run_started.elapsed().as_secs_f64();
    run.finish(wall_s, removed_files)
}

fn validate(nodes: &[LaunchSpec]) -> Result<(), SupervisorError> {
    if nodes.is_empty() {
        return Err(SupervisorError::InvalidSpec(
            "the graph has no nodes".into(),
        ));
    }
    let mut ids = BTreeSet::new();
    for node in nodes {
        let id = node.config.id.as_str();
        let bad_char = id.chars().any(|c| c == '/' || c == '\0' || c.is_control());
        if id.is_empty() || id == "." || id == ".." || bad_char {
            return Err(SupervisorError::InvalidSpec(format!(
                "node id `{id}` cannot name a file (empty, `.`/`..`, or contains `/` or control characters)"
            )));
        }
        if !ids.insert(id) {
            return Err(SupervisorError::InvalidSpec(format!(
                "duplicate node id `{id}`"
            )));
        }
    }
    Ok(())
}

/// Creates `OUT/nodes/`, writes each node's configuration and removes counters a previous
/// run into the same folder may have left (they would be merged as this run's).
fn prepare_out_dir(nodes: &[LaunchSpec], out_dir: &Path) -> Result<(), SupervisorError> {
    let nodes_dir = out_dir.join("nodes");
    std::fs::create_dir_all(&nodes_dir).map_err(|source| SupervisorError::Io {
        what: "create",
        path: nodes_dir.clone(),
        source,
    })?;
    let note = sm_graph::stop_note_path(out_dir);
    if let Err(e) = std::fs::remove_file(&note) {
        if e.kind() != std::io::ErrorKind::NotFound {
            return Err(SupervisorError::Io {
                what: "remove the stale stop note",
                path: note,
                source: e,
            });
        }
    }
    for node in nodes {
        if node.config.out_dir != out_dir {
            tracing::warn!(
                node = %node.config.id,
                node_out = %node.config.out_dir.display(),
                out = %out_dir.display(),
                "node's out_dir differs from the supervisor's; its counters may be missed"
            );
        }
        let path = node_config_path(out_dir, &node.config.id);
        let json = serde_json::to_vec_pretty(&node.config).map_err(|e| SupervisorError::Io {
            what: "serialise",
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        std::fs::write(&path, json).map_err(|source| SupervisorError::Io {
            what: "write",
            path: path.clone(),
            source,
        })?;
        let counters = node_counters_path(out_dir, &node.config.id);
        match std::fs::remove_file(&counters) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(SupervisorError::Io {
                    what: "remove stale counters",
                    path: counters,
                    source,
                })
            }
        }
    }
    Ok(())
}

/// Runs the transport's cleanup callback and removes the run's prefixed files.
fn clean_transport(opts: &RunOptions, prefixes: &BTreeSet<&str>) -> Vec<PathBuf> {
    if let Some(cleanup) = &opts.cleanup {
        if let Err(err) = cleanup() {
            tracing::warn!(%err, "transport cleanup failed");
        }
    }
    let mut removed = Vec::new();
    // Runs whose smrun was killed (SIGKILL cannot be caught) left their files behind.
    for run in remove_stale_runs(&opts.shm_dirs, process_alive) {
        tracing::info!(
            prefix = %run.prefix,
            owner_pid = run.owner_pid,
            files = run.paths.len(),
            "removed the shared memory of a run whose smrun is gone"
        );
        removed.extend(run.paths);
    }
    for prefix in prefixes {
        removed.extend(remove_prefixed_files(&opts.shm_dirs, prefix));
    }
    if !removed.is_empty() {
        tracing::debug!(count = removed.len(), "removed stale iceoryx2 files");
    }
    removed
}

#[derive(Debug)]
enum Reason {
    NodeFailed(usize),
    WaitFailed {
        index: usize,
        error: std::io::Error,
    },
    Spawn {
        index: usize,
        error: std::io::Error,
    },
    Interrupted(libc::c_int),
    TimedOut(Duration),
    /// Node `index` stayed stopped for this many seconds.
    Stopped {
        index: usize,
        for_s: f64,
    },
    /// No node used CPU for this many seconds.
    Stalled {
        for_s: f64,
    },
}

#[derive(Debug)]
struct Stop {
    reason: Reason,
    /// The reason as said when the stop began (what was running then).
    said: String,
    /// When the last SIGTERM went out: SIGKILL follows `grace` after it.
    since: Instant,
    killed: bool,
    /// Nodes fed by a failed node, not signalled yet: they are given [`SETTLE`] to fail
    /// on the inputs the failure ended (and so be named as its consequences) or to finish.
    settling: Vec<usize>,
    settle_until: Instant,
}

struct NodeState<'a> {
    spec: &'a LaunchSpec,
    child: Option<Child>,
    open_streams: usize,
    tail: Tail,
    exit: Option<ExitStatus>,
    usage: Option<Usage>,
    ended: Option<Instant>,
    /// Reaped (or lost): nothing left to wait for.
    done: bool,
    stopped_by_supervisor: bool,
    /// When its first stderr line at ERROR level arrived: the root cause of a failed run is
    /// the failed node that said so first, not the first to exit (a stage holding models
    /// and frame stores takes longer to exit than the consumers its failure starves).
    first_error: Option<Instant>,
}

struct Run<'a> {
    nodes: Vec<NodeState<'a>>,
    opts: &'a RunOptions,
    stop: Option<Stop>,
    /// The companions were told to end (every other node ended well).
    companions_released: bool,
    /// Most shared memory the run's files held at once (sampled).
    shm_peak: u64,
    /// Failed nodes, in the order they exited, whose stop waits for their last stderr lines
    /// (until their pipes close or [`LAST_LINES_WAIT`] has passed).
    failing: Vec<(usize, Instant)>,
}

impl<'a> Run<'a> {
    fn new(specs: &'a [LaunchSpec], opts: &'a RunOptions) -> Self {
        Run {
            nodes: specs
                .iter()
                .map(|spec| NodeState {
                    spec,
                    child: None,
                    open_streams: 0,
                    tail: Tail::new(opts.tail_lines),
                    exit: None,
                    usage: None,
                    ended: None,
                    done: false,
                    stopped_by_supervisor: false,
                    first_error: None,
                })
                .collect(),
            opts,
            stop: None,
            companions_released: false,
            shm_peak: 0,
            failing: Vec::new(),
        }
    }

    /// Samples the shared memory the run's files hold now.
    fn sample_shm(&mut self) {
        let prefixes: BTreeSet<&str> = self
            .nodes
            .iter()
            .map(|n| n.spec.config.iceoryx_prefix.as_str())
            .collect();
        let now: u64 = prefixes
            .iter()
            .map(|p| resident_bytes(&self.opts.shm_dirs, p))
            .sum();
        self.shm_peak = self.shm_peak.max(now);
    }

    fn started(&mut self, index: usize, child: Child) {
        let node = &mut self.nodes[index];
        tracing::debug!(node = %node.spec.config.id, pid = child.pid, "started");
        node.open_streams = child.streams;
        node.child = Some(child);
    }

    fn signal_all(&mut self, signal: libc::c_int) {
        self.signal_nodes(signal, |_| true);
    }

    fn signal_nodes(&mut self, signal: libc::c_int, which: impl Fn(usize) -> bool) {
        for (i, node) in self.nodes.iter_mut().enumerate() {
            if !which(i) {
                continue;
            }
            if let Some(child) = &node.child {
                if !node.done && child.signal_group(signal) {
                    node.stopped_by_supervisor = true;
                }
            }
        }
    }

    fn begin_stop(&mut self, reason: Reason) {
        if self.stop.is_some() {
            return;
        }
        let said = self.describe(&reason);
        tracing::info!(reason = %said, "stopping all nodes");
        self.write_stop_note(&reason, &said);
        // A failed companion (the bridge to other hosts) has said why; the nodes it fed
        // can only starve, so they are not given time to fail of their own.
        let settling: Vec<usize> = match reason {
            Reason::NodeFailed(failed) if self.nodes[failed].spec.companion => Vec::new(),
            Reason::NodeFailed(failed) => (0..self.nodes.len())
                .filter(|&i| i != failed && self.producers_of(i).contains(self.id(failed)))
                .collect(),
            _ => Vec::new(),
        };
        let now = Instant::now();
        self.stop = Some(Stop {
            reason,
            said,
            since: now,
            killed: false,
            settle_until: now + SETTLE,
            settling: settling.clone(),
        });
        self.signal_nodes(libc::SIGTERM, |i| !settling.contains(&i));
    }

    /// Says why the run stops in [`sm_graph::stop_note_path`], before any node is signalled,
    /// so that a node told to stop can pass the reason on (a bridge to the hosts it links).
    fn write_stop_note(&self, reason: &Reason, said: &str) {
        let mut note = said.to_string();
        if let Reason::NodeFailed(i) = reason {
            let lines = self.nodes[*i].tail.lines();
            if let Some(error) = lines.iter().rev().find_map(|l| l.split_once(" ERROR ")) {
                note = format!("{note}: {}", error.1.trim());
            }
        }
        let path = sm_graph::stop_note_path(&self.opts.out_dir);
        let partial = path.with_extension("txt.partial");
        let written = std::fs::write(&partial, format!("{note}\n"))
            .and_then(|()| std::fs::rename(&partial, &path));
        if let Err(err) = written {
            tracing::warn!(path = %path.display(), %err, "cannot write the stop note");
        }
    }

    /// Once every node but the companions has ended well, SIGTERM tells the companions to
    /// finish.
    fn release_companions(&mut self) {
        if self.stop.is_some() || self.companions_released || !self.failing.is_empty() {
            return;
        }
        let others_done = self
            .nodes
            .iter()
            .filter(|n| !n.spec.companion)
            .all(|n| n.child.is_none() || n.done);
        if !others_done {
            return;
        }
        self.companions_released = true;
        let companions: Vec<usize> = (0..self.nodes.len())
            .filter(|&i| self.nodes[i].spec.companion)
            .collect();
        if companions.is_empty() {
            return;
        }
        tracing::debug!("every node ended; releasing the companions");
        for i in companions {
            let node = &self.nodes[i];
            if let Some(child) = &node.child {
                if !node.done {
                    child.signal_group(libc::SIGTERM);
                }
            }
        }
    }

    /// SIGTERM to the nodes left to settle once their time is up.
    fn end_settling(&mut self, now: Instant) {
        let Some(stop) = self.stop.as_mut() else {
            return;
        };
        if stop.settling.is_empty() || stop.killed || now < stop.settle_until {
            return;
        }
        let settling = std::mem::take(&mut stop.settling);
        stop.since = now;
        self.signal_nodes(libc::SIGTERM, |i| settling.contains(&i));
    }

    fn id(&self, index: usize) -> &str {
        self.nodes[index].spec.config.id.as_str()
    }

    fn escalate(&mut self) {
        if let Some(stop) = &mut self.stop {
            if !stop.killed {
                stop.killed = true;
                self.signal_all(libc::SIGKILL);
            }
        }
    }

    fn describe(&self, reason: &Reason) -> String {
        let id = |i: usize| self.nodes[i].spec.config.id.as_str();
        match reason {
            Reason::NodeFailed(i) => format!("node `{}` failed", id(*i)),
            Reason::WaitFailed { index, .. } => format!("lost track of node `{}`", id(*index)),
            Reason::Spawn { index, .. } => format!("node `{}` could not start", id(*index)),
            Reason::Interrupted(sig) => format!("received {}", signal_name(*sig)),
            Reason::TimedOut(after) => format!("timeout of {after:?} reached"),
            Reason::Stopped { index, for_s } => format!(
                "node `{}` ({}) has been stopped (SIGSTOP or SIGTSTP) for {for_s:.0} s",
                id(*index),
                self.nodes[*index].spec.config.kind
            ),
            Reason::Stalled { for_s } => format!(
                "no node has made progress (used CPU) for {for_s:.0} s, still running: {}",
                self.running_ids().join(", ")
            ),
        }
    }

    /// The node whose failure started it all, and the others that failed with an error of
    /// their own, in the order they failed. The root is the first node killed by a signal
    /// the supervisor did not send; else the first failed node that no failed node feeds
    /// (directly or through others): a producer that fails ends its streams before it has
    /// logged why, so its consumers may report first. Time is a node's first error line or
    /// its exit, whichever came first; `first_exit` when nothing qualifies.
    fn root_cause(&self, first_exit: usize) -> (usize, Vec<usize>) {
        let mut failed: Vec<(Instant, usize)> = self
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.exit.as_ref().is_some_and(|e| !e.success()))
            .filter(|(_, n)| n.first_error.is_some() || !n.stopped_by_supervisor)
            .filter_map(|(i, n)| {
                let when = match (n.first_error, n.ended) {
                    (Some(e), Some(x)) => e.min(x),
                    (e, x) => e.or(x)?,
                };
                Some((when, i))
            })
            .collect();
        failed.sort();
        let failed_ids: BTreeSet<&str> = failed
            .iter()
            .map(|&(_, i)| self.nodes[i].spec.config.id.as_str())
            .collect();
        // A companion (the bridge to other hosts) fails mostly for what happens elsewhere
        // (a host that never joined or went away), so it is judged by time alone: a local
        // producer whose crash it forwards has failed before it.
        let fed_by_failure = |i: usize| {
            !self.nodes[i].spec.companion
                && self
                    .producers_of(i)
                    .iter()
                    .any(|p| failed_ids.contains(p.as_str()))
        };
        // A node killed from outside (a crash, `kill -9`) failed for no reason the graph
        // gave it: it comes first.
        let killed = |i: usize| {
            let n = &self.nodes[i];
            !n.stopped_by_supervisor && matches!(n.exit, Some(ExitStatus::Signaled { .. }))
        };
        let root = failed
            .iter()
            .map(|&(_, i)| i)
            .find(|&i| killed(i))
            .or_else(|| failed.iter().map(|&(_, i)| i).find(|&i| !fed_by_failure(i)))
            .or_else(|| failed.first().map(|&(_, i)| i));
        match root {
            Some(root) => (
                root,
                failed
                    .iter()
                    .map(|&(_, i)| i)
                    .filter(|&i| i != root)
                    .collect(),
            ),
            None => (first_exit, Vec::new()),
        }
    }

    /// Every node that feeds node `index`, directly or through others (itself only when a
    /// feedback loop leads back to it).
    fn producers_of(&self, index: usize) -> BTreeSet<String> {
        let by_id: std::collections::HashMap<&str, usize> = self
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (n.spec.config.id.as_str(), i))
            .collect();
        // A producer that is no node of this run runs on another host: its messages come
        // through this run's companions (the bridge), which count as its producers.
        let companions: Vec<usize> = (0..self.nodes.len())
            .filter(|&i| self.nodes[i].spec.companion)
            .collect();
        let mut seen = BTreeSet::new();
        let mut stack = vec![index];
        while let Some(i) = stack.pop() {
            for wire in self.nodes[i].spec.config.inputs.values() {
                if seen.insert(wire.from_node.clone()) {
                    match by_id.get(wire.from_node.as_str()) {
                        Some(&j) => stack.push(j),
                        None => {
                            for &c in &companions {
                                if seen.insert(self.id(c).to_string()) {
                                    stack.push(c);
                                }
                            }
                        }
                    }
                }
            }
        }
        seen
    }

    fn running_ids(&self) -> Vec<String> {
        self.nodes
            .iter()
            .filter(|n| n.child.is_some() && !n.done)
            .map(|n| format!("`{}`", n.spec.config.id))
            .collect()
    }

    /// One `/proc` reading per node that is running now.
    fn check_liveness(&mut self, watch: &mut Watch, now: Instant) {
        let samples: Vec<Option<ProcSample>> = self
            .nodes
            .iter()
            .map(|n| match &n.child {
                Some(c) if !n.done => liveness::sample(c.pid),
                _ => None,
            })
            .collect();
        match watch.observe(now, &samples) {
            Verdict::Alive => {}
            Verdict::Stopped { index, for_s } => self.begin_stop(Reason::Stopped { index, for_s }),
            Verdict::Stalled { for_s } => self.begin_stop(Reason::Stalled { for_s }),
        }
    }

    fn poll_signals(&mut self, signals: Option<&mut SignalGuard>) {
        let Some((signal, _count)) = signals.and_then(SignalGuard::poll) else {
            return;
        };
        if self.stop.is_none() {
            self.begin_stop(Reason::Interrupted(signal));
        } else {
            // Asked again while stopping: do not wait for the grace period.
            self.escalate();
        }
    }

    fn all_done(&self) -> bool {
        self.nodes.iter().all(|n| n.child.is_none() || n.done)
    }

    fn all_streams_closed(&self) -> bool {
        self.nodes.iter().all(|n| n.open_streams == 0)
    }

    fn supervise(
        &mut self,
        rx: &mpsc::Receiver<Event>,
        mut signals: Option<&mut SignalGuard>,
        run_started: Instant,
    ) {
        let mut all_done_at: Option<Instant> = None;
        let mut watch = Watch::new(self.opts.liveness, self.nodes.len(), run_started);
        let mut last_check = run_started;
        let mut last_sample = run_started;
        loop {
            self.poll_signals(signals.as_deref_mut());
            let now = Instant::now();
            if now.duration_since(last_sample) >= SHM_SAMPLE_EVERY {
                last_sample = now;
                self.sample_shm();
            }
            if self.stop.is_none() && now.duration_since(last_check) >= LIVENESS_EVERY {
                last_check = now;
                self.check_liveness(&mut watch, now);
            }
            if let Some(timeout) = self.opts.timeout {
                if self.stop.is_none() && now.duration_since(run_started) >= timeout {
                    self.begin_stop(Reason::TimedOut(timeout));
                }
            }
            self.stop_for_failures(now, false);
            self.end_settling(now);
            self.release_companions();
            if let Some(stop) = &self.stop {
                if !stop.killed && now.duration_since(stop.since) >= self.opts.grace {
                    tracing::info!("grace period over, sending SIGKILL");
                    self.escalate();
                }
            }
            if self.all_done() {
                if self.all_streams_closed() {
                    self.stop_for_failures(now, true);
                    return;
                }
                let since = *all_done_at.get_or_insert(now);
                if now.duration_since(since) >= PIPE_LINGER {
                    self.stop_for_failures(now, true);
                    return;
                }
            }
            match rx.recv_timeout(TICK) {
                Ok(event) => self.handle(event),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    self.stop_for_failures(now, true);
                    return;
                }
            }
        }
    }

    /// Stops the run for the first failed node once its last stderr lines are in (its
    /// pipes closed), or its wait is over, or `now_all` (nothing more will arrive): the
    /// reason then says what the node said, in the stop note as in the error.
    fn stop_for_failures(&mut self, now: Instant, now_all: bool) {
        while let Some(&(node, since)) = self.failing.first() {
            let heard_all = self.nodes[node].open_streams == 0;
            if !(heard_all || now_all || now.duration_since(since) >= LAST_LINES_WAIT) {
                return;
            }
            self.failing.remove(0);
            self.begin_stop(Reason::NodeFailed(node));
        }
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Line { node, stream, line } => self.line(node, stream, &line),
            Event::Eof { node } => {
                let n = &mut self.nodes[node];
                n.open_streams = n.open_streams.saturating_sub(1);
            }
            Event::Exited {
                node,
                status,
                usage,
                at,
            } => {
                let failed = !status.success();
                let n = &mut self.nodes[node];
                tracing::debug!(node = %n.spec.config.id, %status, "exited");
                n.exit = Some(status);
                n.usage = Some(usage);
                n.ended = Some(at);
                n.done = true;
                if failed {
                    self.failing.push((node, Instant::now()));
                }
            }
            Event::WaitFailed { node, error } => {
                let n = &mut self.nodes[node];
                n.ended = Some(Instant::now());
                n.done = true;
                self.begin_stop(Reason::WaitFailed { index: node, error });
            }
        }
    }

    fn line(&mut self, index: usize, stream: Stream, line: &str) {
        let node = &mut self.nodes[index];
        let id = node.spec.config.id.as_str();
        if stream == Stream::Stderr {
            if let (Some(on_progress), Some(progress)) =
                (&self.opts.on_progress, Progress::parse_line(line))
            {
                on_progress(id, &progress);
                return;
            }
            node.tail.push(line);
            if node.first_error.is_none() && line.contains(" ERROR ") {
                node.first_error = Some(Instant::now());
            }
        }
        match &self.opts.on_log {
            Some(on_log) => on_log(&LogLine {
                node: id,
                stream,
                line,
            }),
            None => {
                // Output errors (closed terminal) must not stop supervision.
                let _ = match stream {
                    Stream::Stderr => writeln!(std::io::stderr().lock(), "[{id}] {line}"),
                    Stream::Stdout => writeln!(std::io::stdout().lock(), "[{id}] {line}"),
                };
            }
        }
    }

    fn stats(&self, wall_s: f64) -> RunStats {
        let mut nodes = BTreeMap::new();
        for n in &self.nodes {
            let config = &n.spec.config;
            let usage = n.usage.unwrap_or(Usage {
                max_rss_bytes: 0,
                user_cpu_s: 0.0,
                sys_cpu_s: 0.0,
            });
            let wall = match (&n.child, n.ended) {
                (Some(child), Some(ended)) => ended.duration_since(child.started).as_secs_f64(),
                _ => 0.0,
            };
            let mut stats = NodeStats {
                kind: config.kind.clone(),
                program: n.spec.program.clone(),
                pid: n.child.as_ref().map(|c| c.pid),
                exit: n.exit.clone(),
                stopped_by_supervisor: n.stopped_by_supervisor,
                wall_s: wall,
                peak_rss_bytes: usage.max_rss_bytes,
                user_cpu_s: usage.user_cpu_s,
                sys_cpu_s: usage.sys_cpu_s,
                messages_in: None,
                messages_out: None,
                bytes_in: None,
                bytes_out: None,
                busy_s: None,
                transport_s: None,
                transport_cpu_s: None,
                shm_bytes: None,
                counters: None,
            };
            let counters = read_counters(&node_counters_path(&self.opts.out_dir, &config.id));
            apply_counters(&mut stats, counters);
            nodes.insert(config.id.clone(), stats);
        }
        let first = &self.nodes[0].spec.config;
        let id = |i: usize| self.nodes[i].spec.config.id.clone();
        let outcome = match self.stop.as_ref().map(|s| &s.reason) {
            None => Outcome::Success,
            Some(Reason::NodeFailed(i)) => Outcome::NodeFailed {
                node: id(self.root_cause(*i).0),
            },
            Some(Reason::WaitFailed { index: i, .. }) => Outcome::NodeFailed { node: id(*i) },
            Some(Reason::Spawn { index, .. }) => Outcome::SpawnFailed { node: id(*index) },
            Some(Reason::Interrupted(sig)) => Outcome::Interrupted {
                signal: signal_name(*sig),
            },
            Some(Reason::TimedOut(_)) => Outcome::TimedOut,
            Some(Reason::Stopped { index, .. }) => Outcome::Stalled {
                node: Some(id(*index)),
                reason: self
                    .stop
                    .as_ref()
                    .map(|s| s.said.clone())
                    .unwrap_or_default(),
            },
            Some(Reason::Stalled { .. }) => Outcome::Stalled {
                node: None,
                reason: self
                    .stop
                    .as_ref()
                    .map(|s| s.said.clone())
                    .unwrap_or_default(),
            },
        };
        let mut stats = RunStats {
            run_id: first.run_id.clone(),
            graph: first.graph.clone(),
            outcome,
            wall_s,
            totals: Totals::default(),
            nodes,
        };
        stats.compute_totals();
        stats.totals.shm_peak_bytes = self.shm_peak;
        stats
    }

    fn finish(
        self,
        wall_s: f64,
        removed_files: Vec<PathBuf>,
    ) -> Result<RunReport, SupervisorError> {
        let stats = self.stats(wall_s);
        let stats_path = self.opts.out_dir.join("stats.json");
        let written = serde_json::to_vec_pretty(&stats)
            .map_err(std::io::Error::other)
            .and_then(|json| std::fs::write(&stats_path, json));
        let report = RunReport {
            stats,
            stats_path: stats_path.clone(),
            removed_files,
        };
        let root = match self.stop.as_ref().map(|s| &s.reason) {
            Some(Reason::NodeFailed(first_exit)) => Some(self.root_cause(*first_exit)),
            _ => None,
        };
        let Some(stop) = self.stop else {
            return match written {
                Ok(()) => Ok(report),
                Err(source) => Err(SupervisorError::Io {
                    what: "write",
                    path: stats_path,
                    source,
                }),
            };
        };
        if let Err(err) = written {
            tracing::warn!(path = %stats_path.display(), %err, "cannot write stats.json");
        }
        let report = Box::new(report);
        Err(match stop.reason {
            Reason::NodeFailed(first_exit) => {
                let (root, then) = root.unwrap_or((first_exit, Vec::new()));
                let n = &self.nodes[root];
                SupervisorError::NodeFailed(Box::new(NodeFailure {
                    node: n.spec.config.id.clone(),
                    kind: n.spec.config.kind.clone(),
                    status: n.exit.clone().unwrap_or(ExitStatus::Exited { code: -1 }),
                    stderr_tail: n.tail.lines(),
                    then_failed: then
                        .iter()
                        .map(|&i| self.nodes[i].spec.config.id.clone())
                        .collect(),
                    report: *report,
                }))
            }
            Reason::WaitFailed { index, error } => SupervisorError::Wait {
                node: self.nodes[index].spec.config.id.clone(),
                source: error,
                report,
            },
            Reason::Spawn { index, error } => SupervisorError::Spawn {
                node: self.nodes[index].spec.config.id.clone(),
                program: self.nodes[index].spec.program.clone(),
                source: error,
                report,
            },
            Reason::Interrupted(number) => SupervisorError::Interrupted {
                signal: signal_name(number),
                number,
                report,
            },
            Reason::TimedOut(after) => SupervisorError::TimedOut { after, report },
            Reason::Stopped { .. } | Reason::Stalled { .. } => SupervisorError::Stalled {
                reason: stop.said,
                report,
            },
        })
    }
}
