//! Helpers shared by the integration tests: where the binaries are, running smrun.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The folder with the workspace's binaries (`target/debug`): the test executable lives in
/// `target/debug/deps/`.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf();
    let smrun = dir.join("smrun");
    assert!(
        smrun.is_file(),
        "{} is missing: run `cargo build --workspace --bins` before `cargo test` (see README)",
        smrun.display()
    );
    dir
}

pub fn smrun() -> Command {
    let mut c = Command::new(bin_dir().join("smrun"));
    c.current_dir(repo_root());
    c
}

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo root")
        .to_path_buf()
}

pub fn run(args: &[&str]) -> Output {
    smrun().args(args).output().expect("start smrun")
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Files in /dev/shm and /tmp/iceoryx2 whose name contains `needle`.
pub fn shm_files_containing(needle: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(Path::new(dir), needle, &mut found, 0);
    }
    found
}

fn walk(dir: &Path, needle: &str, found: &mut Vec<PathBuf>, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.contains(needle))
        {
            found.push(p.clone());
        }
        if depth < 4 && p.is_dir() {
            walk(&p, needle, found, depth + 1);
        }
    }
}

/// The run id smrun used, from `OUT/stats.json`.
pub fn run_id(out: &Path) -> String {
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).expect("stats.json"))
            .expect("stats json");
    stats["run_id"].as_str().expect("run_id").to_string()
}

/// Pids of live processes whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut pids = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return pids;
    };
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        let state = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let zombie = state.split(") ").nth(1).is_some_and(|s| s.starts_with('Z'));
        if cmd.contains(needle) && !zombie {
            pids.push(pid);
        }
    }
    pids
}

/// Renders a seeded random room of `frames` frames into `dir` with `smrun scene render`.
pub fn render_random_scene(dir: &Path, frames: u64) {
    let o = run(&[
        "scene",
        "render",
        "--random",
        "--frames",
        &frames.to_string(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "scene render: {}", text(&o));
}

/// Renders the demo's bundled room (VSI-Bench layout 41069025, seed 3) with `frames` frames
/// into `dir`: small enough for the debug-built graph tests.
pub fn render_demo_room(dir: &Path, frames: u64) {
    let o = run(&[
        "scene",
        "render",
        "--vsibench",
        "data/vsibench/arkitscenes_meta_info_val.json",
        "--scene",
        "41069025",
        "--frames",
        &frames.to_string(),
        "--seed",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "scene render: {}", text(&o));
}

/// Parses a JSON file, panicking with its path on failure.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
