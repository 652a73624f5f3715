//! The supervisor as a real process (`sm-supervise`): signals to it must never leave a node
//! behind.

use crate::common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{alive, read_pid, sh_node, wait_until};
use sm_supervisor::{LaunchSpec, Outcome, RunStats};

const NODES: [&str; 3] = ["source", "filter", "sink"];

/// Starts `sm-supervise` on three sleeping nodes (one ignores SIGTERM) and waits until all
/// three have recorded their pids.
fn start(out: &Path, prefix: &str) -> (Child, Vec<i32>) {
    let specs: Vec<LaunchSpec> = NODES
        .iter()
        .map(|id| {
            let script = if *id == "filter" {
                "trap '' TERM; exec sleep 30"
            } else {
                "echo ready >&2; exec sleep 30"
            };
            sh_node(id, out, prefix, script)
        })
        .collect();
    let specs_path = out.join("specs.json");
    std::fs::write(&specs_path, serde_json::to_vec(&specs).unwrap()).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_sm-supervise"))
        .arg(&specs_path)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = wait_until(Duration::from_secs(5), || {
        NODES.iter().all(|id| read_pid(out, id).is_some_and(alive))
    });
    assert!(started, "nodes did not start");
    let pids = NODES.iter().map(|id| read_pid(out, id).unwrap()).collect();
    (child, pids)
}

fn signal_and_measure(signal: i32, prefix: &str) -> (i32, Duration, RunStats) {
    let out = tempfile::tempdir().unwrap();
    let (mut supervisor, pids) = start(out.path(), prefix);
    // Give the supervisor time to install its handlers after spawning.
    std::thread::sleep(Duration::from_millis(100));
    let t0 = Instant::now();
    // SAFETY: plain syscall on our own child.
    assert_eq!(unsafe { libc::kill(supervisor.id() as i32, signal) }, 0);
    let gone = wait_until(Duration::from_secs(2), || pids.iter().all(|p| !alive(*p)));
    let elapsed = t0.elapsed();
    assert!(gone, "nodes still alive 2 s after the signal");
    let status = supervisor.wait().unwrap();
    let stats = RunStats::read(&out.path().join("stats.json")).unwrap();
    (status.code().unwrap_or(-1), elapsed, stats)
}

#[test]
fn sigint_to_the_supervisor_stops_every_node_within_two_seconds() {
    let (code, elapsed, stats) = signal_and_measure(libc::SIGINT, "smtest_int_");
    assert_eq!(code, 130);
    assert!(elapsed < Duration::from_secs(2), "{elapsed:?}");
    assert_eq!(
        stats.outcome,
        Outcome::Interrupted {
            signal: "SIGINT".into()
        }
    );
    assert_eq!(stats.nodes.len(), 3);
    // The node that ignores SIGTERM needed the SIGKILL escalation.
    assert_eq!(
        stats.nodes["filter"].exit.as_ref().and_then(|e| e.signal()),
        Some(libc::SIGKILL)
    );
    assert_eq!(
        stats.nodes["sink"].exit.as_ref().and_then(|e| e.signal()),
        Some(libc::SIGTERM)
    );
    assert!(stats.nodes.values().all(|n| n.peak_rss_bytes > 0));
}

#[test]
fn sigterm_to_the_supervisor_stops_every_node() {
    let (code, _elapsed, stats) = signal_and_measure(libc::SIGTERM, "smtest_term_");
    assert_eq!(code, 143);
    assert_eq!(
        stats.outcome,
        Outcome::Interrupted {
            signal: "SIGTERM".into()
        }
    );
}

#[test]
fn sigkill_of_the_supervisor_leaves_no_orphan() {
    let out = tempfile::tempdir().unwrap();
    let (mut supervisor, pids) = start(out.path(), "smtest_orphan_");
    supervisor.kill().unwrap(); // SIGKILL: no handler runs, only the parent-death signal
    supervisor.wait().unwrap();
    let gone = wait_until(Duration::from_secs(2), || pids.iter().all(|p| !alive(*p)));
    assert!(gone, "orphaned nodes survive: {pids:?}");
    assert!(!out.path().join("stats.json").exists());
}
