//! Which hosts of the graph are up, and how each one's graph ended.
//!
//! Every bridge holds a liveliness token `<prefix>/host/<host>` for as long as its process
//! lives (Zenoh withdraws it when the process dies or its link breaks) and, when its host's
//! graph has ended, puts a [`Status`] on `<prefix>/status/<host>`. A host whose token goes
//! before its status said it finished has died; a status that says failed carries the
//! reason, which the other hosts repeat.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use sm_runtime::signal::stop_requested;
use sm_zenoh::ZenohLink;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::error::BridgeError;
use crate::keys;

/// How long a host whose token went is given for its status to arrive before it is taken
/// for dead.
const LAST_WORD_WAIT: Duration = Duration::from_millis(300);

/// How a host's graph ended, as it tells the others.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "lowercase", deny_unknown_fields)]
pub enum Status {
    /// Every node of the host ended well.
    Done,
    /// The host's graph stopped; `reason` is its supervisor's.
    Failed { reason: String },
}

/// The bridge's view of the other hosts.
pub struct HostWatch<'a> {
    link: &'a ZenohLink,
    prefix: String,
    host: String,
    peers: Vec<String>,
    _token: LivelinessToken,
    liveliness: Subscriber<FifoChannelHandler<Sample>>,
    statuses: Subscriber<FifoChannelHandler<Sample>>,
    alive: BTreeSet<String>,
    done: BTreeSet<String>,
    /// Peers whose token went before they said they finished, and when.
    left: BTreeMap<String, Instant>,
}

impl<'a> HostWatch<'a> {
    /// Declares this host's token and starts watching `peers`.
    pub fn new(
        link: &'a ZenohLink,
        prefix: &str,
        host: &str,
        peers: &[String],
    ) -> Result<Self, BridgeError> {
        let zenoh = link.session();
        let declare = |what: String| move |source| BridgeError::Link { what, source };
        let statuses = zenoh
            .declare_subscriber(keys::all_statuses(prefix))
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(declare(format!("watching {}", keys::all_statuses(prefix))))?;
        let liveliness = zenoh
            .liveliness()
            .declare_subscriber(keys::all_hosts(prefix))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(declare(format!("watching {}", keys::all_hosts(prefix))))?;
        let token = zenoh
            .liveliness()
            .declare_token(keys::host(prefix, host))
            .wait()
            .map_err(declare(format!("declaring {}", keys::host(prefix, host))))?;
        Ok(HostWatch {
            link,
            prefix: prefix.to_string(),
            host: host.to_string(),
            peers: peers.to_vec(),
            _token: token,
            liveliness,
            statuses,
            alive: BTreeSet::new(),
            done: BTreeSet::new(),
            left: BTreeMap::new(),
        })
    }

    /// Takes in what arrived: a peer that failed, or that left before it said it finished,
    /// is an error naming it.
    pub fn poll(&mut self) -> Result<(), BridgeError> {
        while let Ok(Some(sample)) = self.statuses.try_recv() {
            let host = keys::last_chunk(sample.key_expr().as_str()).to_string();
            if host == self.host {
                continue;
            }
            let bytes = sample.payload().to_bytes();
            match serde_json::from_slice::<Status>(&bytes) {
                Ok(Status::Done) => {
                    self.done.insert(host);
                }
                Ok(Status::Failed { reason }) => {
                    return Err(BridgeError::PeerFailed { host, reason });
                }
                Err(e) => tracing::warn!(%host, "unreadable host status: {e}"),
            }
        }
        while let Ok(Some(sample)) = self.liveliness.try_recv() {
            let host = keys::last_chunk(sample.key_expr().as_str()).to_string();
            if !self.peers.contains(&host) {
                continue;
            }
            match sample.kind() {
                SampleKind::Put => {
                    self.alive.insert(host);
                }
                SampleKind::Delete => {
                    self.alive.remove(&host);
                    self.left.entry(host).or_insert_with(Instant::now);
                }
            }
        }
        // A status and a token travel apart: a host that failed may be seen leaving just
        // before its reason arrives, which is worth the wait.
        for (host, since) in &self.left {
            if !self.done.contains(host) && since.elapsed() >= LAST_WORD_WAIT {
                return Err(BridgeError::PeerLeft { host: host.clone() });
            }
        }
        Ok(())
    }

    /// Waits until every peer's token is there.
    pub fn wait_joined(&mut self, timeout: Duration, endpoints: &str) -> Result<(), BridgeError> {
        let start = Instant::now();
        loop {
            self.poll()?;
            let missing: Vec<String> = self
                .peers
                .iter()
                .filter(|p| !self.alive.contains(*p))
                .map(|p| format!("\"{p}\""))
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            if start.elapsed() > timeout {
                return Err(BridgeError::PeersAbsent {
                    hosts: missing.join(", "),
                    host: self.host.clone(),
                    endpoints: endpoints.to_string(),
                    waited: start.elapsed(),
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// This host.
    pub fn host(&self) -> &str {
        &self.host
    }

    /// True once every peer said it finished.
    pub fn all_done(&self) -> bool {
        self.peers.iter().all(|p| self.done.contains(p))
    }

    /// Tells the other hosts how this host's graph ended.
    pub fn announce(&self, status: &Status) -> Result<(), BridgeError> {
        let key = keys::status(&self.prefix, &self.host);
        let payload = serde_json::to_vec(status).unwrap_or_default();
        self.link
            .session()
            .put(key.clone(), payload)
            .congestion_control(CongestionControl::Block)
            // Ahead of the streams' data in the link's queues: a host's last word must not
            // wait behind frames, or the other hosts see its token go first.
            .priority(Priority::InteractiveHigh)
            .wait()
            .map_err(|source| BridgeError::Link {
                what: format!("putting {key}"),
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_read_back_as_written() {
        let failed = Status::Failed {
            reason: "node `detect` failed".into(),
        };
        let json = serde_json::to_string(&failed).unwrap();
        assert_eq!(
            json,
            r#"{"state":"failed","reason":"node `detect` failed"}"#
        );
        assert_eq!(serde_json::from_str::<Status>(&json).unwrap(), failed);
        assert_eq!(
            serde_json::from_str::<Status>(r#"{"state":"done"}"#).unwrap(),
            Status::Done
        );
    }
}
