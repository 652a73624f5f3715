//! `sm-bench-zenoh [--json] [--sizes 8,4096,...] [--scale F]`: the Zenoh transport (TCP
//! loopback, peer mode), producer and consumer in two processes (`smrun bench transport
//! --zenoh` calls this beside `sm-bench-transport`). The same binary is its own consumer
//! (`--consumer zenoh ...`, internal).

use std::process::ExitCode;

use anyhow::{bail, Context};
use sm_zenoh::bench::{run_consumer, run_zenoh_bench, ConsumerArgs, DEFAULT_SIZES};

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sm-bench-zenoh: {e:#}");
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
                let mode = value("--consumer")?;
                if mode != "zenoh" {
                    bail!("unknown consumer mode '{mode}'");
                }
                consumer.get_or_insert_with(Default::default);
            }
            "--size" => {
                consumer.get_or_insert_with(Default::default).size = value("--size")?.parse()?
            }
            "--iters" => {
                consumer.get_or_insert_with(Default::default).iters = value("--iters")?.parse()?
            }
            "--endpoint" => {
                consumer.get_or_insert_with(Default::default).endpoint = value("--endpoint")?
            }
            "--result" => {
                consumer.get_or_insert_with(Default::default).result = value("--result")?.into()
            }
            "-h" | "--help" => {
                println!("usage: sm-bench-zenoh [--json] [--sizes 8,4096,...] [--scale F]");
                return Ok(());
            }
            other => bail!("unexpected argument '{other}'"),
        }
    }
    if let Some(c) = consumer {
        return run_consumer(&c).context("consumer");
    }
    let exe = std::env::current_exe().context("locating own executable")?;
    let report = run_zenoh_bench(&exe, &sizes, scale)?;
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("transport: {}", report.transport);
        println!(
            "{:>10} {:>12} {:>12} {:>12} {:>12}",
            "bytes", "p50_us", "p99_us", "msgs/s", "MB/s"
        );
        for s in &report.sizes {
            println!(
                "{:>10} {:>12.1} {:>12.1} {:>12.0} {:>12.0}",
                s.bytes, s.p50_us, s.p99_us, s.msgs_per_s, s.mb_per_s
            );
        }
    }
    Ok(())
}
