//! Transport benchmark: producer and consumer in two processes, one-way latency and
//! throughput per payload size, for the iceoryx2 zero-copy path (this crate's ports) and a
//! copying Unix-domain-socket baseline, in the same run.
//!
//! Latency is measured from just after the producer finished writing the payload to the
//! moment the consumer can read all of it: for zero-copy that is the hand-over of a
//! shared-memory chunk (plus the event wake-up), for the socket it includes copying every
//! byte through the kernel. The producer writes message i+1 while the consumer handles
//! message i, then waits for the consumer's acknowledgement of i before it stamps and sends
//! i+1: no queueing inflates the figures, and the consumer's idle time (which decides its
//! wake-up cost on a VM) is the same for every size. Throughput is a back-to-back burst.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};

use serde::{Deserialize, Serialize};

use crate::iox::{remove_prefix_files, remove_stale_nodes, Transport};
use crate::pubsub::{InputPort, OutputOptions, OutputPort};
use crate::stats::Meter;
use crate::wire::monotonic_ns;

use sm_measure::percentiles_us as percentiles;
pub use sm_measure::{iterations_for, DEFAULT_SIZES};

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Transport(#[from] crate::TransportError),
    #[error("benchmark I/O ({what}): {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    #[error("benchmark consumer failed: {0}")]
    Consumer(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BenchError {
    let what = what.into();
    move |source| BenchError::Io { what, source }
}

/// Figures for one payload size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizeResult {
    pub bytes: usize,
    pub zero_copy_p50_us: f64,
    pub zero_copy_p99_us: f64,
    pub copy_p50_us: f64,
    pub copy_p99_us: f64,
    /// Messages per second in a back-to-back burst.
    pub zero_copy_msgs_per_s: f64,
    pub copy_msgs_per_s: f64,
    /// Payload bytes made available to the consumer per second, MB/s (10^6).
    pub zero_copy_mb_per_s: f64,
    pub copy_mb_per_s: f64,
    pub iterations: usize,
}

/// The report printed by `sm-bench-transport --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub sizes: Vec<SizeResult>,
}

/// What the consumer process reports back.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct ConsumerReport {
    latencies_ns: Vec<u64>,
    burst_ns: u64,
    burst_msgs: usize,
}

/// Runs the benchmark; `exe` is the `sm-bench-transport` binary (spawned as consumer).
pub fn run_transport_bench(
    exe: &Path,
    sizes: &[usize],
    scale: f64,
) -> Result<BenchReport, BenchError> {
    let tmp = std::env::temp_dir().join(format!("sm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(io("creating temp dir"))?;
    let mut out = Vec::new();
    for &bytes in sizes {
        let iters = iterations_for(bytes, scale);
        let zc = run_zero_copy(exe, &tmp, bytes, iters)?;
        let cp = run_socket(exe, &tmp, bytes, iters)?;
        let (zp50, zp99) = percentiles(&zc.latencies_ns);
        let (cp50, cp99) = percentiles(&cp.latencies_ns);
        let rate = |r: &ConsumerReport| r.burst_msgs as f64 / (r.burst_ns.max(1) as f64 / 1e9);
        out.push(SizeResult {
            bytes,
            zero_copy_p50_us: zp50,
            zero_copy_p99_us: zp99,
            copy_p50_us: cp50,
            copy_p99_us: cp99,
            zero_copy_msgs_per_s: rate(&zc),
            copy_msgs_per_s: rate(&cp),
            zero_copy_mb_per_s: rate(&zc) * bytes as f64 / 1e6,
            copy_mb_per_s: rate(&cp) * bytes as f64 / 1e6,
            iterations: iters,
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(BenchReport { sizes: out })
}

fn spawn_consumer(exe: &Path, args: &[String]) -> Result<Child, BenchError> {
    Command::new(exe)
        .args(args)
        .spawn()
        .map_err(io(format!("spawning {}", exe.display())))
}

fn finish_consumer(mut child: Child, result: &Path) -> Result<ConsumerReport, BenchError> {
    let status = child.wait().map_err(io("waiting for consumer"))?;
    if !status.success() {
        return Err(BenchError::Consumer(format!("exited with {status}")));
    }
    let text =
        std::fs::read_to_string(result).map_err(io(format!("reading {}", result.display())))?;
    serde_json::from_str(&text).map_err(|e| BenchError::Consumer(format!("bad report: {e}")))
}

fn data_service(bytes: usize) -> String {
    format!("bench/{bytes}/data")
}
fn ack_service(bytes: usize) -> String {
    format!("bench/{bytes}/ack")
}

fn run_zero_copy(
    exe: &Path,
    tmp: &Path,
    bytes: usize,
    iters: usize,
) -> Result<ConsumerReport, BenchError> {
    let prefix = format!("iox2_smbench_{}_{bytes}_", std::process::id());
    let result = tmp.join(format!("zc-{bytes}.json"));
    let transport = Transport::new(&prefix, "bench/producer")?;
    let meter = Meter::new();
    let options = OutputOptions {
        initial_max_len: crate::wire::Layout::loan_len(64, bytes),
        buffer: 2,
        max_borrowed: 2,
        growable: false,
    };
    let report = {
        let mut data =
            OutputPort::create(&transport, &meter, "data", &data_service(bytes), 1, options)?;
        let child = spawn_consumer(
            exe,
            &[
                "--consumer".into(),
                "zero-copy".into(),
                "--size".into(),
                bytes.to_string(),
                "--iters".into(),
                iters.to_string(),
                "--prefix".into(),
                prefix.clone(),
                "--result".into(),
                result.display().to_string(),
            ],
        )?;
        let mut ack = InputPort::open(&transport, &meter, "ack", &ack_service(bytes))?;
        // One-way latency without queueing: write the payload, wait until the consumer
        // acknowledged the previous message, stamp, send. The consumer is idle only for the
        // hand-over itself, whatever the payload size.
        for i in 0..iters + 1 {
            let mut ack_result = Ok(None);
            let mut waited = false;
            data.send_with_blob(&i, bytes, |buf| {
                buf.fill(i as u8);
                if i > 0 && !waited {
                    waited = true;
                    ack_result = ack.recv();
                }
            })?;
            ack_result?;
        }
        ack.recv()?;
        // Burst: back to back, the payload written only in its first bytes.
        for i in 0..iters {
            data.send_with_blob(&i, bytes, |buf| buf[..bytes.min(8)].fill(i as u8))?;
        }
        ack.recv()?;
        data.close()?;
        finish_consumer(child, &result)?
    };
    drop(transport);
    let _ = remove_stale_nodes(&prefix);
    let _ = remove_prefix_files(&prefix);
    Ok(report)
}

fn run_socket(
    exe: &Path,
    tmp: &Path,
    bytes: usize,
    iters: usize,
) -> Result<ConsumerReport, BenchError> {
    let sock = tmp.join(format!("uds-{bytes}.sock"));
    let result = tmp.join(format!("uds-{bytes}.json"));
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock).map_err(io("binding socket"))?;
    let child = spawn_consumer(
        exe,
        &[
            "--consumer".into(),
            "socket".into(),
            "--size".into(),
            bytes.to_string(),
            "--iters".into(),
            iters.to_string(),
            "--socket".into(),
            sock.display().to_string(),
            "--result".into(),
            result.display().to_string(),
        ],
    )?;
    let (mut stream, _) = listener.accept().map_err(io("accepting consumer"))?;
    let mut payload = vec![0u8; bytes];
    let mut ackb = [0u8; 1];
    for i in 0..iters + 1 {
        payload.fill(i as u8);
        if i > 0 {
            stream.read_exact(&mut ackb).map_err(io("socket ack"))?;
        }
        let header = frame_header(bytes, monotonic_ns());
        stream.write_all(&header).map_err(io("socket write"))?;
        stream.write_all(&payload).map_err(io("socket write"))?;
    }
    stream.read_exact(&mut ackb).map_err(io("socket ack"))?;
    for i in 0..iters {
        payload[..bytes.min(8)].fill(i as u8);
        stream
            .write_all(&frame_header(bytes, monotonic_ns()))
            .map_err(io("socket write"))?;
        stream.write_all(&payload).map_err(io("socket write"))?;
    }
    stream.read_exact(&mut ackb).map_err(io("socket ack"))?;
    drop(stream);
    let report = finish_consumer(child, &result)?;
    let _ = std::fs::remove_file(&sock);
    Ok(report)
}

fn frame_header(len: usize, stamp: u64) -> [u8; 16] {
    let mut h = [0u8; 16];
    h[..8].copy_from_slice(&(len as u64).to_le_bytes());
    h[8..].copy_from_slice(&stamp.to_le_bytes());
    h
}

/// Arguments of the consumer role.
#[derive(Debug, Clone, Default)]
pub struct ConsumerArgs {
    pub mode: String,
    pub size: usize,
    pub iters: usize,
    pub prefix: String,
    pub socket: PathBuf,
    pub result: PathBuf,
}

/// The consumer role of the benchmark (a separate process).
pub fn run_consumer(args: &ConsumerArgs) -> Result<(), BenchError> {
    let report = match args.mode.as_str() {
        "zero-copy" => consume_zero_copy(args)?,
        "socket" => consume_socket(args)?,
        other => {
            return Err(BenchError::Consumer(format!(
                "unknown consumer mode '{other}'"
            )))
        }
    };
    let text = serde_json::to_vec(&report).map_err(|e| BenchError::Consumer(e.to_string()))?;
    std::fs::write(&args.result, text).map_err(io(format!("writing {}", args.result.display())))
}

fn consume_zero_copy(args: &ConsumerArgs) -> Result<ConsumerReport, BenchError> {
    let transport = Transport::new(&args.prefix, "bench/consumer")?;
    let meter = Meter::new();
    let mut ack = OutputPort::create(
        &transport,
        &meter,
        "ack",
        &ack_service(args.size),
        1,
        OutputOptions::default(),
    )?;
    let mut data = InputPort::open(&transport, &meter, "data", &data_service(args.size))?;
    let mut report = ConsumerReport::default();
    for i in 0..args.iters + 1 {
        let Some(m) = data.recv()? else {
            return Err(BenchError::Consumer("stream ended early".into()));
        };
        let now = monotonic_ns();
        if m.blob().len() != args.size {
            return Err(BenchError::Consumer(format!(
                "got {} bytes, expected {}",
                m.blob().len(),
                args.size
            )));
        }
        // The first message maps the segment: warm-up, not measured.
        if i > 0 {
            report.latencies_ns.push(now.saturating_sub(m.sent_at_ns()));
        }
        drop(m);
        ack.send(&i)?;
    }
    let mut start = None;
    for _ in 0..args.iters {
        let Some(m) = data.recv()? else {
            return Err(BenchError::Consumer("burst ended early".into()));
        };
        start.get_or_insert(m.sent_at_ns());
    }
    report.burst_ns = monotonic_ns().saturating_sub(start.unwrap_or(0));
    report.burst_msgs = args.iters;
    ack.send(&0)?;
    // Wait for the producer's end of stream so that it never sends to a departed consumer.
    while data.recv()?.is_some() {}
    Ok(report)
}

fn consume_socket(args: &ConsumerArgs) -> Result<ConsumerReport, BenchError> {
    let mut stream = UnixStream::connect(&args.socket).map_err(io("connecting socket"))?;
    let mut header = [0u8; 16];
    let mut payload = vec![0u8; args.size];
    let mut report = ConsumerReport::default();
    let mut read_one = |stream: &mut UnixStream| -> Result<u64, BenchError> {
        stream.read_exact(&mut header).map_err(io("socket read"))?;
        let mut len = [0u8; 8];
        len.copy_from_slice(&header[..8]);
        let mut stamp = [0u8; 8];
        stamp.copy_from_slice(&header[8..]);
        if u64::from_le_bytes(len) as usize != payload.len() {
            return Err(BenchError::Consumer(
                "socket message of unexpected length".into(),
            ));
        }
        stream.read_exact(&mut payload).map_err(io("socket read"))?;
        Ok(u64::from_le_bytes(stamp))
    };
    for i in 0..args.iters + 1 {
        let stamp = read_one(&mut stream)?;
        let now = monotonic_ns();
        if i > 0 {
            report.latencies_ns.push(now.saturating_sub(stamp));
        }
        stream.write_all(&[1]).map_err(io("socket ack"))?;
    }
    let mut start = None;
    for _ in 0..args.iters {
        let stamp = read_one(&mut stream)?;
        start.get_or_insert(stamp);
    }
    report.burst_ns = monotonic_ns().saturating_sub(start.unwrap_or(0));
    report.burst_msgs = args.iters;
    stream.write_all(&[1]).map_err(io("socket ack"))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iterations_shrink_with_size() {
        assert!(iterations_for(8, 1.0) > iterations_for(32 << 20, 1.0));
        assert_eq!(iterations_for(32 << 20, 0.01), 5);
    }
}
