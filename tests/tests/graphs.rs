//! Real graphs as real processes, launched and supervised by `smrun`.

mod common;

use std::time::{Duration, Instant};

use common::*;

#[test]
fn two_hundred_frames_cross_three_processes_intact_and_in_order() {
    let out = tempfile::tempdir().unwrap();
    let o = run(&[
        "tests/graphs/pipe.toml",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let result: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("sink.result.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(result["received"], 200, "{result}");
    assert_eq!(result["ok"], true, "{result}");
    assert_eq!(result["errors"].as_array().map(Vec::len), Some(0));

    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("stats.json")).unwrap())
            .unwrap();
    for node in ["source", "relay", "sink"] {
        let n = &stats["nodes"][node];
        assert!(n["peak_rss_bytes"].as_u64().unwrap() > 0, "{node}: {n}");
    }
    assert_eq!(
        stats["nodes"]["source"]["messages_out"].as_u64(),
        Some(200),
        "{stats}"
    );
    assert_eq!(
        stats["nodes"]["sink"]["messages_in"].as_u64(),
        Some(200),
        "{stats}"
    );
    let id = run_id(out.path());
    assert!(
        shm_files_containing(&id).is_empty(),
        "stale shared memory: {:?}",
        shm_files_containing(&id)
    );
}

#[test]
fn a_crashing_node_is_named_and_the_graph_is_stopped_cleanly() {
    for mode in ["exit", "segv"] {
        let out = tempfile::tempdir().unwrap();
        let o = run(&[
            "tests/graphs/crash.toml",
            "--out",
            out.path().to_str().unwrap(),
            "--set",
            &format!("crasher.mode=\"{mode}\""),
        ]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{t}");
        assert!(t.contains("node `crasher` (test.crash) failed"), "{t}");
        let expected = if mode == "exit" {
            "exit code 3"
        } else {
            "SIGSEGV"
        };
        assert!(t.contains(expected), "{t}");
        let id = run_id(out.path());
        assert!(
            processes_mentioning(out.path().to_str().unwrap()).is_empty(),
            "orphan processes"
        );
        assert!(
            shm_files_containing(&id).is_empty(),
            "stale shared memory: {:?}",
            shm_files_containing(&id)
        );
    }
}

#[test]
fn sigint_stops_every_node_within_two_seconds() {
    let out = tempfile::tempdir().unwrap();
    let out_str = out.path().to_str().unwrap().to_string();
    // A long stream with a sink that waits for more frames than will ever come quickly.
    let mut child = smrun()
        .args([
            "tests/graphs/pipe.toml",
            "--out",
            &out_str,
            "--set",
            "source.frames=100000",
            "--set",
            "sink.expect=100000",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until all three nodes run.
    let start = Instant::now();
    while processes_mentioning(&out_str).len() < 3 && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        processes_mentioning(&out_str).len() >= 3,
        "nodes did not start"
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let stopped = Instant::now();
    let status = child.wait().unwrap();
    while !processes_mentioning(&out_str).is_empty() && stopped.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let took = stopped.elapsed();
    assert!(
        processes_mentioning(&out_str).is_empty(),
        "nodes still alive after {took:?}"
    );
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert_eq!(status.code(), Some(130));
}
