//! `connect` mode delivers a run to a live receiver: the matching CLI's `--test-receive`
//! server ingests the stream into an entity database and logs when data arrives.

use crate::common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sm_sink_rerun::{LoggerOptions, SceneSink, SinkMode};

#[test]
fn connect_delivers_the_run_to_a_receiver() {
    let cli = common::rerun_bin();
    let port = {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        listener.local_addr().expect("addr").port()
    };
    let mut receiver = Command::new(&cli)
        .args(["--test-receive", "--port", &port.to_string()])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start receiver");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stderr = receiver.stderr.take().expect("stderr");
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let started = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "receiver did not listen on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    let mode = SinkMode::Connect {
        url: format!("rerun+http://127.0.0.1:{port}/proxy"),
    };
    let mut sink = SceneSink::open(mode, LoggerOptions::default()).expect("open");
    common::feed(&mut sink);
    let stats = sink.finish().expect("delivered");
    assert_eq!(stats.not_logged(), 0, "{stats:?}");

    // The receiver logs this once the first message is in its entity database.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seen = Vec::new();
    let received = loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(line) if line.contains("Received first message") => break true,
            Ok(line) => seen.push(line),
            Err(_) if Instant::now() > deadline => break false,
            Err(_) => {}
        }
    };
    receiver.kill().ok();
    receiver.wait().ok();
    assert!(received, "receiver got nothing: {seen:#?}");
}
