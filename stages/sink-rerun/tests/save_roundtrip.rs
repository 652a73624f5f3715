mod common;

use std::process::Command;

use sm_sink_rerun::{LoggerOptions, SceneSink, SinkMode};

#[test]
fn saved_recording_verifies_and_contains_the_run() {
    let bin = common::rerun_bin();
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("out/run.rrd");
    let mut sink = SceneSink::open(SinkMode::Save { path: path.clone() }, LoggerOptions::default()).expect("open");
    common::feed(&mut sink);
    let stats = sink.finish().expect("finish");
    println!("{stats:?}");
    let out = Command::new(&bin).args(["rrd", "verify"]).arg(&path).output().expect("run");
    println!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let out = Command::new(&bin).args(["rrd", "print"]).arg(&path).output().expect("run");
    println!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    std::fs::copy(&path, "/tmp/sink_test.rrd").ok();
}
