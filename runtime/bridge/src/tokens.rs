//! Liveliness tokens that say a host is ready for a stream or a service, and the other
//! Zenoh declarations the bridge makes.

use std::time::{Duration, Instant};

use sm_runtime::signal::stop_requested;
use sm_zenoh::ZenohLink;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::Wait;

use crate::error::BridgeError;

/// How often a token is looked up while waiting for it.
const POLL: Duration = Duration::from_millis(20);

/// How a wait for a token ended.
pub(crate) enum Waited {
    Present,
    TimedOut(Duration),
}

/// Waits until a liveliness token of `key` is held somewhere on the link.
pub(crate) fn wait_for_token(
    link: &ZenohLink,
    key: &str,
    timeout: Duration,
) -> Result<Waited, BridgeError> {
    let start = Instant::now();
    loop {
        if stop_requested() {
            return Err(BridgeError::Stopped);
        }
        if alive(link, key)? {
            return Ok(Waited::Present);
        }
        if start.elapsed() > timeout {
            return Ok(Waited::TimedOut(start.elapsed()));
        }
        std::thread::sleep(POLL);
    }
}

/// True when a liveliness token of `key` is held somewhere on the link now.
fn alive(link: &ZenohLink, key: &str) -> Result<bool, BridgeError> {
    let replies = link
        .session()
        .liveliness()
        .get(key)
        .timeout(Duration::from_millis(500))
        .wait()
        .map_err(|source| BridgeError::Link {
            what: format!("looking up {key}"),
            source,
        })?;
    // Every reply is taken: a receiver dropped while replies still come makes Zenoh log
    // an error for each.
    Ok(replies.into_iter().filter(|r| r.result().is_ok()).count() > 0)
}

/// Declares the liveliness token `key` (held until dropped).
pub(crate) fn declare_token(link: &ZenohLink, key: &str) -> Result<LivelinessToken, BridgeError> {
    link.session()
        .liveliness()
        .declare_token(key.to_string())
        .wait()
        .map_err(|source| BridgeError::Link {
            what: format!("declaring {key}"),
            source,
        })
}

/// Declares a queryable of `key` whose queries wait in a queue of their own.
pub(crate) fn declare_queryable(
    link: &ZenohLink,
    key: &str,
) -> Result<Queryable<FifoChannelHandler<Query>>, BridgeError> {
    link.session()
        .declare_queryable(key.to_string())
        .with(zenoh::handlers::FifoChannel::new(16))
        .wait()
        .map_err(|source| BridgeError::Link {
            what: format!("declaring {key}"),
            source,
        })
}
