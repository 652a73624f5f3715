//! Graphs placed on two hosts, run as two `smrun --host NAME` processes on this machine
//! (each with its own iceoryx2 prefix, Zenoh over loopback between them): the streams and
//! services between them, the demo graph giving the same answer and memory as on one host,
//! and each host naming the other when it dies or fails.

use std::io::Read;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

/// A TCP port on loopback that nothing listens on now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// Two hosts: "b" listens on a free loopback port, "a" connects to it.
fn hosts_header(port: u16) -> String {
    format!(
        "[hosts.b]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\n[hosts.a]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n\n"
    )
}

/// `smrun GRAPH --host HOST --out OUT ARGS...` started in the background.
fn start(graph: &Path, host: &str, out: &Path, args: &[&str]) -> Child {
    smrun()
        .arg(graph)
        .args(["--host", host, "--out"])
        .arg(out)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start smrun")
}

/// Waits (bounded) for a started smrun; its exit code and stderr.
fn finish(mut child: Child, limit: Duration) -> (Option<i32>, String) {
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        stderr.read_to_string(&mut s).ok();
        s
    });
    let mut stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > limit {
            child.kill().ok();
            let s = child.wait().unwrap();
            let text = reader.join().unwrap();
            panic!("smrun still running after {limit:?} ({s}):\n{text}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code(), reader.join().unwrap())
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A graph on hosts "a" and "b" (see [`hosts_header`]) in a folder of its own, and each
/// host's output folder.
struct TwoHosts {
    _tmp: tempfile::TempDir,
    graph: PathBuf,
    a: PathBuf,
    b: PathBuf,
}

impl TwoHosts {
    fn new(body: &str) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let graph = write(tmp.path(), "g.toml", &(hosts_header(free_port()) + body));
        let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
        TwoHosts {
            _tmp: tmp,
            graph,
            a,
            b,
        }
    }

    fn start(&self, host: &str) -> Child {
        let out = if host == "a" { &self.a } else { &self.b };
        start(&self.graph, host, out, &[])
    }

    /// Runs both hosts to their end (b started first); both must succeed.
    fn run_both(&self) {
        let b = self.start("b");
        let a = self.start("a");
        let (code_a, err_a) = finish(a, Duration::from_secs(120));
        let (code_b, err_b) = finish(b, Duration::from_secs(30));
        assert_eq!(code_a, Some(0), "host a:\n{err_a}\nhost b:\n{err_b}");
        assert_eq!(code_b, Some(0), "host b:\n{err_b}");
    }

    fn assert_clean(&self) {
        assert_clean(&self.a);
        assert_clean(&self.b);
    }
}

/// No process of the run in `out` is left, nor any shared memory of it.
fn assert_clean(out: &Path) {
    let out_text = out.to_str().unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while !processes_mentioning(out_text).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        processes_mentioning(out_text).is_empty(),
        "processes of {out_text} left"
    );
    // The bridge's configuration names the run's iceoryx2 prefix, also for a run whose
    // smrun was killed before it wrote stats.json.
    let config = read_json(&out.join("nodes").join("bridge.node.json"));
    let prefix = config["iceoryx_prefix"].as_str().unwrap();
    assert!(
        shm_files_containing(prefix).is_empty(),
        "shared memory of {prefix} left: {:?}",
        shm_files_containing(prefix)
    );
}

const STREAMS_AND_SERVICE: &str = r#"
[graph]
name = "two-hosts"

[[node]]
id = "source"
kind = "test.source"
host = "a"
params = { frames = 120, width = 320, height = 240, store = true }

[[node]]
id = "reader"
kind = "test.store_reader"
host = "b"
params = { expect = 120 }
inputs = { frames = "source/frames" }

[[node]]
id = "relay"
kind = "test.passthrough"
host = "b"
inputs = { in = "source/frames" }

[[node]]
id = "sink"
kind = "test.checksum_sink"
host = "a"
params = { expect = 120 }
inputs = { in = "relay/out" }

[[node]]
id = "server"
kind = "test.score_server"
host = "b"

[[node]]
id = "client"
kind = "test.score_client"
host = "a"
params = { calls = 40 }
inputs = { score = "server/score" }
"#;

#[test]
fn streams_and_a_service_cross_between_two_hosts_intact() {
    let hosts = TwoHosts::new(STREAMS_AND_SERVICE);
    hosts.run_both();
    let (out_a, out_b) = (&hosts.a, &hosts.b);

    // The frames went to b and back, every one checked in order at a's sink; b's reader
    // held the whole store and checked it; a's client had every call answered by b.
    let sink = read_json(&out_a.join("sink.result.json"));
    assert_eq!(sink["received"], 120, "{sink}");
    let stats_a = read_json(&out_a.join("stats.json"));
    let stats_b = read_json(&out_b.join("stats.json"));
    let ids = |s: &serde_json::Value| {
        let mut v: Vec<String> = s["nodes"].as_object().unwrap().keys().cloned().collect();
        v.sort();
        v
    };
    assert_eq!(ids(&stats_a), ["bridge", "client", "sink", "source"]);
    assert_eq!(ids(&stats_b), ["bridge", "reader", "relay", "server"]);
    for s in [&stats_a, &stats_b] {
        for (id, n) in s["nodes"].as_object().unwrap() {
            assert_eq!(n["exit"]["code"], 0, "{id}: {n}");
        }
        assert_eq!(s["outcome"]["kind"], "success", "{s}");
    }
    // test.score_client checks every answer against the frame it asked for.
    assert_eq!(
        stats_a["nodes"]["client"]["messages_out"], 40,
        "{}",
        stats_a["nodes"]["client"]
    );
    // Two runs with prefixes of their own.
    assert_ne!(run_id(out_a), run_id(out_b));
    hosts.assert_clean();
}

const CRASH_ON_B: &str = r#"
[graph]
name = "two-hosts-crash"

[[node]]
id = "source"
kind = "test.source"
host = "a"
params = { frames = 100000, width = 64, height = 48 }

[[node]]
id = "crasher"
kind = "test.crash"
host = "b"
params = { after = 50, mode = "exit", code = 3 }
inputs = { in = "source/frames" }

[[node]]
id = "sink"
kind = "test.checksum_sink"
host = "a"
params = { expect = 100000 }
inputs = { in = "crasher/out" }
"#;

#[test]
fn a_node_that_fails_on_one_host_is_named_on_the_other() {
    let hosts = TwoHosts::new(CRASH_ON_B);
    let a = hosts.start("a");
    let b = hosts.start("b");
    let (code_b, err_b) = finish(b, Duration::from_secs(120));
    let b_ended = Instant::now();
    let (code_a, err_a) = finish(a, Duration::from_secs(30));
    let a_after = b_ended.elapsed();
    eprintln!("host a stopped {a_after:?} after host b's graph failed");
    assert_eq!(code_b, Some(1), "host b:\n{err_b}");
    assert!(
        err_b.contains("error: node `crasher` (test.crash) failed: exit code 3"),
        "{err_b}"
    );
    assert_eq!(code_a, Some(1), "host a:\n{err_a}");
    assert!(
        err_a.contains("error: node `bridge` (bridge.zenoh) failed: exit code 1"),
        "{err_a}"
    );
    assert!(
        err_a.contains("host \"b\" failed: node `crasher` failed"),
        "{err_a}"
    );
    assert!(
        a_after < Duration::from_secs(5),
        "a stopped {a_after:?} after b"
    );
    hosts.assert_clean();
}

/// Mid-run of [`HELD_OPEN`]: the frames went to b and back (a's sink is done) and a's
/// client holds the graph open.
fn wait_until_the_frames_came_back(out_a: &Path) {
    let result = out_a.join("sink.result.json");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !result.is_file() {
        assert!(Instant::now() < deadline, "the frames never came back");
        std::thread::sleep(Duration::from_millis(50));
    }
}

const HELD_OPEN: &str = r#"
[graph]
name = "two-hosts-kill"

[[node]]
id = "source"
kind = "test.source"
host = "a"
params = { frames = 20, width = 64, height = 48 }

[[node]]
id = "relay"
kind = "test.passthrough"
host = "b"
inputs = { in = "source/frames" }

[[node]]
id = "sink"
kind = "test.checksum_sink"
host = "a"
params = { expect = 20 }
inputs = { in = "relay/out" }

[[node]]
id = "server"
kind = "test.score_server"
host = "b"

[[node]]
id = "client"
kind = "test.score_client"
host = "a"
params = { calls = 1, delay_ms = 120000 }
inputs = { score = "server/score" }
"#;

#[test]
fn killing_one_hosts_smrun_stops_the_other_within_5_s_naming_it() {
    let hosts = TwoHosts::new(HELD_OPEN);
    let out_a = &hosts.a;
    let a = hosts.start("a");
    let mut b = hosts.start("b");
    wait_until_the_frames_came_back(out_a);
    b.kill().unwrap();
    let killed = Instant::now();
    b.wait().unwrap();
    let (code_a, err_a) = finish(a, Duration::from_secs(30));
    let a_after = killed.elapsed();
    eprintln!("host a stopped {a_after:?} after host b's smrun was killed");
    assert_eq!(code_a, Some(1), "host a:\n{err_a}");
    assert!(
        err_a.contains("host \"b\" left before its graph finished"),
        "{err_a}"
    );
    assert!(
        a_after < Duration::from_secs(5),
        "a stopped {a_after:?} after b was killed"
    );
    // b's nodes died with its smrun (no orphans); a's run removed what b left in
    // shared memory.
    hosts.assert_clean();
}

#[test]
fn the_demo_split_over_two_hosts_answers_as_on_one_host() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_demo_room(&scene, 48);
    let scene = scene.to_str().unwrap();
    let args = [
        "--input",
        scene,
        "--query",
        "How many chair(s) are in this room?",
        "--set",
        "sampler.budget=10",
        "--set",
        "rerun.every_nth_frame=4",
        "--timeout",
        "400",
    ];
    let one = tmp.path().join("one");
    let mut one_args = vec!["graphs/demo.toml", "--out", one.to_str().unwrap()];
    one_args.extend(args);
    let o = run(&one_args);
    assert!(o.status.success(), "one host: {}", text(&o));

    // The shipped two-host graph, on a free port instead of its example one.
    let shipped = std::fs::read_to_string(repo_root().join("graphs/demo-two-hosts.toml")).unwrap();
    assert_eq!(shipped.matches("tcp/127.0.0.1:7447").count(), 2);
    let port = free_port().to_string();
    let graph = write(
        tmp.path(),
        "demo-two-hosts.toml",
        &shipped.replace(":7447", &format!(":{port}")),
    );
    let (gpu, robot) = (tmp.path().join("gpu"), tmp.path().join("robot"));
    let g = start(&graph, "gpu", &gpu, &args);
    let r = start(&graph, "robot", &robot, &args);
    let (code_r, err_r) = finish(r, Duration::from_secs(400));
    let (code_g, err_g) = finish(g, Duration::from_secs(60));
    assert_eq!(code_r, Some(0), "robot:\n{err_r}\ngpu:\n{err_g}");
    assert_eq!(code_g, Some(0), "gpu:\n{err_g}");

    // Perception, alignment and refinement ran on the gpu host only; the rest on the robot.
    let nodes = |out: &Path| {
        let s = read_json(&out.join("stats.json"));
        let mut v: Vec<String> = s["nodes"].as_object().unwrap().keys().cloned().collect();
        v.sort();
        v.join(",")
    };
    assert_eq!(
        nodes(&gpu),
        "align,bridge,detect,embed,match,refine,segment"
    );
    assert_eq!(
        nodes(&robot),
        "answer,bridge,filter,grounding,query,rasterise,rerun,sampler,source"
    );
    for file in ["answer.json", "memory.json"] {
        let a = std::fs::read(one.join(file)).unwrap();
        let b = std::fs::read(robot.join(file)).unwrap();
        assert!(a == b, "{file} differs between one host and two");
    }
    assert_eq!(
        std::fs::read(one.join("poses.json")).unwrap(),
        std::fs::read(gpu.join("poses.json")).unwrap()
    );
    assert_clean(&gpu);
    assert_clean(&robot);
}

const BOUNDED_STORE: &str = r#"
[graph]
name = "two-hosts-bounded"

[[node]]
id = "source"
kind = "test.source"
host = "a"
params = { frames = 60, width = 160, height = 120, store = true, window = 8 }

[[node]]
id = "held"
kind = "test.held_reader"
host = "b"
params = { expect = 60 }
inputs = { frames = "source/frames" }
"#;

#[test]
fn a_bounded_frame_store_read_on_another_host_fetches_its_frames_back() {
    let hosts = TwoHosts::new(BOUNDED_STORE);
    hosts.run_both();
    let (out_a, out_b) = (&hosts.a, &hosts.b);
    // The reader kept 8 frames at once and read all 60 back, each checked against its
    // pixels: the others came back from a's source by fetch, across the hosts.
    let held = read_json(&out_b.join("held.result.json"));
    assert_eq!(held["received"], 60, "{held}");
    let fetched = held["fetched"].as_u64().unwrap_or(0);
    eprintln!("{fetched} of 60 frames fetched back from the other host");
    assert!(fetched >= 40, "{held}");
    let source = read_json(&out_a.join("stats.json"))["nodes"]["source"].clone();
    let ports = source["counters"]["ports"].as_array().unwrap();
    let served = ports.iter().find(|p| p["port"] == "frames/fetch").unwrap();
    assert_eq!(served["messages"].as_u64(), Some(fetched), "{source}");
    hosts.assert_clean();
}

#[test]
fn a_host_that_goes_silent_is_named_within_5_s() {
    let hosts = TwoHosts::new(HELD_OPEN);
    let (out_a, out_b) = (&hosts.a, &hosts.b);
    let a = hosts.start("a");
    let b = hosts.start("b");
    wait_until_the_frames_came_back(out_a);
    // b's bridge stops answering but its TCP connection stays open, as when its machine
    // hangs or the network between the hosts is cut.
    let bridge = out_b.join("nodes").join("bridge.node.json");
    let pids = processes_mentioning(bridge.to_str().unwrap());
    assert_eq!(pids.len(), 1, "{pids:?}");
    signal(pids[0], "-STOP");
    let silent = Instant::now();
    let (code_a, err_a) = finish(a, Duration::from_secs(30));
    let a_after = silent.elapsed();
    eprintln!("host a stopped {a_after:?} after host b went silent");
    assert_eq!(code_a, Some(1), "host a:\n{err_a}");
    assert!(
        err_a.contains("host \"b\" left before its graph finished"),
        "{err_a}"
    );
    assert!(
        a_after < Duration::from_secs(5),
        "a stopped {a_after:?} after b went silent:\n{err_a}"
    );
    // b's own supervisor names its stopped bridge and stops its graph.
    let (code_b, err_b) = finish(b, Duration::from_secs(30));
    assert_eq!(code_b, Some(1), "host b:\n{err_b}");
    assert!(err_b.contains("`bridge`"), "{err_b}");
    hosts.assert_clean();
}

#[test]
fn a_host_that_never_joins_is_named_as_the_cause() {
    let hosts = TwoHosts::new(HELD_OPEN);
    let started = Instant::now();
    let a = smrun()
        .arg(&hosts.graph)
        .args(["--host", "a", "--out"])
        .arg(&hosts.a)
        .env("SM_CONNECT_TIMEOUT_S", "4")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (code, err) = finish(a, Duration::from_secs(60));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("error: node `bridge` (bridge.zenoh) failed: exit code 1"),
        "{err}"
    );
    assert!(err.contains("host \"b\" did not join within"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
    assert_clean(&hosts.a);
}

#[test]
fn ctrl_c_on_one_host_stops_the_other_naming_it() {
    let hosts = TwoHosts::new(HELD_OPEN);
    let a = hosts.start("a");
    let b = hosts.start("b");
    wait_until_the_frames_came_back(&hosts.a);
    signal(b.id(), "-INT");
    let sent = Instant::now();
    let (code_a, err_a) = finish(a, Duration::from_secs(30));
    let a_after = sent.elapsed();
    let (code_b, err_b) = finish(b, Duration::from_secs(30));
    assert_eq!(code_b, Some(130), "host b:\n{err_b}");
    assert_eq!(code_a, Some(1), "host a:\n{err_a}");
    assert!(
        err_a.contains("host \"b\" failed: received SIGINT"),
        "{err_a}"
    );
    assert!(a_after < Duration::from_secs(5), "{a_after:?}:\n{err_a}");
    hosts.assert_clean();
}

/// `kill SIGNAL PID`, which must succeed.
fn signal(pid: u32, signal: &str) {
    let sent = std::process::Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .unwrap();
    assert!(sent.success(), "kill {signal} {pid}");
}
