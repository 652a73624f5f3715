//! Record and replay as real processes: `smrun GRAPH --record` writes every message of a
//! run to MCAP, `smrun replay` runs a graph with some nodes replaced by their recorded
//! outputs, `smrun log` lists a recording. A replay of the demo upstream of alignment
//! reproduces the live run's memory, poses and answer byte for byte; bad recordings are
//! refused before anything starts, naming the file and the channel.
//!
//! Needs `cargo build -p smrun -p sm-record -p sm-runtime -p sm-source -p sm-perceive
//! -p sm-sampler -p sm-grounding -p sm-filter -p sm-align -p sm-rasterise -p sm-answer
//! -p sm-sink-rerun --bins` first.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;

use common::*;
use sm_record::{ChannelSpec, Compression, RecordedMessage, Recording, RecordingWriter, RunInfo};

/// The live nodes of a run (every process the supervisor started).
fn nodes_of(out: &Path) -> Vec<String> {
    let stats = read_json(&out.join("stats.json"));
    stats["nodes"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect()
}

/// Requests the server port of `node` received, and how many of them it answered from a
/// recording (`None`: it had no recorded exchanges).
fn served(out: &Path, node: &str) -> (u64, Option<u64>) {
    let stats = read_json(&out.join("stats.json"));
    let ports = stats["nodes"][node]["counters"]["ports"]
        .as_array()
        .unwrap();
    let server = ports.iter().find(|p| p["direction"] == "server").unwrap();
    (
        server["messages"].as_u64().unwrap(),
        server["replayed"].as_u64(),
    )
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The questions' predictions of an evaluation's results.json, by question id.
fn predictions(eval_out: &Path) -> BTreeMap<String, String> {
    let results = read_json(&eval_out.join("results.json"));
    let rows = results["questions"]
        .as_array()
        .unwrap_or_else(|| panic!("no questions in {results}"));
    assert!(!rows.is_empty());
    rows.iter()
        .map(|r| (r["id"].to_string(), r["prediction"].to_string()))
        .collect()
}

#[test]
fn a_demo_replayed_upstream_of_alignment_reproduces_memory_poses_and_answer() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_demo_room(&scene, 48);
    let scene = scene.to_str().unwrap();
    // Fewer key frames and Rerun frames than the graph's defaults: debug builds are slow.
    let small = [
        "--set",
        "sampler.budget=10",
        "--set",
        "rerun.every_nth_frame=4",
    ];
    let eval = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "graphs/demo.toml",
            "--scenes",
            scene,
            "--max-questions",
            "3",
            "--timeout",
            "400",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(&small);
        args.extend_from_slice(extra);
        let o = run(&args);
        assert!(o.status.success(), "eval {extra:?}: {}", text(&o));
    };

    // A recorded evaluation row: one demo run, its messages in runs/<scene>/run.mcap.
    let recorded = tmp.path().join("recorded");
    eval(&recorded, &["--record"]);
    let live = recorded.join("runs/41069025");
    let recording = live.join("run.mcap");
    // Every output of every node is a channel; the frame store's frames are there once.
    let rec = Recording::open(&recording).unwrap();
    assert_eq!(rec.run.graph, "demo");
    assert!(rec.complete);
    assert_eq!(rec.channels["source/frames"].stats.messages, 48);
    assert_eq!(rec.channels["source/depth"].stats.messages, 48);
    assert_eq!(rec.channels["sampler/keyframes"].ty, "KeyFrames");
    assert!(rec.channels.contains_key("answer/answer"));

    // The unchanged graph, every node upstream of `align` replayed.
    let replayed = tmp.path().join("replayed");
    let mut args = vec![
        "replay",
        recording.to_str().unwrap(),
        "graphs/demo.toml",
        "--from",
        "query,source,grounding,filter,sampler,detect,embed",
        "--out",
        replayed.to_str().unwrap(),
        "--timeout",
        "400",
    ];
    args.extend_from_slice(&small);
    let o = run(&args);
    assert!(o.status.success(), "replay: {}", text(&o));
    for f in ["memory.json", "poses.json", "answer.json"] {
        let a = std::fs::read(live.join(f)).unwrap();
        let b = std::fs::read(replayed.join(f)).unwrap();
        assert!(a == b, "{f} differs between the live and the replayed run");
    }
    assert_eq!(
        nodes_of(&replayed),
        [
            "_replay",
            "align",
            "answer",
            "match",
            "rasterise",
            "refine",
            "rerun",
            "segment"
        ]
    );
    // `match` was not replayed: it matched every pair again.
    assert_eq!(served(&replayed, "match").1, None);

    // The row again from its recordings, only `align` and what reads it live: perception
    // does not run, and the answers are the same.
    let again = tmp.path().join("again");
    eval(
        &again,
        &[
            "--replay-from",
            recorded.to_str().unwrap(),
            "--changed",
            "align",
        ],
    );
    // The matcher serves alignment, so it runs, answering every pair from the recording.
    let again_run = again.join("runs/41069025");
    assert_eq!(
        nodes_of(&again_run),
        [
            "_replay",
            "align",
            "answer",
            "match",
            "rasterise",
            "refine",
            "rerun"
        ]
    );
    let pairs = rec.channels["match/matches"].stats.messages;
    assert!(pairs > 10, "{pairs} recorded pairs");
    let (requests, replayed) = served(&again_run, "match");
    assert_eq!(requests, pairs, "the same pairs asked again");
    assert_eq!(
        replayed,
        Some(requests),
        "every request answered from the recording"
    );
    assert_eq!(predictions(&again), predictions(&recorded));
    assert_eq!(
        std::fs::read(again.join("runs/41069025/memory.json")).unwrap(),
        std::fs::read(live.join("memory.json")).unwrap()
    );
}

/// A small pipe (20 frames of 64x48) recorded to `file`.
fn record_pipe(dir: &Path, file: &Path) {
    let o = run(&[
        "tests/graphs/pipe.toml",
        "--set",
        "source.frames=20",
        "--set",
        "source.width=64",
        "--set",
        "source.height=48",
        "--set",
        "sink.expect=20",
        "--out",
        dir.to_str().unwrap(),
        "--record",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "recorded pipe: {}", text(&o));
}

#[test]
fn a_frame_store_replays_to_a_reader_that_holds_every_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let graph = tmp.path().join("store.toml");
    std::fs::write(
        &graph,
        "[graph]\nname = \"store\"\n\n[[node]]\nid = \"source\"\nkind = \"test.source\"\nparams = { frames = 30, width = 64, height = 48, store = true }\n\n[[node]]\nid = \"reader\"\nkind = \"test.store_reader\"\nparams = { expect = 30 }\ninputs = { frames = \"source/frames\" }\n\n[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/frames\" }\n\n[[node]]\nid = \"sink\"\nkind = \"test.checksum_sink\"\nparams = { expect = 30 }\ninputs = { in = \"relay/out\" }\n",
    )
    .unwrap();
    let live = tmp.path().join("live");
    let o = run(&[
        graph.to_str().unwrap(),
        "--out",
        live.to_str().unwrap(),
        "--record",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let rec = Recording::open(&live.join("run.mcap")).unwrap();
    // Read by two stages and the recorder, recorded once.
    assert_eq!(rec.channels["source/frames"].stats.messages, 30);
    let replayed = tmp.path().join("replayed");
    let o = run(&[
        "replay",
        live.join("run.mcap").to_str().unwrap(),
        graph.to_str().unwrap(),
        "--from",
        "source",
        "--out",
        replayed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["reader.result.json", "sink.result.json"] {
        let r = read_json(&replayed.join(f));
        assert_eq!(r["ok"], true, "{f}: {r}");
        assert_eq!(r["received"], 30, "{f}: {r}");
    }
    assert_eq!(nodes_of(&replayed), ["_replay", "reader", "relay", "sink"]);
    let id = run_id(&replayed);
    assert!(shm_files_containing(&id).is_empty(), "stale shared memory");
}

#[test]
fn log_lists_the_channels_and_dumps_a_port_as_json_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("pipe.mcap");
    record_pipe(&tmp.path().join("out"), &file);
    let o = run(&["log", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let listing = String::from_utf8_lossy(&o.stdout).into_owned();
    let lines: Vec<&str> = listing.lines().collect();
    assert!(
        lines[0].starts_with(&format!(
            "{}: graph \"pipe\" (tests/graphs/pipe.toml, sha256 ",
            file.display()
        )),
        "{listing}"
    );
    assert!(lines[0].contains(", complete, "), "{listing}");
    let rows: Vec<Vec<&str>> = lines[1..]
        .iter()
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows[0], ["channel", "type", "messages", "bytes"]);
    assert_eq!(&rows[1][..3], ["relay/out", "Frame", "20"]);
    assert_eq!(&rows[2][..3], ["source/frames", "Frame", "20"]);
    assert_eq!(&rows[3][..3], ["2", "channels", "40"]);

    let o = run(&[
        "log",
        file.to_str().unwrap(),
        "--node",
        "source",
        "--port",
        "frames",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let messages: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(messages.len(), 20);
    for (i, m) in messages.iter().enumerate() {
        assert_eq!(m["channel"], "source/frames");
        assert_eq!(m["seq"], i as u64 + 1);
        assert_eq!(m["meta"]["index"], i as u64, "{m}");
        assert_eq!(m["blob_bytes"], 64 * 48 * 3);
    }
    let o = run(&["log", file.to_str().unwrap(), "--node", "sorce"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!(
            "error: {}: no channel sorce/* (its channels: relay/out, source/frames)\n",
            file.display()
        )
    );
}

/// A recording written directly, with `channels` of `messages` messages each (a 16-byte
/// blob apiece).
fn craft(path: &Path, run: &RunInfo, channels: &[(&str, &str, &str)], messages: u64) {
    let specs: Vec<ChannelSpec> = channels
        .iter()
        .map(|(node, port, ty)| ChannelSpec {
            node: node.to_string(),
            port: port.to_string(),
            ty: ty.to_string(),
        })
        .collect();
    let mut w = RecordingWriter::create(path, run, &specs, Compression::None).unwrap();
    for seq in 1..=messages {
        for c in 0..specs.len() {
            let meta = format!("{{\"index\":{}}}", seq - 1);
            w.write(
                c,
                &RecordedMessage {
                    seq,
                    key: seq,
                    sent_at_ns: seq,
                    received_at_ns: seq,
                    meta: meta.as_bytes(),
                    blob: &[7; 16],
                },
            )
            .unwrap();
        }
    }
    w.finish(true).unwrap();
}

#[test]
fn bad_recordings_are_refused_naming_the_file_and_the_channel() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("pipe.mcap");
    record_pipe(&tmp.path().join("out"), &good);
    let replay = |file: &Path, graph: &str, from: &str| {
        let out = tmp.path().join("replay-out");
        run(&[
            "replay",
            file.to_str().unwrap(),
            graph,
            "--from",
            from,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let refused = |o: std::process::Output, expected: String| {
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert_eq!(stderr(&o), format!("error: {expected}\n"));
    };

    // Not MCAP at all.
    let notes = tmp.path().join("notes.mcap");
    std::fs::write(&notes, "a text file").unwrap();
    refused(
        replay(&notes, "tests/graphs/pipe.toml", "source"),
        format!(
            "{}: not an MCAP file (it does not start with the MCAP magic bytes)",
            notes.display()
        ),
    );

    // Another program's MCAP.
    let foreign = tmp.path().join("imu.mcap");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap());
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(file)
            .unwrap();
        let schema = w.add_schema("sensor_msgs/Imu", "ros2msg", b"x").unwrap();
        w.add_channel(schema, "/imu", "cdr", &BTreeMap::new())
            .unwrap();
        w.finish().unwrap();
    }
    refused(
        replay(&foreign, "tests/graphs/pipe.toml", "source"),
        format!(
            "{}: not a SpatialMind recording: an MCAP file of profile \"ros2\" without \"spatialmind.run\" metadata (its first channel: \"/imu\")",
            foreign.display()
        ),
    );

    // A recording of another graph: crash.toml's crasher is not in pipe's recording.
    refused(
        replay(&good, "tests/graphs/crash.toml", "crasher"),
        format!(
            "{}: no channel \"crasher/out\": the recording is of graph \"pipe\", which has no node \"crasher\"",
            good.display()
        ),
    );

    // The recorded graph, its channels changed: one port of another type, one missing.
    let run_info = Recording::open(&good).unwrap().run;
    let changed = tmp.path().join("changed.mcap");
    craft(&changed, &run_info, &[("source", "frames", "Depth")], 3);
    refused(
        replay(&changed, "tests/graphs/pipe.toml", "source"),
        format!(
            "{}: channel \"source/frames\" carries Depth, but graph tests/graphs/pipe.toml declares source/frames as Frame",
            changed.display()
        ),
    );
    refused(
        replay(&changed, "tests/graphs/pipe.toml", "relay"),
        format!(
            "{}: no channel \"relay/out\" (Frame), which node \"sink\" reads",
            changed.display()
        ),
    );

    // Cut short: the summary is gone; the complete messages and the last channel are named.
    let whole = tmp.path().join("whole.mcap");
    craft(
        &whole,
        &run_info,
        &[("source", "frames", "Frame"), ("relay", "out", "Frame")],
        5,
    );
    let bytes = std::fs::read(&whole).unwrap();
    let fourth = bytes
        .windows(11)
        .position(|w| w == br#"{"index":3}"#)
        .unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..fourth + 5]).unwrap();
    refused(
        replay(&cut, "tests/graphs/pipe.toml", "source"),
        format!(
            "{}: truncated MCAP file: no summary at its end (the recording did not finish: was smrun killed?); 6 complete messages, the last on channel \"relay/out\"",
            cut.display()
        ),
    );

    // The command line: a node the graph lacks, a folder that does not exist.
    refused(
        replay(&good, "tests/graphs/pipe.toml", "sorce"),
        "--from: graph tests/graphs/pipe.toml has no node \"sorce\" (its nodes: source, relay, sink)"
            .to_string(),
    );
    let o = run(&[
        "tests/graphs/pipe.toml",
        "--record",
        "/nonexistent/dir/run.mcap",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        stderr(&o),
        "error: --record /nonexistent/dir/run.mcap: folder /nonexistent/dir does not exist\n"
    );
}
