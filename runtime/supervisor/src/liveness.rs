//! Liveness of a running graph, read from `/proc` without the nodes' help: a node stopped
//! by a job-control signal (SIGSTOP, SIGTSTP: state `T`) is named once it has stayed
//! stopped for [`Liveness::stopped_after`]; a graph in which no node used CPU for
//! [`Liveness::stall_after`] (a deadlock, every node waiting on another) is stopped and
//! its running nodes listed. Waiting nodes use next to no CPU (they block in the
//! transport), working ones use it, so CPU time is the progress measure; a traced node
//! (state `t`, under a debugger) is never named.

use std::time::{Duration, Instant};

/// Tuning of the liveness checks (`RunOptions::liveness`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Liveness {
    /// A node stopped this long is named and the graph stopped (`None`: never, for a
    /// user who pauses a node on purpose).
    pub stopped_after: Option<Duration>,
    /// The graph is stalled when its running nodes together used less than
    /// `min_cpu_share` of one core over this long (`None`: never).
    pub stall_after: Option<Duration>,
    pub min_cpu_share: f64,
}

impl Default for Liveness {
    fn default() -> Self {
        Liveness {
            stopped_after: Some(Duration::from_secs(4)),
            stall_after: Some(Duration::from_secs(300)),
            min_cpu_share: 0.01,
        }
    }
}

/// One reading of `/proc/<pid>/stat`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcSample {
    /// The state letter (`R`, `S`, `D`, `T`, `t`, `Z`, ...).
    pub state: char,
    /// User plus system time, in clock ticks.
    pub cpu_ticks: u64,
}

/// Parses a `/proc/<pid>/stat` line. The command name (field 2) is in parentheses and may
/// hold spaces or parentheses itself, so fields are counted after its last `)`.
pub fn parse_stat(line: &str) -> Option<ProcSample> {
    let rest = &line[line.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the name: state is field 3 of the line, utime 14, stime 15.
    let state = fields.first()?.chars().next()?;
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(ProcSample {
        state,
        cpu_ticks: utime + stime,
    })
}

/// Reads `/proc/<pid>/stat` (`None` once the process is gone).
pub fn sample(pid: i32) -> Option<ProcSample> {
    parse_stat(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)
}

/// Clock ticks per second (`sysconf(_SC_CLK_TCK)`, 100 on Linux).
pub fn ticks_per_second() -> f64 {
    // SAFETY: sysconf reads a constant of the running system.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// What the checks found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Alive,
    /// Node `index` has been stopped for `for_s` seconds.
    Stopped {
        index: usize,
        for_s: f64,
    },
    /// No node used CPU for `for_s` seconds.
    Stalled {
        for_s: f64,
    },
}

/// The checks' memory between readings.
#[derive(Debug)]
pub struct Watch {
    params: Liveness,
    ticks_per_s: f64,
    stopped_since: Vec<Option<Instant>>,
    window_start: Instant,
    window_ticks: u64,
    last_ticks: Vec<Option<u64>>,
}

impl Watch {
    pub fn new(params: Liveness, nodes: usize, now: Instant) -> Self {
        Watch {
            params,
            ticks_per_s: ticks_per_second(),
            stopped_since: vec![None; nodes],
            window_start: now,
            window_ticks: 0,
            last_ticks: vec![None; nodes],
        }
    }

    /// Takes one reading per running node (`None` for a node not running now).
    pub fn observe(&mut self, now: Instant, samples: &[Option<ProcSample>]) -> Verdict {
        let mut used = 0u64;
        for (i, s) in samples.iter().enumerate() {
            let Some(s) = s else {
                self.stopped_since[i] = None;
                self.last_ticks[i] = None;
                continue;
            };
            if let Some(before) = self.last_ticks[i] {
                used += s.cpu_ticks.saturating_sub(before);
            }
            self.last_ticks[i] = Some(s.cpu_ticks);
            if s.state == 'T' {
                let since = *self.stopped_since[i].get_or_insert(now);
                let for_s = now.duration_since(since).as_secs_f64();
                let named = self.params.stopped_after;
                if named.is_some_and(|after| for_s >= after.as_secs_f64()) {
                    return Verdict::Stopped { index: i, for_s };
                }
            } else {
                self.stopped_since[i] = None;
            }
        }
        self.window_ticks += used;
        let Some(stall) = self.params.stall_after else {
            return Verdict::Alive;
        };
        let window_s = now.duration_since(self.window_start).as_secs_f64();
        let needed = self.params.min_cpu_share * window_s * self.ticks_per_s;
        if (self.window_ticks as f64) > needed.max(1.0) {
            // Progress: start a new window.
            self.window_start = now;
            self.window_ticks = 0;
            return Verdict::Alive;
        }
        if window_s >= stall.as_secs_f64() {
            return Verdict::Stalled { for_s: window_s };
        }
        Verdict::Alive
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stat_line_with_spaces_and_parentheses_in_the_name_parses() {
        let line = "4242 (sm-align (x) y) T 1 4242 4242 0 -1 4194560 100 0 0 0 250 31 0 0 20 0 3";
        assert_eq!(
            parse_stat(line),
            Some(ProcSample {
                state: 'T',
                cpu_ticks: 281
            })
        );
        assert_eq!(parse_stat("garbage"), None);
        let me = sample(std::process::id() as i32).expect("own stat");
        assert!(me.state == 'R' || me.state == 'S', "{me:?}");
    }

    fn params() -> Liveness {
        Liveness {
            stopped_after: Some(Duration::from_secs(10)),
            stall_after: Some(Duration::from_secs(60)),
            min_cpu_share: 0.01,
        }
    }

    #[test]
    fn a_node_stopped_long_enough_is_named_and_a_traced_one_never() {
        let t0 = Instant::now();
        let mut w = Watch::new(params(), 2, t0);
        let busy = |ticks| {
            Some(ProcSample {
                state: 'R',
                cpu_ticks: ticks,
            })
        };
        let stopped = Some(ProcSample {
            state: 'T',
            cpu_ticks: 5,
        });
        let traced = Some(ProcSample {
            state: 't',
            cpu_ticks: 5,
        });
        for s in 0..10u64 {
            let now = t0 + Duration::from_secs(s);
            assert_eq!(w.observe(now, &[busy(100 * s), traced]), Verdict::Alive);
        }
        for s in 10..20u64 {
            let now = t0 + Duration::from_secs(s);
            assert_eq!(w.observe(now, &[busy(100 * s), stopped]), Verdict::Alive);
        }
        let v = w.observe(t0 + Duration::from_secs(20), &[busy(2000), stopped]);
        assert_eq!(
            v,
            Verdict::Stopped {
                index: 1,
                for_s: 10.0
            }
        );
    }

    #[test]
    fn a_graph_without_cpu_for_the_window_is_stalled_and_any_work_resets_it() {
        let t0 = Instant::now();
        let mut w = Watch::new(params(), 2, t0);
        let idle = |ticks| {
            Some(ProcSample {
                state: 'S',
                cpu_ticks: ticks,
            })
        };
        // 0.2 % of a core: waiting, not working.
        for s in 0..60u64 {
            let now = t0 + Duration::from_secs(s);
            let v = w.observe(now, &[idle(s / 5), None]);
            assert_eq!(v, Verdict::Alive, "at {s} s");
        }
        assert_eq!(
            w.observe(t0 + Duration::from_secs(60), &[idle(12), None]),
            Verdict::Stalled { for_s: 60.0 }
        );
        // A second of work starts the window again.
        let mut w = Watch::new(params(), 1, t0);
        for s in 0..50u64 {
            w.observe(t0 + Duration::from_secs(s), &[idle(0)]);
        }
        assert_eq!(
            w.observe(t0 + Duration::from_secs(50), &[idle(100)]),
            Verdict::Alive
        );
        assert_eq!(
            w.observe(t0 + Duration::from_secs(100), &[idle(100)]),
            Verdict::Alive
        );
        assert_eq!(
            w.observe(t0 + Duration::from_secs(110), &[idle(100)]),
            Verdict::Stalled { for_s: 60.0 }
        );
    }
}
