//! Process entry of `vlm.llama`: a graph stage (`--node PATH`, started by smrun), or
//! `sm-vlm-llama ask ...` to answer one question over a saved memory.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "sm-vlm-llama",
    about = "vlm.llama: an embedded llama.cpp answerer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Answer one question over a saved memory.json (prints what `smrun ask` prints).
    Ask(sm_vlm_llama::stage::AskArgs),
}

fn main() -> ExitCode {
    if std::env::args_os().nth(1).is_some_and(|a| a == "ask") {
        let Command::Ask(args) = Cli::parse().command;
        // stdout carries the answer; logs (RUST_LOG, default warnings only) go to stderr.
        let filter = tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_ansi(false)
            .with_target(false)
            .init();
        return match sm_vlm_llama::stage::ask(&args) {
            Ok(line) => {
                println!("{line}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("sm-vlm-llama ask: {e:#}");
                ExitCode::FAILURE
            }
        };
    }
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_vlm_llama::stage::Llama>(
        sm_vlm_llama::stage::KIND,
    )])
}
