//! One bridge's life: join the other hosts, carry the streams, end with them.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use sm_graph::{BridgeParams, NodeConfig};
use sm_runtime::signal::{request_stop, stop_requested};
use sm_zenoh::{LinkConfig, Mode, ZenohLink};

use crate::egress::Egress;
use crate::error::BridgeError;
use crate::hosts::{HostWatch, Status};
use crate::ingress::Ingress;
use crate::service::{Answering, Asking};

/// The share of the connect timeout the other hosts have to join.
const JOIN_SHARE: f64 = 0.8;
/// How often the main loop looks at the other hosts and the streams.
const TICK: Duration = Duration::from_millis(20);
/// How long a failing bridge waits for its supervisor's stop note: when its own error is a
/// consequence of a local node's failure (a stream that ended without its end), the note
/// names that node, which is what the other hosts should be told.
const NOTE_WAIT: Duration = Duration::from_millis(1500);
/// How long a bridge stopped with its failed run listens for another host's failure, which
/// would explain the local one.
const PEER_FAILURE_WAIT: Duration = Duration::from_secs(1);
/// How long the link's close may take before the bridge exits without it.
const CLOSE_WAIT: Duration = Duration::from_millis(300);
/// Time for the last status to leave before the link closes.
const FLUSH: Duration = Duration::from_millis(100);

/// Runs the bridge of `config` until its host's graph and every other host's have ended.
pub fn run(config: &NodeConfig) -> Result<(), BridgeError> {
    let params: BridgeParams = serde_json::from_value(config.params.clone())
        .map_err(|e| BridgeError::Params(e.to_string()))?;
    let link_config = LinkConfig {
        mode: Mode::Peer,
        listen: params.listen.clone(),
        connect: params.connect.clone(),
    };
    let endpoints = format!(
        "listens on [{}], connects to [{}]",
        params.listen.join(", "),
        params.connect.join(", ")
    );
    let link = ZenohLink::open(&link_config)
        .map_err(BridgeError::zenoh("(link)"))
        .inspect_err(|e| report(config, e))?;
    let mut watch = HostWatch::new(&link, &params.key_prefix, &params.host, &params.peers)
        .inspect_err(|e| report(config, e))?;
    let timeout = sm_runtime::iox::connect_timeout();
    // Sooner than the local ports give up on their peers, so that a host that never came
    // is named as the cause, not the local nodes left waiting for its streams.
    let result = watch
        .wait_joined(timeout.mul_f64(JOIN_SHARE), &endpoints)
        .and_then(|()| carry(config, &params, &link, &mut watch, timeout));
    let outcome = match result {
        Ok(()) => Ok(()),
        Err(BridgeError::Stopped) => end(config, &mut watch),
        Err(e) => {
            // Said before anything else: the supervisor takes the node that says first for
            // the cause.
            report(config, &e);
            request_stop();
            let reason = if e.is_peer() {
                e.to_string()
            } else {
                wait_for_note(config).unwrap_or_else(|| e.to_string())
            };
            let _ = watch.announce(&Status::Failed { reason });
            Err(e)
        }
    };
    std::thread::sleep(FLUSH);
    drop(watch);
    close_within(link, CLOSE_WAIT);
    outcome
}

/// Logs the bridge's failure (the binary maps it to the exit code only).
fn report(config: &NodeConfig, e: &BridgeError) {
    tracing::error!("node '{}' failed: {e}", config.id);
}

/// Closes the link, waiting at most `limit`: a graceful close waits on every peer, and a
/// peer that hangs would hold this host's failure report back by seconds.
fn close_within(link: ZenohLink, limit: Duration) {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = link.close();
        let _ = tx.send(());
    });
    let _ = rx.recv_timeout(limit);
}

/// Carries every stream on a thread of its own (one stream waiting on its consumers never
/// holds back another) until SIGTERM, watching the other hosts meanwhile.
fn carry(
    config: &NodeConfig,
    params: &BridgeParams,
    link: &ZenohLink,
    watch: &mut HostWatch<'_>,
    timeout: Duration,
) -> Result<(), BridgeError> {
    let (done_tx, done_rx) = mpsc::channel::<(String, Result<u64, BridgeError>)>();
    std::thread::scope(|scope| {
        for (name, wire) in &config.inputs {
            let readers = params.readers.get(name).map(Vec::as_slice).unwrap_or(&[]);
            let tx = done_tx.clone();
            if wire.service_port {
                let answering = Answering {
                    link,
                    key_prefix: &params.key_prefix,
                    host: &params.host,
                    name,
                    wire,
                    client_hosts: readers,
                    iceoryx_prefix: &config.iceoryx_prefix,
                };
                scope.spawn(move || {
                    let _ = tx.send((name.clone(), answering.run()));
                });
                continue;
            }
            let egress = Egress {
                link,
                key_prefix: &params.key_prefix,
                name,
                wire,
                readers,
                iceoryx_prefix: &config.iceoryx_prefix,
                connect_timeout: timeout,
            };
            scope.spawn(move || {
                let _ = tx.send((name.clone(), egress.run()));
            });
        }
        for (name, wire) in &config.outputs {
            let writer = params.writers.get(name).map(String::as_str).unwrap_or("?");
            let tx = done_tx.clone();
            if wire.service_port {
                let asking = Asking {
                    link,
                    key_prefix: &params.key_prefix,
                    name,
                    server_host: writer,
                    wire,
                    iceoryx_prefix: &config.iceoryx_prefix,
                    connect_timeout: timeout,
                };
                scope.spawn(move || {
                    let _ = tx.send((name.clone(), asking.run()));
                });
                continue;
            }
            let ingress = Ingress {
                link,
                key_prefix: &params.key_prefix,
                host: &params.host,
                name,
                writer,
                wire,
                iceoryx_prefix: &config.iceoryx_prefix,
                connect_timeout: timeout,
            };
            scope.spawn(move || {
                let _ = tx.send((name.clone(), ingress.run()));
            });
        }
        drop(done_tx);
        let result = watch_until_stopped(config, watch, &done_rx);
        if result.is_err() {
            // The streams' waits all look at the stop flag: the scope ends promptly.
            request_stop();
        }
        result
    })
}

/// Until SIGTERM, or until the supervisor's stop note says this host's graph failed (it
/// is written before the nodes are signalled, and the bridge may be signalled last): the
/// other hosts hear of it at once.
fn watch_until_stopped(
    config: &NodeConfig,
    watch: &mut HostWatch<'_>,
    done: &mpsc::Receiver<(String, Result<u64, BridgeError>)>,
) -> Result<(), BridgeError> {
    let note = config.stop_note_path();
    loop {
        watch.poll()?;
        while let Ok((name, result)) = done.try_recv() {
            match result {
                Ok(messages) => tracing::debug!(stream = %name, messages, "stream carried"),
                Err(e) => return Err(e),
            }
        }
        if stop_requested() || note.exists() {
            return Err(BridgeError::Stopped);
        }
        std::thread::sleep(TICK);
    }
}

/// SIGTERM or the stop note: the supervisor either released this companion (every local node ended well:
/// say done, then wait for the others to finish) or is stopping a failed run: say why, and
/// fail in turn if another host's failure turns up meanwhile, since a local node that
/// failed may only have been starved by it (that host is then named as the cause).
fn end(config: &NodeConfig, watch: &mut HostWatch<'_>) -> Result<(), BridgeError> {
    if let Some(reason) = read_note(config) {
        watch.poll()?;
        watch.announce(&Status::Failed { reason })?;
        let start = Instant::now();
        let ours = format!("host \"{}\" ", watch.host());
        while start.elapsed() < PEER_FAILURE_WAIT {
            match watch.poll() {
                // A host that failed because of this one says so: not a cause.
                Err(BridgeError::PeerFailed { reason, .. }) if reason.starts_with(&ours) => {
                    return Ok(())
                }
                Err(e @ BridgeError::PeerFailed { .. }) => return Err(e),
                Err(_) => return Ok(()),
                Ok(()) => std::thread::sleep(TICK),
            }
        }
        return Ok(());
    }
    watch.announce(&Status::Done)?;
    while !watch.all_done() {
        watch.poll()?;
        std::thread::sleep(TICK);
    }
    Ok(())
}

fn read_note(config: &NodeConfig) -> Option<String> {
    let text = std::fs::read_to_string(config.stop_note_path()).ok()?;
    Some(text.trim().to_string())
}

fn wait_for_note(config: &NodeConfig) -> Option<String> {
    let start = Instant::now();
    loop {
        if let Some(note) = read_note(config) {
            return Some(note);
        }
        if start.elapsed() > NOTE_WAIT {
            return None;
        }
        std::thread::sleep(TICK);
    }
}
