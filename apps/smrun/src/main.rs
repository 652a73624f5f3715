//! `smrun`: validate, draw and run SpatialMind graphs, plus the project's tools
//! (benchmarks, scene rendering, evaluation, asking a saved memory).

mod args;
mod bench_real;
mod bench_scale;
mod clean;
mod cli;
mod eval;
mod log;
mod preflight;
mod real;
mod record;
mod registry;
mod run;
mod tools;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command};

/// A failure that has already been explained to the user, with the exit code to use.
#[derive(Debug)]
pub struct Exit {
    pub code: u8,
    pub message: String,
}

impl Exit {
    /// A usage or configuration error (exit code 2).
    pub fn usage(message: impl Into<String>) -> Self {
        Exit {
            code: 2,
            message: message.into(),
        }
    }
    /// A runtime failure (exit code 1).
    pub fn failure(message: impl Into<String>) -> Self {
        Exit {
            code: 1,
            message: message.into(),
        }
    }
}

impl From<anyhow::Error> for Exit {
    fn from(e: anyhow::Error) -> Self {
        // Each cause once: errors that print their source would otherwise repeat it.
        Exit::failure(sm_runtime::stage::chain(&e))
    }
}

/// A progress bar on a terminal (hidden otherwise).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{prefix:>10} {bar:40} {pos}/{len} {elapsed}")
    {
        bar.set_style(style);
    }
    bar.set_prefix(what.to_string());
    bar
}

fn main() -> ExitCode {
    let cli = Cli::parse_from(cli::normalise_args(std::env::args_os()));
    let result = match cli.command {
        Command::Run(args) => run::run(&args),
        Command::Check(args) => run::check(&args),
        Command::Graph(args) => run::graph(&args),
        Command::Stages(a) => {
            let registry = registry::registry();
            if a.markdown {
                print!("{}", sm_graph::describe_stages_markdown(&registry));
            } else {
                print!("{}", sm_graph::describe_stages(&registry));
            }
            Ok(())
        }
        Command::Bench(b) => cli::bench(b),
        Command::Scene(c) => tools::scene(c),
        Command::Memory(c) => tools::memory(c),
        Command::Ask(a) => tools::ask(&a),
        Command::Eval(a) => eval::eval(&a),
        Command::Clean(a) => clean::clean(&a),
        Command::Replay(a) => run::replay(&a),
        Command::Log(a) => log::log(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !e.message.is_empty() {
                eprintln!("error: {}", e.message);
            }
            ExitCode::from(e.code)
        }
    }
}
