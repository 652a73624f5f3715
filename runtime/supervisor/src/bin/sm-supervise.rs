//! Runs a list of launch specs under supervision, without a graph file: a debugging aid for
//! re-running a run's nodes (`OUT/nodes/*.node.json` wrapped in specs) and the harness the
//! crate's signal tests drive as a real supervisor process.
//!
//! Usage: `sm-supervise SPECS.json --out DIR [--grace-ms N] [--timeout-ms N]`, where
//! SPECS.json is a JSON array of `LaunchSpec`. Exit code: 0 when every node exited 0, 130/143
//! when stopped by SIGINT/SIGTERM, 1 otherwise.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use sm_supervisor::{run_graph, LaunchSpec, RunOptions};

struct Args {
    specs: PathBuf,
    out: PathBuf,
    grace: Option<Duration>,
    timeout: Option<Duration>,
}

fn parse_millis(value: Option<String>, flag: &str) -> Result<Duration> {
    let text = value.with_context(|| format!("{flag} needs a value"))?;
    let ms: u64 = text
        .parse()
        .with_context(|| format!("{flag} expects milliseconds, got `{text}`"))?;
    Ok(Duration::from_millis(ms))
}

fn parse_args() -> Result<Args> {
    let mut specs = None;
    let mut out = None;
    let mut grace = None;
    let mut timeout = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = Some(PathBuf::from(args.next().context("--out needs a folder")?)),
            "--grace-ms" => grace = Some(parse_millis(args.next(), "--grace-ms")?),
            "--timeout-ms" => timeout = Some(parse_millis(args.next(), "--timeout-ms")?),
            "-h" | "--help" => {
                println!(
                    "usage: sm-supervise SPECS.json --out DIR [--grace-ms N] [--timeout-ms N]"
                );
                std::process::exit(0);
            }
            other if other.starts_with('-') => bail!("unknown option `{other}`"),
            other if specs.is_none() => specs = Some(PathBuf::from(other)),
            other => bail!("unexpected argument `{other}`"),
        }
    }
    Ok(Args {
        specs: specs.context("missing SPECS.json")?,
        out: out.context("missing --out DIR")?,
        grace,
        timeout,
    })
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => ExitCode::from(code),
        Err(err) => {
            eprintln!("sm-supervise: {err:#}");
            ExitCode::from(1)
        }
    }
}

fn run() -> Result<u8> {
    let args = parse_args()?;
    let text = std::fs::read_to_string(&args.specs)
        .with_context(|| format!("cannot read {}", args.specs.display()))?;
    let specs: Vec<LaunchSpec> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a JSON array of launch specs",
            args.specs.display()
        )
    })?;
    let mut opts = RunOptions::new(&args.out);
    if let Some(grace) = args.grace {
        opts.grace = grace;
    }
    opts.timeout = args.timeout;
    match run_graph(&specs, &opts) {
        Ok(report) => {
            println!(
                "all nodes finished; stats in {}",
                report.stats_path.display()
            );
            Ok(0)
        }
        Err(err) => {
            eprintln!("sm-supervise: {err}");
            Ok(u8::try_from(err.exit_code()).unwrap_or(1))
        }
    }
}
