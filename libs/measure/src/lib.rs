//! What every transport measurement shares, so that their figures compare: one clock for
//! all processes of a machine, the payload sizes and message counts, and the ranks.
//! Dependency-free (but libc), so that transports of any kind can use it.

/// The payload sizes the transport benchmarks report.
pub const DEFAULT_SIZES: &[usize] = &[8, 4096, 400 * 1024, 6 * 1024 * 1024, 32 * 1024 * 1024];

/// `CLOCK_MONOTONIC` in nanoseconds: the same clock in every process of the machine, so a
/// timestamp written by a producer can be compared by a consumer.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Messages sent for a payload size (fewer for large payloads so a run stays short).
pub fn iterations_for(bytes: usize, scale: f64) -> usize {
    let base = match bytes {
        0..=65_536 => 1000,
        65_537..=1_048_576 => 500,
        1_048_577..=8_388_608 => 300,
        _ => 100,
    };
    ((base as f64 * scale) as usize).max(5)
}

/// p50 and p99 of latencies in nanoseconds, in microseconds (NaN for none).
pub fn percentiles_us(ns: &[u64]) -> (f64, f64) {
    if ns.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut v = ns.to_vec();
    v.sort_unstable();
    let at = |q: usize| v[(v.len() * q / 100).min(v.len() - 1)] as f64 / 1e3;
    (at(50), at(99))
}

/// A `--sizes 8,4096,...` argument.
pub fn parse_sizes(text: &str) -> Result<Vec<usize>, String> {
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| format!("bad size '{s}'"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_pick_ranks() {
        let ns: Vec<u64> = (1..=100).map(|k| k * 1000).collect();
        assert_eq!(percentiles_us(&ns), (51.0, 100.0));
        assert!(percentiles_us(&[]).0.is_nan());
    }

    #[test]
    fn iterations_shrink_with_size_and_sizes_parse() {
        assert_eq!(iterations_for(8, 1.0), 1000);
        assert_eq!(iterations_for(32 << 20, 1.0), 100);
        assert_eq!(iterations_for(32 << 20, 0.01), 5);
        assert_eq!(parse_sizes("8, 4096").unwrap(), vec![8, 4096]);
        assert_eq!(parse_sizes("8,x").unwrap_err(), "bad size 'x'");
    }

    #[test]
    fn the_clock_runs_forward() {
        let a = monotonic_ns();
        assert!(monotonic_ns() >= a);
    }
}
