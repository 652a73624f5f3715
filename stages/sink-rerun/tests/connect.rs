//! `connect` mode delivers a run to a live receiver: the matching CLI's `--test-receive`
//! server ingests the stream and exits successfully once the SDK says goodbye.

mod common;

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
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start receiver");
    let started = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(started.elapsed() < Duration::from_secs(10), "receiver did not listen on {port}");
        std::thread::sleep(Duration::from_millis(50));
    }

    let mode = SinkMode::Connect { url: format!("rerun+http://127.0.0.1:{port}/proxy") };
    let mut sink = SceneSink::open(mode, LoggerOptions::default()).expect("open");
    common::feed(&mut sink);
    let stats = sink.finish().expect("delivered");
    assert_eq!(stats.not_logged(), 0, "{stats:?}");

    let deadline = Instant::now() + Duration::from_secs(15);
    let status = loop {
        if let Some(status) = receiver.try_wait().expect("wait") {
            break status;
        }
        if Instant::now() > deadline {
            receiver.kill().ok();
            panic!("receiver did not finish after the goodbye");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut log = String::new();
    if let Some(mut err) = receiver.stderr.take() {
        use std::io::Read;
        err.read_to_string(&mut log).ok();
    }
    assert!(status.success(), "receiver failed: {log}");
}
