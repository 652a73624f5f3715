//! Zenoh transport benchmark: producer and consumer in two processes on one machine, over
//! TCP loopback, one-way latency and throughput per payload size — the same method, sizes and
//! message counts as `sm-runtime`'s iceoryx2 benchmark, so that the two reports compare.
//!
//! Latency runs from just before the producer hands a message to Zenoh (the payload is
//! already written) to the moment the consumer holds all of it in its own buffers: it
//! includes encoding, the TCP round through the kernel, Zenoh's reassembly of fragments and
//! the copy out. The send time travels in the message's meta as `CLOCK_MONOTONIC`
//! nanoseconds, a clock the two processes share. The producer waits for the consumer's
//! acknowledgement of message i before it stamps and sends i+1, so no queueing inflates the
//! figures. Throughput is a back-to-back burst. Every wait is bounded: a run stops by itself.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::config::LinkConfig;
use crate::error::ZenohError;
use crate::link::{ZenohLink, ZenohPublisher, ZenohSubscriber};
use crate::wire::WireMessage;

use sm_measure::percentiles_us as percentiles;
pub use sm_measure::{iterations_for, monotonic_ns, DEFAULT_SIZES};

/// What the report says was measured.
pub const TRANSPORT: &str = "zenoh-tcp-loopback";

/// Longest wait for one message or acknowledgement (32 MiB takes well under a second on
/// loopback; this only ends a run whose peer died).
const RECV_TIMEOUT: Duration = Duration::from_secs(60);

/// Longest wait for the other process's subscriber to appear.
const MATCH_TIMEOUT: Duration = Duration::from_secs(30);

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error("benchmark I/O ({what}): {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    #[error("benchmark consumer failed: {0}")]
    Consumer(String),
    #[error("benchmark producer failed: {0}")]
    Producer(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BenchError {
    let what = what.into();
    move |source| BenchError::Io { what, source }
}

/// Figures for one payload size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizeResult {
    pub bytes: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    /// Messages per second in a back-to-back burst.
    pub msgs_per_s: f64,
    /// Payload bytes made available to the consumer per second, MB/s (10^6).
    pub mb_per_s: f64,
    pub iterations: usize,
}

/// The report printed by `sm-bench-zenoh --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// [`TRANSPORT`].
    pub transport: String,
    pub sizes: Vec<SizeResult>,
}

/// What the consumer process reports back.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct ConsumerReport {
    latencies_ns: Vec<u64>,
    burst_ns: u64,
    burst_msgs: usize,
}

/// Arguments of the consumer role.
#[derive(Debug, Clone, Default)]
pub struct ConsumerArgs {
    pub size: usize,
    pub iters: usize,
    /// The producer's listening endpoint, `tcp/127.0.0.1:PORT`.
    pub endpoint: String,
    pub result: PathBuf,
}

/// Runs the benchmark; `exe` is the `sm-bench-zenoh` binary (spawned as consumer).
pub fn run_zenoh_bench(exe: &Path, sizes: &[usize], scale: f64) -> Result<BenchReport, BenchError> {
    let tmp = std::env::temp_dir().join(format!("sm-bench-zenoh-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(io("creating temp dir"))?;
    let mut out = Vec::new();
    for &bytes in sizes {
        let iters = iterations_for(bytes, scale);
        let r = run_size(exe, &tmp, bytes, iters);
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                return Err(e);
            }
        };
        let (p50, p99) = percentiles(&r.latencies_ns);
        let rate = r.burst_msgs as f64 / (r.burst_ns.max(1) as f64 / 1e9);
        out.push(SizeResult {
            bytes,
            p50_us: p50,
            p99_us: p99,
            msgs_per_s: rate,
            mb_per_s: rate * bytes as f64 / 1e6,
            iterations: iters,
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(BenchReport {
        transport: TRANSPORT.into(),
        sizes: out,
    })
}

fn data_key(bytes: usize) -> String {
    format!("sm/bench/{bytes}/data")
}
fn ack_key(bytes: usize) -> String {
    format!("sm/bench/{bytes}/ack")
}

/// A loopback port nobody listens on now: bind port 0, note it, let it go.
pub fn free_loopback_port() -> Result<u16, std::io::Error> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(listener.local_addr()?.port())
}

/// The consumer process, killed if the producer gives up on it (so a failed run leaves
/// nothing behind).
struct ConsumerChild(Option<Child>);

impl ConsumerChild {
    fn finish(mut self, result: &Path) -> Result<ConsumerReport, BenchError> {
        let Some(mut child) = self.0.take() else {
            return Err(BenchError::Consumer("already waited for".into()));
        };
        let status = child.wait().map_err(io("waiting for consumer"))?;
        if !status.success() {
            return Err(BenchError::Consumer(format!("exited with {status}")));
        }
        let text =
            std::fs::read_to_string(result).map_err(io(format!("reading {}", result.display())))?;
        serde_json::from_str(&text).map_err(|e| BenchError::Consumer(format!("bad report: {e}")))
    }
}

impl Drop for ConsumerChild {
    fn drop(&mut self) {
        if let Some(child) = self.0.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The 8-byte meta of a benchmark message: its send time.
fn stamp_meta() -> [u8; 8] {
    monotonic_ns().to_le_bytes()
}

fn stamp_of(meta: &[u8]) -> Result<u64, BenchError> {
    let b: [u8; 8] = meta
        .try_into()
        .map_err(|_| BenchError::Consumer(format!("meta of {} bytes, expected 8", meta.len())))?;
    Ok(u64::from_le_bytes(b))
}

fn recv(sub: &mut ZenohSubscriber, what: &str) -> Result<WireMessage<'static>, BenchError> {
    sub.recv_timeout(RECV_TIMEOUT)?.ok_or_else(|| {
        BenchError::Producer(format!(
            "no {what} on '{}' within {} s",
            sub.key_expr(),
            RECV_TIMEOUT.as_secs()
        ))
    })
}

/// The producer side for one size: listens, starts the consumer, measures.
fn run_size(
    exe: &Path,
    tmp: &Path,
    bytes: usize,
    iters: usize,
) -> Result<ConsumerReport, BenchError> {
    let port = free_loopback_port().map_err(io("picking a loopback port"))?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let result = tmp.join(format!("zenoh-{bytes}.json"));
    let link = ZenohLink::open(&LinkConfig::listen_on(endpoint.clone()))?;
    let mut data = ZenohPublisher::new(&link, &data_key(bytes))?;
    let mut ack = ZenohSubscriber::new(&link, &ack_key(bytes))?;
    let child = Command::new(exe)
        .args([
            "--consumer",
            "zenoh",
            "--size",
            &bytes.to_string(),
            "--iters",
            &iters.to_string(),
            "--endpoint",
            &endpoint,
            "--result",
            &result.display().to_string(),
        ])
        .spawn()
        .map_err(io(format!("spawning {}", exe.display())))?;
    let child = ConsumerChild(Some(child));
    data.wait_for_subscriber(MATCH_TIMEOUT)?;
    let mut payload = vec![0u8; bytes];
    let mut seq = 0u64;
    // One-way latency without queueing: write the payload, wait until the consumer
    // acknowledged the previous message, stamp, send.
    for i in 0..iters + 1 {
        payload.fill(i as u8);
        if i > 0 {
            recv(&mut ack, "acknowledgement")?;
        }
        seq += 1;
        let meta = stamp_meta();
        data.send(&WireMessage::new(seq, i as u64, &meta, &payload))?;
    }
    recv(&mut ack, "acknowledgement")?;
    // Burst: back to back, the payload written only in its first bytes.
    for i in 0..iters {
        payload[..bytes.min(8)].fill(i as u8);
        seq += 1;
        let meta = stamp_meta();
        data.send(&WireMessage::new(seq, i as u64, &meta, &payload))?;
    }
    recv(&mut ack, "acknowledgement")?;
    data.end()?;
    let report = child.finish(&result)?;
    drop((data, ack));
    link.close()?;
    Ok(report)
}

/// The consumer role of the benchmark (a separate process).
pub fn run_consumer(args: &ConsumerArgs) -> Result<(), BenchError> {
    let link = ZenohLink::open(&LinkConfig::connect_to(args.endpoint.clone()))?;
    let mut data = ZenohSubscriber::new(&link, &data_key(args.size))?;
    let mut ack = ZenohPublisher::new(&link, &ack_key(args.size))?;
    ack.wait_for_subscriber(MATCH_TIMEOUT)?;
    let mut seq = 0u64;
    let mut send_ack = |ack: &mut ZenohPublisher| -> Result<(), BenchError> {
        seq += 1;
        ack.send(&WireMessage::new(seq, seq, &[], &[]))?;
        Ok(())
    };
    let consumer_recv = |data: &mut ZenohSubscriber| -> Result<WireMessage<'static>, BenchError> {
        data.recv_timeout(RECV_TIMEOUT)?.ok_or_else(|| {
            BenchError::Consumer(format!(
                "no message on '{}' within {} s",
                data.key_expr(),
                RECV_TIMEOUT.as_secs()
            ))
        })
    };
    let mut report = ConsumerReport::default();
    for i in 0..args.iters + 1 {
        let m = consumer_recv(&mut data)?;
        let now = monotonic_ns();
        if m.blob.len() != args.size {
            return Err(BenchError::Consumer(format!(
                "got {} bytes, expected {}",
                m.blob.len(),
                args.size
            )));
        }
        let fill = i as u8;
        if m.blob.first().is_some_and(|&b| b != fill) || m.blob.last().is_some_and(|&b| b != fill) {
            return Err(BenchError::Consumer(format!(
                "message {i} does not hold the bytes sent"
            )));
        }
        // The first message sets up the link's buffers: warm-up, not measured.
        if i > 0 {
            report
                .latencies_ns
                .push(now.saturating_sub(stamp_of(&m.meta)?));
        }
        drop(m);
        send_ack(&mut ack)?;
    }
    let mut start = None;
    for _ in 0..args.iters {
        let m = consumer_recv(&mut data)?;
        start.get_or_insert(stamp_of(&m.meta)?);
    }
    report.burst_ns = monotonic_ns().saturating_sub(start.unwrap_or(0));
    report.burst_msgs = args.iters;
    send_ack(&mut ack)?;
    // Wait for the producer's end of stream so that it never sends to a departed consumer.
    let end = consumer_recv(&mut data)?;
    if !end.is_end_of_stream() {
        return Err(BenchError::Consumer("expected the end of stream".into()));
    }
    let text = serde_json::to_vec(&report).map_err(|e| BenchError::Consumer(e.to_string()))?;
    std::fs::write(&args.result, text).map_err(io(format!("writing {}", args.result.display())))?;
    drop((data, ack));
    link.close()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_roundtrip_through_meta() {
        let m = stamp_meta();
        assert_eq!(stamp_of(&m).unwrap(), u64::from_le_bytes(m));
        assert!(stamp_of(&[1, 2]).is_err());
    }
}
