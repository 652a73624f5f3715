//! `sm-bridge --node NODE.json`: the bridge of one host of a graph placed on several
//! (started by `smrun GRAPH --host NAME`). Exit codes: 0 done or stopped, 1 failed (the
//! other host or the stream is named), 2 bad invocation or configuration.

use std::process::ExitCode;

use sm_bridge::BridgeError;

fn main() -> ExitCode {
    init_tracing();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = match args.as_slice() {
        [flag, path] if flag == "--node" => std::path::PathBuf::from(path),
        _ => {
            eprintln!("usage: sm-bridge --node NODE.json");
            return ExitCode::from(sm_runtime::stage::EXIT_USAGE);
        }
    };
    let config = match sm_runtime::stage::read_node_config(&path) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e:#}");
            return ExitCode::from(sm_runtime::stage::EXIT_USAGE);
        }
    };
    sm_runtime::signal::install_stop_handler();
    match sm_bridge::run(&config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ BridgeError::Params(_)) => {
            tracing::error!("node '{}': {e}", config.id);
            ExitCode::from(sm_runtime::stage::EXIT_USAGE)
        }
        // Logged by the bridge as it happened.
        Err(_) => ExitCode::from(sm_runtime::stage::EXIT_FAILURE),
    }
}

/// As the stages log, less one line Zenoh writes at ERROR level whenever a message arrives
/// for a receiver the bridge has dropped because it was done with it: the supervisor takes
/// a node's first error line for the time it failed.
fn init_tracing() {
    let quiet = "zenoh::api::handlers::fifo=off"
        .parse()
        .expect("a valid directive");
    sm_runtime::stage::init_tracing_with(&[quiet]);
}
