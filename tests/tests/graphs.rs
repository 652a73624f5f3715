//! Real graphs as real processes, launched and supervised by `smrun`.

use crate::common;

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
    let mut child = long_pipe(&out_str, &[], std::process::Stdio::null());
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

/// `kill -9` of smrun: its nodes die with it (parent-death signal) but its shared memory
/// stays, named with its PID; `smrun clean --dry-run` lists it and `smrun clean` removes it.
#[test]
fn shared_memory_of_a_killed_smrun_is_found_and_removed() {
    let out = tempfile::tempdir().unwrap();
    let out_str = out.path().to_str().unwrap().to_string();
    let mut child = long_pipe(&out_str, &[], std::process::Stdio::null());
    let owned = format!("p{}_", child.id());
    let start = Instant::now();
    while shm_files_containing(&owned).is_empty() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !shm_files_containing(&owned).is_empty(),
        "no shared memory named {owned}"
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait().unwrap();
    let killed = Instant::now();
    while !processes_mentioning(&out_str).is_empty() && killed.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(processes_mentioning(&out_str).is_empty(), "orphaned nodes");
    let left = shm_files_containing(&owned).len();
    assert!(left > 0, "nothing leaked to clean");

    let dry = run(&["clean", "--dry-run"]);
    assert_eq!(dry.status.code(), Some(0), "{}", text(&dry));
    let line = String::from_utf8_lossy(&dry.stdout)
        .lines()
        .find(|l| l.contains(&owned[..owned.len() - 1]))
        .map(str::to_string)
        .unwrap_or_else(|| panic!("run not listed:\n{}", text(&dry)));
    assert!(line.starts_with("would remove "), "{line}");
    assert!(
        line.ends_with(&format!(
            "(smrun pid {} is gone)",
            &owned[1..owned.len() - 1]
        )),
        "{line}"
    );
    assert_eq!(
        shm_files_containing(&owned).len(),
        left,
        "a dry run removed files"
    );

    let clean = run(&["clean"]);
    assert_eq!(clean.status.code(), Some(0), "{}", text(&clean));
    assert!(text(&clean).contains("removed "), "{}", text(&clean));
    assert!(
        shm_files_containing(&owned).is_empty(),
        "left: {:?}",
        shm_files_containing(&owned)
    );
}

/// A source that fails mid-stream (a frame whose header is fine, so the check before the
/// start passes, but whose data is cut off) is named as the failed node, with its own error
/// said once, within seconds of the start (2.3 s here, graph start-up included; the bound
/// leaves room for a slower machine): it does not wait for consumers that wait for it, and
/// no other node is blamed.
#[test]
fn a_source_failing_mid_stream_is_named_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_random_scene(&scene, 6);
    let frame = scene.join("frames/000003.png");
    let bytes = std::fs::read(&frame).unwrap();
    std::fs::write(&frame, &bytes[..200]).unwrap();
    let out = tmp.path().join("out");
    let started = Instant::now();
    let o = run(&[
        "tests/graphs/sampler.toml",
        "--input",
        scene.to_str().unwrap(),
        "--set",
        &format!("detect.scene=\"{}\"", scene.display()),
        "--out",
        out.to_str().unwrap(),
    ]);
    let took = started.elapsed();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        took < Duration::from_secs(8),
        "took {took:?}:\n{}",
        text(&o)
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    let last = first_error_line(&stderr);
    assert!(
        last.starts_with("error: node `source` (source.scene) failed: exit code 1"),
        "{last}\n{stderr}"
    );
    let cause = stderr
        .lines()
        .find(|l| l.contains("ERROR node 'source' failed:"))
        .unwrap_or_default();
    let said = cause
        .split_once("failed: ")
        .map(|(_, c)| c)
        .unwrap_or_default();
    assert!(
        said.starts_with(&format!("reading frame 3: {}: ", frame.display())),
        "{cause}"
    );
    let parts: Vec<&str> = said.split(": ").collect();
    for (n, p) in parts.iter().enumerate() {
        assert!(!parts[n + 1..].contains(p), "said twice: {cause}");
    }
}

/// The first line of `stderr` that smrun's final message starts.
fn first_error_line(stderr: &str) -> &str {
    stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_default()
}

/// The last such line.
fn last_error_line(stderr: &str) -> &str {
    stderr
        .lines()
        .rev()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_default()
}

/// Starts the long pipe graph with `extra` arguments and waits until its three nodes run.
fn long_pipe(out: &str, extra: &[&str], stderr: std::process::Stdio) -> std::process::Child {
    let mut args = vec![
        "tests/graphs/pipe.toml",
        "--out",
        out,
        "--set",
        "source.frames=100000",
        "--set",
        "sink.expect=100000",
    ];
    args.extend_from_slice(extra);
    let child = smrun()
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while processes_mentioning(out).len() < 3 && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(processes_mentioning(out).len() >= 3, "nodes did not start");
    child
}

/// The pid of node `id`'s process (its command line names its node config).
fn node_pid(out: &str, id: &str) -> i32 {
    let needle = format!("{out}/nodes/{id}.node.json");
    *processes_mentioning(&needle)
        .first()
        .unwrap_or_else(|| panic!("no process for node {id}")) as i32
}

fn finish(child: std::process::Child) -> (Option<i32>, String) {
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// A node stopped with SIGSTOP is named after 4 s and the graph stopped: exit 1, no
/// process left.
#[test]
fn a_stopped_node_is_named_and_the_graph_stopped() {
    let out = tempfile::tempdir().unwrap();
    let out_str = out.path().to_str().unwrap().to_string();
    let child = long_pipe(&out_str, &[], std::process::Stdio::piped());
    let relay = node_pid(&out_str, "relay");
    unsafe { libc::kill(relay, libc::SIGSTOP) };
    let stopped = Instant::now();
    let (code, stderr) = finish(child);
    let took = stopped.elapsed();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        took >= Duration::from_secs(4) && took < Duration::from_secs(9),
        "took {took:?}"
    );
    let last = last_error_line(&stderr);
    assert_eq!(
        last,
        "error: node `relay` (test.passthrough) has been stopped (SIGSTOP or SIGTSTP) for 4 s; all nodes stopped",
        "{stderr}"
    );
    assert!(processes_mentioning(&out_str).is_empty(), "orphans");
}

/// A graph in which no node uses CPU (every node waits on a stopped one) is stopped after
/// `--stall-timeout` and its running nodes named; `--stopped-timeout 0` never names the
/// stopped node.
#[test]
fn a_stalled_graph_is_stopped_after_the_stall_timeout() {
    let out = tempfile::tempdir().unwrap();
    let out_str = out.path().to_str().unwrap().to_string();
    let child = long_pipe(
        &out_str,
        // The stopped node itself is not named, so that only the stall can end the run
        // however long a loaded machine keeps the others busy.
        &["--stall-timeout", "2", "--stopped-timeout", "0"],
        std::process::Stdio::piped(),
    );
    let relay = node_pid(&out_str, "relay");
    unsafe { libc::kill(relay, libc::SIGSTOP) };
    let stopped = Instant::now();
    let (code, stderr) = finish(child);
    let took = stopped.elapsed();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(took < Duration::from_secs(30), "took {took:?}\n{stderr}");
    let last = last_error_line(&stderr);
    assert!(
        last.starts_with("error: no node has made progress (used CPU) for ")
            && last.ends_with(" s, still running: `source`, `relay`, `sink`; all nodes stopped"),
        "{stderr}"
    );
    assert!(processes_mentioning(&out_str).is_empty(), "orphans");
}

/// `kill -9` of each node in turn: that node is named (killed by SIGKILL), the graph stops
/// with exit 1 and without a SIGKILL of its own (within the grace, after the settling time
/// when the killed node fed another), and no process and no shared memory of the run is left.
#[test]
fn each_node_killed_in_turn_is_named_and_nothing_is_left() {
    for id in ["source", "relay", "sink"] {
        let out = tempfile::tempdir().unwrap();
        let out_str = out.path().to_str().unwrap().to_string();
        let child = long_pipe(&out_str, &[], std::process::Stdio::piped());
        let owned = format!("p{}_", child.id());
        let pid = node_pid(&out_str, id);
        unsafe { libc::kill(pid, libc::SIGKILL) };
        let killed = Instant::now();
        let (code, stderr) = finish(child);
        let took = killed.elapsed();
        assert_eq!(code, Some(1), "{id}: {stderr}");
        // A node that stopped on SIGTERM wrote its stats on the way out; one the
        // supervisor had to SIGKILL could not.
        for other in ["source", "relay", "sink"].iter().filter(|o| **o != id) {
            let stats = out.path().join("nodes").join(format!("{other}.json"));
            assert!(
                stats.exists(),
                "{id}: {other} was killed, not stopped:\n{stderr}"
            );
        }
        // Every other node must stop on SIGTERM, within the supervisor's 1.5 s grace and so
        // before any SIGKILL: at once when the killed node feeds none (the source stops at
        // its next send even though nothing reads it any more), else after the 1 s its
        // consumers are given to settle.
        let bound = if id == "sink" { 1.5 } else { 2.5 };
        assert!(took.as_secs_f64() < bound, "{id}: took {took:?}");
        let last = first_error_line(&stderr);
        assert!(
            last.starts_with(&format!("error: node `{id}` (")) && last.contains("SIGKILL"),
            "{id}: {last}\n{stderr}"
        );
        assert!(processes_mentioning(&out_str).is_empty(), "{id}: orphans");
        assert!(
            shm_files_containing(&owned).is_empty(),
            "{id}: left {:?}",
            shm_files_containing(&owned)
        );
    }
}

/// When one failure starves the nodes after it, the root cause is named, not the first
/// node to exit: one frame, no key frame, so align fails first and says why, and the nodes
/// that then found no input are listed as consequences.
#[test]
fn the_root_cause_is_named_and_its_consequences_listed() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_random_scene(&scene, 6);
    let out = tmp.path().join("out");
    let started = Instant::now();
    let o = run(&[
        "graphs/real.toml",
        "--input",
        scene.to_str().unwrap(),
        "--set",
        "source.max_frames=1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let took = started.elapsed();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(took < Duration::from_secs(20), "took {took:?}");
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    let at = stderr
        .find("error: node `align` (align.mst) failed: exit code 1 (then, in consequence: ")
        .unwrap_or_else(|| panic!("align not named as the root cause:\n{stderr}"));
    let summary = stderr[at..].lines().next().unwrap_or_default();
    for consequence in ["`refine`", "`rasterise`", "`answer`"] {
        assert!(summary.contains(consequence), "{summary}");
    }
    assert!(
        stderr[at..]
            .contains("the key frame selection arrived empty (the sampler chose no key frame"),
        "{stderr}"
    );
    // The tail under the final message says each of its lines once.
    let tail: Vec<&str> = stderr[at..]
        .lines()
        .skip(1)
        .take_while(|l| l.starts_with("  [align] "))
        .collect();
    assert!(!tail.is_empty(), "{stderr}");
    for (n, line) in tail.iter().enumerate() {
        assert!(!tail[n + 1..].contains(line), "said twice: {line}");
    }
    let stats = read_json(&out.join("stats.json"));
    assert_eq!(stats["outcome"]["node"], "align", "{stats}");
}

/// The README's example stage, built as `sm-census` and registered with one line, counts
/// each label of a rendered scene's ground-truth memory exactly.
#[test]
fn the_readme_census_stage_runs_in_a_graph() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_random_scene(&scene, 4);
    let memory = read_json(&scene.join("gt/memory.json"));
    let labels: Vec<String> = memory["objects"]
        .as_array()
        .expect("objects")
        .iter()
        .map(|o| o["label"].as_str().unwrap_or_default().to_string())
        .collect();
    assert!(!labels.is_empty(), "the rendered scene has no objects");
    for label in [labels[0].as_str(), "unicorn"] {
        let out = tmp.path().join(format!("out-{label}"));
        let o = run(&[
            "tests/graphs/census.toml",
            "--input",
            scene.to_str().unwrap(),
            "--set",
            &format!("census.label={label:?}"),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let answer = read_json(&out.join("answer.json"));
        let expected = labels.iter().filter(|l| *l == label).count();
        assert_eq!(answer["parsed"], serde_json::json!(expected), "{answer}");
        assert_eq!(answer["backend"], "answer.census");
    }
}

/// Peak signal-to-noise ratio of two RGB8 images of the same size, in dB.
fn psnr(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10()
}

/// The frames a recorded run's `source/frames` carried: (Frame meta, pixels), in order.
fn recorded_frames(recording: &std::path::Path) -> Vec<(serde_json::Value, Vec<u8>)> {
    let rec = sm_record::Recording::open(recording).unwrap();
    let mut frames = Vec::new();
    rec.for_each_message(|m| -> Result<(), sm_record::RecordError> {
        if m.topic == "source/frames" {
            let meta = serde_json::from_slice(m.envelope.meta).unwrap();
            frames.push((meta, m.envelope.blob.to_vec()));
        }
        Ok(())
    })
    .unwrap();
    frames
}

#[test]
fn a_phone_style_video_streams_through_ffmpeg_frame_by_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_demo_room(&scene, 24);
    // The rendered walk as a phone would store it: H.264, 4:2:0 chroma, 10 fps.
    let clip = tmp.path().join("walk.mp4");
    let o = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-framerate", "10", "-i"])
        .arg(scene.join("frames/%06d.png"))
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"])
        .arg(&clip)
        .output()
        .expect("ffmpeg is not installed: run tools/install-ffmpeg.sh");
    assert!(o.status.success(), "ffmpeg: {}", text(&o));

    let decode = |out: &std::path::Path, fps: &str| {
        let o = run(&[
            "tests/graphs/video.toml",
            "--input",
            clip.to_str().unwrap(),
            "--set",
            &format!("source.fps={fps}"),
            "--record",
            "--out",
            out.to_str().unwrap(),
            "--timeout",
            "120",
        ]);
        assert!(o.status.success(), "video graph at {fps} fps: {}", text(&o));
        recorded_frames(&out.join("run.mcap"))
    };

    // At the video's own rate: every frame, in order, timed, close to what was encoded.
    let out = tmp.path().join("native");
    let frames = decode(&out, "10");
    assert_eq!(frames.len(), 24);
    for (i, (meta, pixels)) in frames.iter().enumerate() {
        assert_eq!(meta["index"], i as u64);
        assert_eq!(meta["timestamp_ns"], i as u64 * 100_000_000);
        assert_eq!(
            (meta["width"].as_u64(), meta["height"].as_u64()),
            (Some(640), Some(480))
        );
        let png = image::open(scene.join(format!("frames/{i:06}.png")))
            .unwrap()
            .to_rgb8();
        let db = psnr(pixels, png.as_raw());
        assert!(
            db > 30.0,
            "frame {i}: {db:.1} dB against the rendered frame"
        );
    }
    // The filter read the whole store.
    let filter = read_json(&out.join("filter.json"));
    assert_eq!(filter["frames"], 24);
    assert!(filter["kept"].as_u64().unwrap() >= 2, "{filter}");

    // Sampled at half the rate: every other frame, 200 ms apart.
    let half = decode(&tmp.path().join("half"), "5");
    assert_eq!(half.len(), 12);
    for (k, (meta, pixels)) in half.iter().enumerate() {
        assert_eq!(meta["timestamp_ns"], k as u64 * 200_000_000);
        let png = image::open(scene.join(format!("frames/{:06}.png", 2 * k)))
            .unwrap()
            .to_rgb8();
        let db = psnr(pixels, png.as_raw());
        assert!(db > 30.0, "sample {k}: {db:.1} dB against frame {}", 2 * k);
    }

    // A bounded store: the reader keeps 8 frames and gets every other one back, byte for
    // byte, from the frames the source decoded once.
    let out = tmp.path().join("held");
    let o = run(&[
        "tests/graphs/video-held.toml",
        "--input",
        clip.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "120",
    ]);
    assert!(o.status.success(), "bounded video store: {}", text(&o));
    let r = read_json(&out.join("reader.result.json"));
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(r["received"], 24);
    assert!(r["peak_held"].as_u64().unwrap() <= 8, "{r}");
    assert!(r["fetched"].as_u64().unwrap() >= 16, "{r}");
    assert!(
        !out.join("source.frames.raw").exists(),
        "the spill file stays behind"
    );
}
