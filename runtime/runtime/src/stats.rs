//! Per-port and per-node counters, written to `OUT/nodes/<id>.json` when a stage exits.
//!
//! Ports keep a handle to their counters so that the totals survive ports being moved into
//! the stage or dropped early; time spent blocked in the runtime's waits is subtracted from
//! the stage's wall time to give its busy time.

use std::cell::{Cell, RefCell};
use std::rc::Rc;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Counters of one port.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PortStats {
    pub port: String,
    /// `in`, `out`, `server`, `client`, `store_in`, `store_out`.
    pub direction: String,
    pub service: String,
    pub messages: u64,
    /// Meta + blob bytes (logical bytes made available; pixels are not copied per hop).
    pub bytes: u64,
    /// Sends repeated because iceoryx2 delivered to fewer consumers than connected.
    pub retries: u64,
    /// Duplicates (retried sends) dropped on receive.
    pub duplicates: u64,
    /// Sends that waited because a consumer's queue was full, and how long they waited in
    /// all (counted as blocked time, not transport).
    #[serde(default)]
    pub backpressure_waits: u64,
    #[serde(default)]
    pub backpressure_ms: f64,
    /// Shared memory this port owns (publishers/servers only), resident bytes at exit or peak.
    pub shm_bytes: Option<u64>,
    /// Most samples held at once (frame store readers).
    pub peak_held: Option<u64>,
    /// Servers only: requests answered from a recording's exchanges, not by the stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replayed: Option<u64>,
    /// Servers only: clients that said goodbye (the server ends when all wired clients have).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goodbyes: Option<u64>,
}

/// What a node writes at exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    pub id: String,
    pub kind: String,
    pub wall_ms: f64,
    /// Time in the stage's own work: wall time minus time blocked in runtime waits.
    pub busy_ms: f64,
    pub blocked_ms: f64,
    /// Time inside the runtime's send/receive/request calls, minus the waits counted in
    /// `blocked_ms` and the stage's own in-place blob writes: serialising meta, loaning and
    /// publishing samples, draining events, receiving and parsing.
    #[serde(default)]
    pub transport_ms: f64,
    /// The CPU time of the same calls (this thread's clock), waits and blob writes excluded
    /// alike. On a machine with more runnable processes than cores, wall time inside a call
    /// also holds the time the process waited for a core; this does not.
    #[serde(default)]
    pub transport_cpu_ms: f64,
    pub messages_in: u64,
    pub messages_out: u64,
    pub bytes_in: u64,
    pub bytes_out: u64,
    /// `ok`, `stopped` or `error: ...`.
    pub outcome: String,
    pub ports: Vec<PortStats>,
}

/// Guard of one timed transport call (see [`Meter::transport`]).
pub(crate) struct TransportTimer {
    meter: Meter,
    start: std::time::Instant,
    cpu_start: Duration,
    blocked_at_start: Duration,
    writes_at_start: Duration,
    writes_cpu_at_start: Duration,
    wait_cpu_at_start: Duration,
    outermost: bool,
}

/// CPU time of the calling thread (`CLOCK_THREAD_CPUTIME_ID`); zero if the clock fails.
pub(crate) fn thread_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(
        u64::try_from(ts.tv_sec).unwrap_or(0),
        u32::try_from(ts.tv_nsec).unwrap_or(0),
    )
}

impl Drop for TransportTimer {
    fn drop(&mut self) {
        let inner = &self.meter.inner;
        inner
            .transport_depth
            .set(inner.transport_depth.get().saturating_sub(1));
        if self.outermost {
            let waited = self.meter.blocked().saturating_sub(self.blocked_at_start);
            let written = inner
                .stage_writes
                .get()
                .saturating_sub(self.writes_at_start);
            let spent = self.start.elapsed().saturating_sub(waited + written);
            inner.transport.set(inner.transport.get() + spent);
            let written_cpu = inner
                .stage_writes_cpu
                .get()
                .saturating_sub(self.writes_cpu_at_start);
            let wait_cpu = inner.wait_cpu.get().saturating_sub(self.wait_cpu_at_start);
            let cpu = thread_cpu()
                .saturating_sub(self.cpu_start)
                .saturating_sub(written_cpu + wait_cpu);
            inner.transport_cpu.set(inner.transport_cpu.get() + cpu);
        }
    }
}

/// Guard of one wait (see [`Meter::waiting`]).
pub(crate) struct WaitTimer {
    meter: Meter,
    start: std::time::Instant,
    cpu_start: Duration,
}

impl Drop for WaitTimer {
    fn drop(&mut self) {
        self.meter.add_blocked(self.start.elapsed());
        self.meter
            .add_wait_cpu(thread_cpu().saturating_sub(self.cpu_start));
    }
}

/// Shared counters of one process: every port registers here.
#[derive(Debug, Clone, Default)]
pub struct Meter {
    inner: Rc<MeterInner>,
}

#[derive(Debug, Default)]
struct MeterInner {
    blocked: Cell<Duration>,
    transport: Cell<Duration>,
    transport_cpu: Cell<Duration>,
    /// Time the stage's own blob-writing closures ran inside transport calls (wall, CPU).
    stage_writes: Cell<Duration>,
    stage_writes_cpu: Cell<Duration>,
    /// CPU a wait burnt inside a transport call (iceoryx2 spins and yields while a full
    /// consumer queue holds a send back); a wait's, like its wall time, so not transport's.
    wait_cpu: Cell<Duration>,
    /// Nesting depth of transport calls, so that only the outermost one is timed.
    transport_depth: Cell<u32>,
    ports: RefCell<Vec<Rc<RefCell<PortStats>>>>,
}

impl Meter {
    pub fn new() -> Self {
        Self::default()
    }

    pub(crate) fn register(
        &self,
        port: &str,
        direction: &str,
        service: &str,
    ) -> Rc<RefCell<PortStats>> {
        let stats = Rc::new(RefCell::new(PortStats {
            port: port.to_string(),
            direction: direction.to_string(),
            service: service.to_string(),
            ..PortStats::default()
        }));
        self.inner.ports.borrow_mut().push(stats.clone());
        stats
    }

    pub(crate) fn add_blocked(&self, d: Duration) {
        self.inner.blocked.set(self.inner.blocked.get() + d);
    }

    /// Times a wait from now until the guard drops: its wall time is blocked time and its
    /// CPU (a poll loop's, a spin's) is not transport CPU.
    pub(crate) fn waiting(&self) -> WaitTimer {
        WaitTimer {
            meter: self.clone(),
            start: std::time::Instant::now(),
            cpu_start: thread_cpu(),
        }
    }

    /// A wait inside a transport call that used the CPU (see `wait_cpu`).
    pub(crate) fn add_wait_cpu(&self, d: Duration) {
        self.inner.wait_cpu.set(self.inner.wait_cpu.get() + d);
    }

    /// Times a runtime call from now until the guard drops, into `transport_ms`.
    pub(crate) fn transport(&self) -> TransportTimer {
        let depth = self.inner.transport_depth.get();
        self.inner.transport_depth.set(depth + 1);
        let outermost = depth == 0;
        TransportTimer {
            meter: self.clone(),
            start: std::time::Instant::now(),
            // Only the outermost call is counted, so only it needs the (system call) clock.
            cpu_start: if outermost {
                thread_cpu()
            } else {
                Duration::ZERO
            },
            blocked_at_start: self.blocked(),
            writes_at_start: self.inner.stage_writes.get(),
            writes_cpu_at_start: self.inner.stage_writes_cpu.get(),
            wait_cpu_at_start: self.inner.wait_cpu.get(),
            outermost,
        }
    }

    /// Runs a stage's blob-writing closure inside a transport call; its time is the stage's
    /// work (producing the data), not transport.
    pub(crate) fn stage_write<R>(&self, f: impl FnOnce() -> R) -> R {
        let t = std::time::Instant::now();
        let cpu = thread_cpu();
        let r = f();
        let w = &self.inner.stage_writes;
        w.set(w.get() + t.elapsed());
        let c = &self.inner.stage_writes_cpu;
        c.set(c.get() + thread_cpu().saturating_sub(cpu));
        r
    }

    /// Time spent inside transport calls so far, waits excluded.
    pub fn transport_time(&self) -> Duration {
        self.inner.transport.get()
    }

    /// CPU time spent inside transport calls so far, waits and blob writes excluded.
    pub fn transport_cpu_time(&self) -> Duration {
        self.inner.transport_cpu.get()
    }

    /// Time spent blocked in runtime waits so far.
    pub fn blocked(&self) -> Duration {
        self.inner.blocked.get()
    }

    /// A snapshot of every port's counters.
    pub fn ports(&self) -> Vec<PortStats> {
        self.inner
            .ports
            .borrow()
            .iter()
            .map(|p| p.borrow().clone())
            .collect()
    }

    /// Totals for a node that ran for `wall`.
    pub fn node_stats(&self, id: &str, kind: &str, wall: Duration, outcome: String) -> NodeStats {
        let ports = self.ports();
        let blocked = self.blocked().min(wall);
        let mut s = NodeStats {
            id: id.to_string(),
            kind: kind.to_string(),
            wall_ms: wall.as_secs_f64() * 1e3,
            busy_ms: (wall - blocked).as_secs_f64() * 1e3,
            blocked_ms: blocked.as_secs_f64() * 1e3,
            transport_ms: self.transport_time().as_secs_f64() * 1e3,
            transport_cpu_ms: self.transport_cpu_time().as_secs_f64() * 1e3,
            outcome,
            ..NodeStats::default()
        };
        for p in &ports {
            if matches!(p.direction.as_str(), "in" | "store_in" | "server") {
                s.messages_in += p.messages;
                s.bytes_in += p.bytes;
            } else {
                s.messages_out += p.messages;
                s.bytes_out += p.bytes;
            }
        }
        s.ports = ports;
        s
    }
}
