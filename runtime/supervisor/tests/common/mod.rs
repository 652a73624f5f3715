//! Fake nodes for the supervisor tests: `/bin/sh -c SCRIPT` processes that record their pid
//! in `$PIDDIR/<id>` so that the tests can check they are gone.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use sm_graph::NodeConfig;
use sm_supervisor::LaunchSpec;

pub fn config(id: &str, out: &Path, prefix: &str) -> NodeConfig {
    NodeConfig {
        run_id: "test-run".into(),
        graph: "test-graph".into(),
        id: id.into(),
        kind: "test.shell".into(),
        params: serde_json::json!({}),
        inputs: BTreeMap::new(),
        outputs: BTreeMap::new(),
        out_dir: out.to_path_buf(),
        iceoryx_prefix: prefix.into(),
    }
}

/// A node running `script` under `sh`; `$1` is `--node`, `$2` the config path. The script
/// first writes its pid to `$PIDDIR/<id>`.
pub fn sh_node(id: &str, out: &Path, prefix: &str, script: &str) -> LaunchSpec {
    let pid_dir = out.join("pids");
    std::fs::create_dir_all(&pid_dir).unwrap();
    let mut spec = LaunchSpec::new(config(id, out, prefix), "/bin/sh");
    spec.args = vec![
        "-c".into(),
        format!("ulimit -c 0; echo $$ > \"$PIDDIR/{id}\"; {script}"),
        "sh".into(),
    ];
    spec.env
        .insert("PIDDIR".into(), pid_dir.to_string_lossy().into_owned());
    spec
}

pub fn pid_file(out: &Path, id: &str) -> PathBuf {
    out.join("pids").join(id)
}

pub fn read_pid(out: &Path, id: &str) -> Option<i32> {
    std::fs::read_to_string(pid_file(out, id))
        .ok()?
        .trim()
        .parse()
        .ok()
}

/// Whether `pid` is a live (non-zombie) process.
pub fn alive(pid: i32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    let state = stat
        .rsplit_once(')')
        .and_then(|(_, rest)| rest.trim_start().chars().next());
    !matches!(state, Some('Z') | Some('X') | None)
}

/// Polls `cond` until it holds or `timeout` passes; returns whether it held.
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        if cond() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
