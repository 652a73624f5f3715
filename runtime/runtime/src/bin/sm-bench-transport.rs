//! `sm-bench-transport [--json] [--sizes 8,4096,...] [--scale F]`: iceoryx2 zero-copy vs
//! Unix-socket copy, producer and consumer in two processes (`smrun bench transport`
//! calls this). The same binary is its own consumer (`--consumer ...`, internal).

use std::process::ExitCode;

use anyhow::{bail, Context};
use sm_runtime::bench::{run_consumer, run_transport_bench, ConsumerArgs, DEFAULT_SIZES};

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sm-bench-transport: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut json = false;
    let mut sizes: Vec<usize> = DEFAULT_SIZES.to_vec();
    let mut scale = 1.0;
    let mut consumer: Option<ConsumerArgs> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .cloned()
                .with_context(|| format!("{name} needs a value"))
        };
        match a.as_str() {
            "--json" => json = true,
            "--sizes" => {
                sizes = sm_measure::parse_sizes(&value("--sizes")?).map_err(anyhow::Error::msg)?
            }
            "--scale" => scale = value("--scale")?.parse().context("bad --scale")?,
            "--consumer" => {
                consumer.get_or_insert_with(Default::default).mode = value("--consumer")?
            }
            "--size" => {
                consumer.get_or_insert_with(Default::default).size = value("--size")?.parse()?
            }
            "--iters" => {
                consumer.get_or_insert_with(Default::default).iters = value("--iters")?.parse()?
            }
            "--prefix" => consumer.get_or_insert_with(Default::default).prefix = value("--prefix")?,
            "--socket" => {
                consumer.get_or_insert_with(Default::default).socket = value("--socket")?.into()
            }
            "--result" => {
                consumer.get_or_insert_with(Default::default).result = value("--result")?.into()
            }
            "-h" | "--help" => {
                println!("usage: sm-bench-transport [--json] [--sizes 8,4096,...] [--scale F]");
                return Ok(());
            }
            other => bail!("unexpected argument '{other}'"),
        }
    }
    if let Some(c) = consumer {
        return run_consumer(&c).context("consumer");
    }
    let exe = std::env::current_exe().context("locating own executable")?;
    let report = run_transport_bench(&exe, &sizes, scale)?;
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{:>10} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
            "bytes", "zc_p50_us", "zc_p99_us", "copy_p50_us", "copy_p99_us", "zc_MB/s", "copy_MB/s"
        );
        for s in &report.sizes {
            println!(
                "{:>10} {:>12.1} {:>12.1} {:>12.1} {:>12.1} {:>12.0} {:>12.0}",
                s.bytes,
                s.zero_copy_p50_us,
                s.zero_copy_p99_us,
                s.copy_p50_us,
                s.copy_p99_us,
                s.zero_copy_mb_per_s,
                s.copy_mb_per_s
            );
        }
    }
    Ok(())
}
