//! run_graph with real processes (fake nodes are `sh` scripts).

use crate::common;

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use common::{alive, read_pid, sh_node};
use sm_graph::NodeConfig;
use sm_supervisor::{
    node_config_path, run_graph, ExitStatus, Outcome, Progress, RunOptions, RunStats, Stream,
    SupervisorError,
};

/// Options for in-process tests: signal handlers stay off (tests run in parallel threads)
/// and the iceoryx2 folders are private temp folders.
fn opts(out: &std::path::Path, shm: &std::path::Path) -> RunOptions {
    let mut o = RunOptions::new(out);
    o.handle_signals = false;
    o.shm_dirs = vec![shm.to_path_buf()];
    o.on_log = Some(Box::new(|_| {}));
    o
}

/// stats.json read back equals the in-memory stats (floats to within printing precision).
fn assert_same_stats(on_disk: &RunStats, in_memory: &RunStats) {
    assert_eq!(on_disk.outcome, in_memory.outcome);
    assert_eq!(
        on_disk.totals.peak_rss_bytes_sum,
        in_memory.totals.peak_rss_bytes_sum
    );
    assert_eq!(
        on_disk.nodes.keys().collect::<Vec<_>>(),
        in_memory.nodes.keys().collect::<Vec<_>>()
    );
    for (id, a) in &on_disk.nodes {
        let b = &in_memory.nodes[id];
        assert_eq!(a.exit, b.exit, "{id}");
        assert_eq!(a.pid, b.pid, "{id}");
        assert_eq!(a.peak_rss_bytes, b.peak_rss_bytes, "{id}");
        assert_eq!(a.counters, b.counters, "{id}");
        assert!((a.wall_s - b.wall_s).abs() < 1e-9, "{id}");
    }
}

#[test]
fn successful_run_merges_counters_and_routes_progress() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let counters = |id: &str, n: u32| {
        format!(
            "test \"$1\" = --node && test -s \"$2\" || exit 9; \
             echo \"{id} starting\" >&2; echo \"{id} says hi\"; \
             echo 'SM_PROGRESS {{\"stage\":\"frames\",\"done\":{n},\"total\":10}}' >&2; \
             printf '{{\"messages_out\":{n},\"bytes_out\":{b},\"busy_s\":0.5}}' > \"$(dirname \"$2\")/{id}.json\"",
            b = n * 100
        )
    };
    let specs = vec![
        sh_node("source", o, "smtest_ok_", &counters("source", 3)),
        sh_node("sink", o, "smtest_ok_", &counters("sink", 4)),
        sh_node("quiet", o, "smtest_ok_", "exit 0"),
    ];
    let logs: Rc<RefCell<Vec<(String, Stream, String)>>> = Rc::default();
    let progress: Rc<RefCell<Vec<(String, Progress)>>> = Rc::default();
    let mut options = opts(o, shm.path());
    let l = Rc::clone(&logs);
    options.on_log = Some(Box::new(move |line| {
        l.borrow_mut()
            .push((line.node.to_string(), line.stream, line.line.to_string()))
    }));
    let p = Rc::clone(&progress);
    options.on_progress = Some(Box::new(move |node, prog| {
        p.borrow_mut().push((node.to_string(), prog.clone()))
    }));

    let report = run_graph(&specs, &options).expect("all nodes exit 0");

    let stats = RunStats::read(&o.join("stats.json")).unwrap();
    assert_same_stats(&stats, &report.stats);
    assert_eq!(stats.outcome, Outcome::Success);
    assert_eq!(stats.nodes.len(), 3);
    for (id, node) in &stats.nodes {
        assert_eq!(node.exit, Some(ExitStatus::Exited { code: 0 }), "{id}");
        assert!(node.peak_rss_bytes > 0, "{id} has no peak RSS");
        assert!(!node.stopped_by_supervisor);
        assert!(node.wall_s > 0.0);
    }
    assert_eq!(stats.nodes["source"].messages_out, Some(3));
    assert_eq!(stats.nodes["sink"].bytes_out, Some(400));
    assert_eq!(stats.nodes["quiet"].counters, None);
    assert_eq!(stats.totals.messages_out, 7);
    assert_eq!(stats.totals.bytes_out, 700);
    assert!((stats.totals.busy_s - 1.0).abs() < 1e-9);
    assert_eq!(stats.run_id, "test-run");

    // The config each node was handed parses back as the one given.
    let text = std::fs::read_to_string(node_config_path(o, "sink")).unwrap();
    let back: NodeConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, specs[1].config);

    let mut progress = progress.borrow().clone();
    progress.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(progress.len(), 2);
    assert_eq!(progress[0].0, "sink");
    assert_eq!(progress[0].1.done, 4);
    assert_eq!(progress[1].1.total, Some(10));
    let logs = logs.borrow();
    assert!(logs.contains(&("source".into(), Stream::Stderr, "source starting".into())));
    assert!(logs.contains(&("sink".into(), Stream::Stdout, "sink says hi".into())));
    assert!(
        !logs.iter().any(|(_, _, l)| l.starts_with("SM_PROGRESS")),
        "progress lines must not be logged: {logs:?}"
    );
}

#[test]
fn failing_node_is_named_with_code_and_stderr_tail_and_others_are_stopped() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        sh_node("a", o, "smtest_fail_", "exec sleep 30"),
        sh_node(
            "sampler",
            o,
            "smtest_fail_",
            "sleep 0.3; i=1; while [ $i -le 30 ]; do echo \"line $i\" >&2; i=$((i+1)); done; exit 3",
        ),
        sh_node("b", o, "smtest_fail_", "exec sleep 30"),
    ];
    let t0 = Instant::now();
    let err = run_graph(&specs, &opts(o, shm.path())).unwrap_err();
    let elapsed = t0.elapsed();
    assert_eq!(err.exit_code(), 1);
    let SupervisorError::NodeFailed(failure) = &err else {
        panic!("expected NodeFailed, got {err}");
    };
    assert_eq!(failure.node, "sampler");
    assert_eq!(failure.status, ExitStatus::Exited { code: 3 });
    assert_eq!(failure.stderr_tail.len(), 20);
    assert_eq!(failure.stderr_tail[0], "line 11");
    assert_eq!(failure.stderr_tail[19], "line 30");
    let text = err.to_string();
    assert!(
        text.starts_with("node `sampler` (test.shell) failed: exit code 3; last lines of its stderr:\n  [sampler] line 11\n"),
        "{text}"
    );
    assert!(text.ends_with("[sampler] line 30"), "{text}");
    assert!(elapsed < Duration::from_secs(3), "took {elapsed:?}");

    for id in ["a", "b", "sampler"] {
        let pid = read_pid(o, id).expect("node wrote its pid");
        assert!(!alive(pid), "node {id} (pid {pid}) survived");
    }
    let stats = &failure.report.stats;
    assert_eq!(
        stats.outcome,
        Outcome::NodeFailed {
            node: "sampler".into()
        }
    );
    for id in ["a", "b"] {
        let node = &stats.nodes[id];
        assert!(node.stopped_by_supervisor, "{id}");
        assert_eq!(
            node.exit.as_ref().and_then(ExitStatus::signal),
            Some(libc::SIGTERM)
        );
    }
    assert!(!stats.nodes["sampler"].stopped_by_supervisor);
    let on_disk = RunStats::read(&o.join("stats.json")).unwrap();
    assert_same_stats(&on_disk, stats);
}

fn single_failure(script: &str, prefix: &str) -> (ExitStatus, String) {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        sh_node("crasher", o, prefix, script),
        sh_node("idle", o, prefix, "exec sleep 30"),
    ];
    let err = run_graph(&specs, &opts(o, shm.path())).unwrap_err();
    let SupervisorError::NodeFailed(failure) = &err else {
        panic!("expected NodeFailed, got {err}");
    };
    assert_eq!(failure.node, "crasher");
    // `idle` may be stopped before its shell wrote the pid file; the recorded pid is
    // authoritative.
    let idle = failure.report.stats.nodes["idle"].pid.unwrap();
    assert!(!alive(idle));
    (failure.status.clone(), err.to_string())
}

#[test]
fn node_killed_by_sigsegv_is_reported_with_the_signal() {
    let (status, text) = single_failure("echo about to crash >&2; kill -SEGV $$", "smtest_segv_");
    assert_eq!(status.signal(), Some(libc::SIGSEGV));
    assert!(
        text.starts_with("node `crasher` (test.shell) failed: killed by signal SIGSEGV"),
        "{text}"
    );
    assert!(text.ends_with("[crasher] about to crash"), "{text}");
}

#[test]
fn node_killed_by_sigkill_is_reported_with_the_signal() {
    let (status, text) = single_failure("kill -KILL $$", "smtest_kill_");
    assert_eq!(
        status,
        ExitStatus::Signaled {
            signal: "SIGKILL".into(),
            number: 9,
            core_dumped: false
        }
    );
    assert_eq!(
        text,
        "node `crasher` (test.shell) failed: killed by signal SIGKILL; it wrote nothing to stderr"
    );
}

#[test]
fn node_ignoring_sigterm_is_killed_after_the_grace_period() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        sh_node(
            "stubborn",
            o,
            "smtest_grace_",
            "trap '' TERM; exec sleep 30",
        ),
        sh_node("crasher", o, "smtest_grace_", "sleep 0.2; exit 1"),
    ];
    let mut options = opts(o, shm.path());
    options.grace = Duration::from_millis(300);
    let t0 = Instant::now();
    let err = run_graph(&specs, &options).unwrap_err();
    let elapsed = t0.elapsed();
    let report = err.report().expect("report");
    let stubborn = &report.stats.nodes["stubborn"];
    assert_eq!(
        stubborn.exit.as_ref().and_then(ExitStatus::signal),
        Some(libc::SIGKILL)
    );
    assert!(elapsed >= Duration::from_millis(500), "{elapsed:?}");
    assert!(elapsed < Duration::from_secs(2), "{elapsed:?}");
    assert!(!alive(read_pid(o, "stubborn").unwrap()));
}

#[test]
fn unstartable_node_stops_the_started_ones() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let first = sh_node("first", o, "smtest_spawn_", "exec sleep 30");
    let mut missing = sh_node("missing", o, "smtest_spawn_", "exit 0");
    missing.program = o.join("no-such-binary");
    let err = run_graph(&[first, missing], &opts(o, shm.path())).unwrap_err();
    let SupervisorError::Spawn { node, report, .. } = &err else {
        panic!("expected Spawn, got {err}");
    };
    assert_eq!(node, "missing");
    assert!(
        err.to_string().starts_with("cannot start node `missing` ("),
        "{err}"
    );
    assert_eq!(
        report.stats.outcome,
        Outcome::SpawnFailed {
            node: "missing".into()
        }
    );
    assert_eq!(report.stats.nodes["missing"].pid, None);
    // `first` may be stopped before its shell wrote the pid file; its recorded pid is
    // authoritative.
    let pid = report.stats.nodes["first"].pid.unwrap();
    assert!(!alive(pid));
}

#[test]
fn timeout_stops_every_node() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        sh_node("x", o, "smtest_timeout_", "exec sleep 30"),
        sh_node("y", o, "smtest_timeout_", "exec sleep 30"),
    ];
    let mut options = opts(o, shm.path());
    options.timeout = Some(Duration::from_millis(300));
    let t0 = Instant::now();
    let err = run_graph(&specs, &options).unwrap_err();
    assert!(matches!(err, SupervisorError::TimedOut { .. }), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(2));
    let stats = &err.report().unwrap().stats;
    assert_eq!(stats.outcome, Outcome::TimedOut);
    for node in stats.nodes.values() {
        assert!(!alive(node.pid.unwrap()));
    }
}

#[test]
fn run_prefixed_transport_files_are_removed_before_and_after() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let s = shm.path();
    std::fs::write(s.join("smtest_shm_stale.data"), b"old").unwrap();
    std::fs::write(s.join("iox2_someone_else"), b"keep").unwrap();
    // A node that leaves shared-memory files behind, as a crashed iceoryx2 node would.
    let script = format!(
        "test ! -e '{0}/smtest_shm_stale.data' || exit 7; : > '{0}/smtest_shm_seg1'; mkdir -p '{0}/services'; : > '{0}/services/smtest_shm_svc'; kill -KILL $$",
        s.display()
    );
    let calls = Rc::new(std::cell::Cell::new(0));
    let mut options = opts(o, s);
    let c = Rc::clone(&calls);
    options.cleanup = Some(Box::new(move || {
        c.set(c.get() + 1);
        Ok(())
    }));
    let err = run_graph(&[sh_node("leaky", o, "smtest_shm_", &script)], &options).unwrap_err();
    let SupervisorError::NodeFailed(failure) = &err else {
        panic!("expected NodeFailed, got {err}");
    };
    // The node saw the stale file gone (else exit 7) and died by SIGKILL.
    assert_eq!(failure.status.signal(), Some(libc::SIGKILL));
    assert_eq!(calls.get(), 2);
    let mut removed = failure.report.removed_files.clone();
    removed.sort();
    assert_eq!(
        removed,
        vec![
            s.join("services/smtest_shm_svc"),
            s.join("smtest_shm_seg1"),
            s.join("smtest_shm_stale.data"),
        ]
    );
    assert!(s.join("iox2_someone_else").exists());
}

#[test]
fn duplicate_ids_are_rejected_before_anything_starts() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        sh_node("dup", o, "smtest_dup_", "exit 0"),
        sh_node("dup", o, "smtest_dup_", "exit 0"),
    ];
    let err = run_graph(&specs, &opts(o, shm.path())).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid launch spec: duplicate node id `dup`"
    );
    assert!(read_pid(o, "dup").is_none());
    assert!(!o.join("stats.json").exists());
}

/// A companion (a bridge to other hosts) that ends when told, writing how it was told.
fn companion(o: &std::path::Path, prefix: &str) -> sm_supervisor::LaunchSpec {
    let note = sm_graph::stop_note_path(o);
    let script = format!(
        "trap 'if [ -f \"{}\" ]; then cp \"{}\" \"$PIDDIR/told\"; else echo released > \"$PIDDIR/told\"; fi; exit 0' TERM; while true; do sleep 0.05; done",
        note.display(),
        note.display()
    );
    let mut spec = sh_node("bridge", o, prefix, &script);
    spec.companion = true;
    spec
}

#[test]
fn a_companion_is_released_once_every_other_node_has_ended_well() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        companion(o, "smtest_comp_"),
        sh_node("work", o, "smtest_comp_", "sleep 0.3; exit 0"),
    ];
    let t0 = Instant::now();
    let report = run_graph(&specs, &opts(o, shm.path())).expect("the run succeeds");
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    assert_eq!(report.stats.outcome, Outcome::Success);
    let told = std::fs::read_to_string(o.join("pids/told")).unwrap();
    assert_eq!(told.trim(), "released");
    assert!(!sm_graph::stop_note_path(o).exists());
}

#[test]
fn a_failed_run_says_why_before_it_stops_its_nodes() {
    let out = tempfile::tempdir().unwrap();
    let shm = tempfile::tempdir().unwrap();
    let o = out.path();
    let specs = vec![
        companion(o, "smtest_note_"),
        sh_node(
            "detect",
            o,
            "smtest_note_",
            "sleep 0.3; echo '2026-01-01T00:00:00Z ERROR node detect failed: no model' >&2; exit 4",
        ),
    ];
    let err = run_graph(&specs, &opts(o, shm.path())).unwrap_err();
    let SupervisorError::NodeFailed(failure) = &err else {
        panic!("expected NodeFailed, got {err}");
    };
    assert_eq!(failure.node, "detect");
    let told = std::fs::read_to_string(o.join("pids/told")).unwrap();
    assert_eq!(
        told.trim(),
        "node `detect` failed: node detect failed: no model"
    );
}
