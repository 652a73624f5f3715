//! Multi-process runs of the test stages, with hand-written node configurations (what
//! `smrun` will generate), one OS process per node.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use sm_graph::{InputWire, NodeConfig, OutputWire};
use sm_runtime::test_stages::SinkResult;
use sm_runtime::NodeStats;

static RUN: AtomicUsize = AtomicUsize::new(0);

struct Run {
    run_id: String,
    prefix: String,
    out: tempfile::TempDir,
    nodes: Vec<NodeConfig>,
}

impl Run {
    fn new(tag: &str) -> Run {
        let n = RUN.fetch_add(1, Ordering::SeqCst);
        let run_id = format!("t{}{tag}{n}", std::process::id());
        Run {
            prefix: format!("iox2_smt_{run_id}_"),
            run_id,
            out: tempfile::tempdir().unwrap(),
            nodes: Vec::new(),
        }
    }

    /// Adds a node; `inputs` are `(port, from_node, from_port, service_port)`, `outputs`
    /// `(port, consumers, service_port)`.
    fn node(
        &mut self,
        id: &str,
        kind: &str,
        params: serde_json::Value,
        inputs: &[(&str, &str, &str, bool)],
        outputs: &[(&str, u32, bool)],
    ) {
        let inputs: BTreeMap<String, InputWire> = inputs
            .iter()
            .map(|(port, from, from_port, svc)| {
                (
                    port.to_string(),
                    InputWire {
                        service: NodeConfig::service_name(&self.run_id, from, from_port),
                        ty: "Frame".into(),
                        service_port: *svc,
                        from_node: from.to_string(),
                        from_port: from_port.to_string(),
                    },
                )
            })
            .collect();
        let outputs: BTreeMap<String, OutputWire> = outputs
            .iter()
            .map(|(port, consumers, svc)| {
                (
                    port.to_string(),
                    OutputWire {
                        service: NodeConfig::service_name(&self.run_id, id, port),
                        ty: "Frame".into(),
                        service_port: *svc,
                        consumers: *consumers,
                        tap: false,
                        answers: None,
                    },
                )
            })
            .collect();
        self.nodes.push(NodeConfig {
            run_id: self.run_id.clone(),
            graph: "test".into(),
            id: id.into(),
            kind: kind.into(),
            params,
            inputs,
            outputs,
            out_dir: self.out.path().to_path_buf(),
            iceoryx_prefix: self.prefix.clone(),
        });
    }

    fn out(&self) -> &Path {
        self.out.path()
    }

    fn spawn_all(&self) -> Vec<(String, Child)> {
        self.nodes
            .iter()
            .map(|n| {
                let path = self.out().join(format!("{}.node.json", n.id));
                std::fs::write(&path, serde_json::to_vec_pretty(n).unwrap()).unwrap();
                let child = Command::new(env!("CARGO_BIN_EXE_sm-test-stages"))
                    .arg("--node")
                    .arg(&path)
                    .env("SM_CONNECT_TIMEOUT_S", "20")
                    .spawn()
                    .unwrap();
                (n.id.clone(), child)
            })
            .collect()
    }

    /// Runs every node to completion (killing all after `limit`).
    fn run(&self, limit: Duration) -> BTreeMap<String, ExitStatus> {
        let children = self.spawn_all();
        wait_all(children, limit)
    }

    fn result(&self, id: &str) -> SinkResult {
        let text = std::fs::read_to_string(self.out().join(format!("{id}.result.json"))).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    fn stats(&self, id: &str) -> NodeStats {
        let text =
            std::fs::read_to_string(self.out().join("nodes").join(format!("{id}.json"))).unwrap();
        serde_json::from_str(&text).unwrap()
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = sm_runtime::remove_stale_nodes(&self.prefix);
        let _ = sm_runtime::remove_prefix_files(&self.prefix);
    }
}

fn wait_all(mut children: Vec<(String, Child)>, limit: Duration) -> BTreeMap<String, ExitStatus> {
    let start = Instant::now();
    let mut done = BTreeMap::new();
    while !children.is_empty() {
        children.retain_mut(|(id, child)| match child.try_wait().unwrap() {
            Some(status) => {
                done.insert(id.clone(), status);
                false
            }
            None => true,
        });
        if start.elapsed() > limit {
            for (id, child) in &mut children {
                let _ = child.kill();
                let status = child.wait().unwrap();
                eprintln!("node {id} killed after {limit:?}");
                done.insert(id.clone(), status);
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    done
}

fn all_ok(statuses: &BTreeMap<String, ExitStatus>) {
    for (id, s) in statuses {
        assert!(s.success(), "node {id} exited with {s}");
    }
}

fn assert_no_leftovers(prefix: &str) {
    // iceoryx2 keeps one global management segment per prefix by design; everything else
    // (services, nodes, data segments) must be gone after a clean run.
    let files: Vec<PathBuf> = sm_runtime::list_prefix_files(prefix)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(
        files.is_empty(),
        "iceoryx2 files left after a clean run: {files:?}"
    );
    sm_runtime::remove_prefix_files(prefix).unwrap();
    assert!(sm_runtime::list_prefix_files(prefix).is_empty());
}

#[test]
fn two_hundred_frames_arrive_intact_and_in_order() {
    let mut run = Run::new("pipe");
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": 200, "width": 640, "height": 480}),
        &[],
        &[("frames", 1, false)],
    );
    run.node(
        "mid",
        "test.passthrough",
        serde_json::json!({}),
        &[("in", "src", "frames", false)],
        &[("out", 1, false)],
    );
    run.node(
        "sink",
        "test.checksum_sink",
        serde_json::json!({"expect": 200}),
        &[("in", "mid", "out", false)],
        &[],
    );
    let statuses = run.run(Duration::from_secs(60));
    all_ok(&statuses);
    let result = run.result("sink");
    assert_eq!(result.received, 200);
    assert!(result.ok, "{:?}", result.errors);
    let src = run.stats("src");
    assert_eq!(src.messages_out, 200);
    assert!(src.bytes_out >= 200 * 640 * 480 * 3);
    let mid = run.stats("mid");
    assert_eq!((mid.messages_in, mid.messages_out), (200, 200));
    assert_eq!(run.stats("sink").messages_in, 200);
    assert!(mid.busy_ms <= mid.wall_ms);
    // The passthrough only receives and sends: its transport time is measured (not zero)
    // and is part of its busy time, never of its waits.
    assert!(mid.transport_ms > 0.0, "transport {} ms", mid.transport_ms);
    assert!(
        mid.transport_ms <= mid.busy_ms + 1.0,
        "transport {} ms > busy {} ms",
        mid.transport_ms,
        mid.busy_ms
    );
    // Its CPU time in those calls is measured too, and a thread cannot use more CPU than
    // the wall time it spent (the CPU clock's window closes a system call later than the
    // wall clock's, once per call: 10 % and 2 ms allowed).
    assert!(
        mid.transport_cpu_ms > 0.0,
        "transport CPU {} ms",
        mid.transport_cpu_ms
    );
    assert!(
        mid.transport_cpu_ms <= 1.1 * mid.transport_ms + 2.0,
        "transport CPU {} ms > wall {} ms ({:?})",
        mid.transport_cpu_ms,
        mid.transport_ms,
        mid
    );
    assert_no_leftovers(&run.prefix);
}

#[test]
fn fan_out_reaches_every_consumer() {
    let mut run = Run::new("fan");
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": 40, "width": 64, "height": 48}),
        &[],
        &[("frames", 2, false)],
    );
    for id in ["a", "b"] {
        run.node(
            id,
            "test.checksum_sink",
            serde_json::json!({"expect": 40}),
            &[("in", "src", "frames", false)],
            &[],
        );
    }
    all_ok(&run.run(Duration::from_secs(60)));
    for id in ["a", "b"] {
        let r = run.result(id);
        assert!(r.ok && r.received == 40, "{id}: {r:?}");
    }
    assert_no_leftovers(&run.prefix);
}

#[test]
fn frame_store_holds_the_buffer_once_for_three_readers() {
    let (frames, w, h) = (300u64, 640u32, 480u32);
    let mut run = Run::new("store");
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": frames, "width": w, "height": h, "store": true}),
        &[],
        &[("frames", 3, false)],
    );
    for id in ["r1", "r2", "r3"] {
        run.node(
            id,
            "test.store_reader",
            serde_json::json!({"expect": frames}),
            &[("frames", "src", "frames", false)],
            &[],
        );
    }
    all_ok(&run.run(Duration::from_secs(120)));
    let frame_bytes = (w * h * 3) as u64;
    let buffer = frames * frame_bytes;
    for id in ["r1", "r2", "r3"] {
        let r = run.result(id);
        assert!(r.ok && r.received == frames, "{id}: {:?}", r.errors);
        let resident = r.shm_resident_bytes.unwrap();
        eprintln!(
            "frame store {frames}x{w}x{h} with 3 readers: shm resident {} MiB, apparent {} MiB, buffer {} MiB",
            resident >> 20,
            r.shm_apparent_bytes.unwrap() >> 20,
            buffer >> 20
        );
        // Once, not once per reader: far below two copies of the buffer.
        assert!(resident >= buffer, "resident {resident} < buffer {buffer}");
        assert!(
            resident < buffer * 3 / 2,
            "resident {resident} vs buffer {buffer}"
        );
        let stats = run.stats(id);
        assert_eq!(stats.messages_in, frames);
        assert!(
            stats.ports[0].shm_bytes.is_none(),
            "readers must not count the store's memory"
        );
    }
    let src = run.stats("src");
    let shm = src.ports[0].shm_bytes.unwrap();
    assert!(shm >= buffer && shm < buffer * 11 / 10, "{shm}");
    assert_no_leftovers(&run.prefix);
}

/// A bounded store: three readers each keep a window of 16 of 400 frames, the shared memory
/// stays near the window's size rather than the walk's, and every frame comes back intact
/// when asked for again by index.
#[test]
fn bounded_frame_store_keeps_a_window_and_fetches_the_rest_again() {
    let (frames, w, h, window) = (400u64, 320u32, 240u32, 16u64);
    let mut run = Run::new("window");
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": frames, "width": w, "height": h, "store": true, "window": window}),
        &[],
        &[("frames", 3, false)],
    );
    for id in ["r1", "r2", "r3"] {
        run.node(
            id,
            "test.held_reader",
            serde_json::json!({"expect": frames}),
            &[("frames", "src", "frames", false)],
            &[],
        );
    }
    all_ok(&run.run(Duration::from_secs(120)));
    let frame_bytes = (w * h * 3) as u64;
    for id in ["r1", "r2", "r3"] {
        let r = run.result(id);
        assert!(r.ok && r.received == frames, "{id}: {:?}", r.errors);
        assert!(
            r.peak_held.unwrap() <= window,
            "{id}: held {:?}",
            r.peak_held
        );
        // Every frame but the last window's was let go and came back on request.
        assert!(
            r.fetched.unwrap() >= frames - window,
            "{id}: fetched {:?}",
            r.fetched
        );
        let resident = r.shm_resident_bytes.unwrap();
        eprintln!(
            "bounded store {frames}x{w}x{h}, window {window}, 3 readers: shm resident {} MiB (the walk: {} MiB)",
            resident >> 20,
            (frames * frame_bytes) >> 20
        );
        // The store's chunks are reused: a few windows, not the walk.
        assert!(
            resident < 8 * window * frame_bytes,
            "{id}: resident {resident} B for a window of {window} frames of {frame_bytes} B"
        );
    }
    assert_no_leftovers(&run.prefix);
}

#[test]
fn request_response_across_processes() {
    let mut run = Run::new("rr");
    run.node(
        "server",
        "test.score_server",
        serde_json::json!({"width": 64, "height": 48}),
        &[],
        &[("score", 1, true)],
    );
    run.node(
        "client",
        "test.score_client",
        serde_json::json!({"calls": 50}),
        &[("score", "server", "score", true)],
        &[],
    );
    all_ok(&run.run(Duration::from_secs(60)));
    let r = run.result("client");
    assert!(r.ok && r.received == 50, "{r:?}");
    assert_eq!(run.stats("server").messages_in, 50);
    assert_no_leftovers(&run.prefix);
}

/// A client connected but idle while another comes and goes keeps the server serving; the
/// server ends on the last wired client's goodbye.
#[test]
fn server_serves_until_every_client_said_goodbye() {
    let mut run = Run::new("bye");
    run.node(
        "server",
        "test.score_server",
        serde_json::json!({"width": 64, "height": 48}),
        &[],
        &[("score", 2, true)],
    );
    run.node(
        "quick",
        "test.score_client",
        serde_json::json!({"calls": 5}),
        &[("score", "server", "score", true)],
        &[],
    );
    run.node(
        "late",
        "test.score_client",
        serde_json::json!({"calls": 7, "delay_ms": 1500}),
        &[("score", "server", "score", true)],
        &[],
    );
    all_ok(&run.run(Duration::from_secs(60)));
    assert_eq!(run.result("quick").received, 5);
    assert_eq!(run.result("late").received, 7);
    let server = run.stats("server");
    assert_eq!(server.messages_in, 12);
    let port = server.ports.iter().find(|p| p.port == "score").unwrap();
    assert_eq!(port.goodbyes, Some(2), "{port:?}");
    assert_no_leftovers(&run.prefix);
}

#[test]
fn bad_params_exit_2_naming_node_and_field() {
    let mut run = Run::new("params");
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": "many"}),
        &[],
        &[("frames", 0, false)],
    );
    let path = run.out().join("src.node.json");
    std::fs::write(&path, serde_json::to_vec(&run.nodes[0]).unwrap()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sm-test-stages"))
        .arg("--node")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("node 'src' (kind test.source): bad parameters at field `frames`: invalid type: string \"many\", expected u64"),
        "{stderr}"
    );
}

#[test]
fn crash_stage_dies_as_told_and_consumer_sees_the_stream_end() {
    // The three graphs run at once: each sink waits out the input's quiet time before it
    // looks for dead producers (10 s), and the graphs share nothing.
    std::thread::scope(|scope| {
        for (mode, check) in [
            ("exit", None),
            ("segv", Some(libc::SIGSEGV)),
            ("abort", Some(libc::SIGABRT)),
        ] {
            scope.spawn(move || crash_and_see_the_stream_end(mode, check));
        }
    });
}

/// One graph `src -> boom -> sink` whose middle node crashes after 5 frames as `mode` says.
fn crash_and_see_the_stream_end(mode: &str, check: Option<i32>) {
    use std::os::unix::process::ExitStatusExt;
    let mut run = Run::new(mode);
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": 50, "width": 32, "height": 8}),
        &[],
        &[("frames", 1, false)],
    );
    run.node(
        "boom",
        "test.crash",
        serde_json::json!({"after": 5, "mode": mode, "code": 7}),
        &[("in", "src", "frames", false)],
        &[("out", 1, false)],
    );
    run.node(
        "sink",
        "test.checksum_sink",
        serde_json::json!({"expect": 50}),
        &[("in", "boom", "out", false)],
        &[],
    );
    let statuses = run.run(Duration::from_secs(40));
    let boom = statuses["boom"];
    match check {
        None => assert_eq!(boom.code(), Some(7), "{mode}"),
        Some(sig) => assert_eq!(boom.signal(), Some(sig), "{mode}"),
    }
    // The sink notices that its producer died (no end-of-stream) and fails cleanly.
    assert_eq!(
        statuses["sink"].code(),
        Some(1),
        "{mode}: sink {}",
        statuses["sink"]
    );
    let r = run.result("sink");
    assert!(!r.ok && r.received >= 4 && r.received <= 5, "{mode}: {r:?}");
}

#[test]
fn sigterm_stops_a_blocked_stage_promptly() {
    let mut run = Run::new("term");
    // The sink waits for a producer that never sends (source with 0 consumers wired
    // elsewhere is not started): it blocks in recv until SIGTERM.
    run.node(
        "src",
        "test.source",
        serde_json::json!({"frames": 0}),
        &[],
        &[("frames", 1, false)],
    );
    run.node(
        "sink",
        "test.checksum_sink",
        serde_json::json!({"expect": 0}),
        &[("in", "src", "frames", false)],
        &[],
    );
    // Start only the sink's producer-less half: spawn the source too but stop both.
    let children = run.spawn_all();
    std::thread::sleep(Duration::from_millis(1500));
    let start = Instant::now();
    for (_, c) in &children {
        // SAFETY: sending a signal to our own child.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    }
    let statuses = wait_all(children, Duration::from_secs(5));
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "took {:?}",
        start.elapsed()
    );
    for (id, s) in &statuses {
        assert!(s.code().is_some(), "{id} did not exit by itself: {s}");
    }
}

#[test]
fn transport_bench_reports_both_transports() {
    let out = Command::new(env!("CARGO_BIN_EXE_sm-bench-transport"))
        .args(["--json", "--sizes", "8,65536", "--scale", "0.01"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sizes = v["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 2);
    assert_eq!(sizes[1]["bytes"], 65536);
    for s in sizes {
        for key in [
            "zero_copy_p50_us",
            "zero_copy_p99_us",
            "copy_p50_us",
            "copy_p99_us",
        ] {
            let x = s[key].as_f64().unwrap();
            assert!(x > 0.0 && x.is_finite(), "{key} = {x}");
        }
        assert!(s["zero_copy_p99_us"].as_f64() >= s["zero_copy_p50_us"].as_f64());
    }
}
