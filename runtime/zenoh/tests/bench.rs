//! The benchmark binary end to end: it starts its consumer process, measures over TCP
//! loopback and stops by itself.

use std::process::Command;

#[test]
fn zenoh_bench_reports_every_size() {
    let out = Command::new(env!("CARGO_BIN_EXE_sm-bench-zenoh"))
        .args(["--json", "--sizes", "8,65536,1048577", "--scale", "0.01"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["transport"], "zenoh-tcp-loopback");
    let sizes = v["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 3);
    assert_eq!(sizes[2]["bytes"], 1048577);
    for s in sizes {
        for key in ["p50_us", "p99_us", "msgs_per_s", "mb_per_s"] {
            let x = s[key].as_f64().unwrap();
            assert!(x > 0.0 && x.is_finite(), "{key} = {x}");
        }
        assert!(s["p99_us"].as_f64() >= s["p50_us"].as_f64());
    }
    let iterations: Vec<u64> = sizes
        .iter()
        .map(|s| s["iterations"].as_u64().unwrap())
        .collect();
    assert_eq!(iterations, [10, 10, 5]);
}

#[test]
fn zenoh_bench_rejects_unknown_arguments() {
    let out = Command::new(env!("CARGO_BIN_EXE_sm-bench-zenoh"))
        .arg("--frobnicate")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "sm-bench-zenoh: unexpected argument '--frobnicate'"
    );
}
