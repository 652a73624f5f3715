use sm_runtime::{Meter, OutputOptions, OutputPort, Transport};
fn main() {
    for (consumers, borrowed, len, growable) in [
        (1usize, 1usize, 1_000_000usize, false),
        (3, 302, 922_112, false),
        (3, 1, 922_112, false),
        (1, 1, 1_000_000, true),
    ] {
        let prefix = format!(
            "iox2_probe_{}_{consumers}_{borrowed}_{growable}_",
            std::process::id()
        );
        let t = Transport::new(&prefix, "probe").unwrap();
        let m = Meter::new();
        let p = OutputPort::create(
            &t,
            &m,
            "x",
            "probe/x",
            consumers,
            OutputOptions {
                initial_max_len: len,
                buffer: 4,
                max_borrowed: borrowed,
                growable,
            },
        )
        .unwrap();
        let (a, r) = sm_runtime::shm_usage(&prefix);
        println!("consumers={consumers} borrowed={borrowed} len={len} growable={growable}: apparent {a} ({:.2} x chunks*len) resident {r}", a as f64 / ((consumers * (4 + borrowed) + 2) * len) as f64);
        drop(p);
        drop(t);
        sm_runtime::remove_prefix_files(&prefix).unwrap();
    }
}
