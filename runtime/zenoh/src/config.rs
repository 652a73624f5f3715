//! Which endpoints a Zenoh link listens on and connects to, turned into a Zenoh `Config`.
//!
//! Only TCP is compiled in (the other transports would add QUIC/TLS stacks to every build),
//! and discovery is off: a graph names the endpoints of its edges, so a link never dials
//! an address it was not given. Zenoh's defaults would otherwise listen on every interface
//! (`tcp/[::]:0` in peer mode), announce itself by UDP multicast and pass the addresses it
//! learns on to its peers (gossip).

use serde::{Deserialize, Serialize};

use crate::error::ZenohError;

/// How a link joins the others.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Talks to the peers it connects to or that connect to it; no router needed.
    #[default]
    Peer,
    /// Reaches the others through the one peer or router it connects to.
    Client,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// The endpoints of one link, e.g. `tcp/127.0.0.1:7447`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkConfig {
    pub mode: Mode,
    /// Endpoints this link accepts connections on (none: it only connects).
    pub listen: Vec<String>,
    /// Endpoints of other peers to connect to.
    pub connect: Vec<String>,
}

impl LinkConfig {
    /// A peer listening on `endpoint`.
    pub fn listen_on(endpoint: impl Into<String>) -> Self {
        LinkConfig {
            mode: Mode::Peer,
            listen: vec![endpoint.into()],
            connect: Vec::new(),
        }
    }

    /// A peer connecting to `endpoint` and listening nowhere.
    pub fn connect_to(endpoint: impl Into<String>) -> Self {
        LinkConfig {
            mode: Mode::Peer,
            listen: Vec::new(),
            connect: vec![endpoint.into()],
        }
    }

    /// Checks the endpoints and builds the Zenoh configuration.
    pub fn to_zenoh(&self) -> Result<zenoh::Config, ZenohError> {
        for e in self.listen.iter().chain(&self.connect) {
            check_endpoint(e)?;
        }
        if self.mode == Mode::Client && self.connect.is_empty() {
            return Err(ZenohError::Config(
                "client mode needs at least one connect endpoint".into(),
            ));
        }
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(ZenohError::Config(
                "neither listen nor connect endpoints: the link could reach no one".into(),
            ));
        }
        let mut config = zenoh::Config::default();
        let mode = format!("\"{}\"", self.mode.as_str());
        let listen = json_list(&self.listen)?;
        let connect = json_list(&self.connect)?;
        for (key, value) in [
            ("mode", mode.as_str()),
            ("listen/endpoints", listen.as_str()),
            ("connect/endpoints", connect.as_str()),
            ("scouting/multicast/enabled", "false"),
            ("scouting/gossip/enabled", "false"),
            // A frame of several MiB leaves as hundreds of 64 KiB batches; with Zenoh's default
            // of 2 batches in the data queue the sender waits for the link's writer whenever
            // two are queued. 16 (the most allowed, 1 MiB per link) gave 1.1-5.5x (median 1.6x) the
            // burst throughput at 400 KiB to 32 MiB on TCP loopback (docs/RESULTS.md).
            ("transport/link/tx/queue/size/data", "16"),
            // A host that dies without closing its TCP connection (power lost, network cut)
            // is noticed when its keep-alives stop: with a 2 s lease they go every 500 ms and
            // a link is dropped after 3.5 missed, about 1.8 s, so the other hosts can stop
            // and name it within 5 s (Zenoh's default lease of 10 s takes some 9 s).
            ("transport/link/tx/lease", "2000"),
        ] {
            config
                .insert_json5(key, value)
                .map_err(|e| ZenohError::Config(format!("setting {key} = {value}: {e}")))?;
        }
        Ok(config)
    }

    /// One line for error messages.
    pub fn describe(&self) -> String {
        format!(
            "{}, listen [{}], connect [{}]",
            self.mode.as_str(),
            self.listen.join(", "),
            self.connect.join(", ")
        )
    }
}

/// Rejects what the compiled-in transports cannot carry before Zenoh reports it less clearly.
fn check_endpoint(e: &str) -> Result<(), ZenohError> {
    match e.strip_prefix("tcp/") {
        Some(addr) if !addr.is_empty() => Ok(()),
        Some(_) => Err(ZenohError::Config(format!(
            "endpoint '{e}' has no address (expected tcp/HOST:PORT)"
        ))),
        None => Err(ZenohError::Config(format!(
            "endpoint '{e}' is not TCP (expected tcp/HOST:PORT; only TCP is built in)"
        ))),
    }
}

fn json_list(v: &[String]) -> Result<String, ZenohError> {
    serde_json::to_string(v).map_err(|e| ZenohError::Config(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peer_config_has_only_the_given_endpoints_and_no_discovery() {
        let c = LinkConfig::listen_on("tcp/127.0.0.1:7447")
            .to_zenoh()
            .unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            c.get_json("listen/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7447\"]"
        );
        assert_eq!(c.get_json("connect/endpoints").unwrap(), "[]");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert_eq!(
            c.get_json("transport/link/tx/queue/size/data").unwrap(),
            "16"
        );
        assert_eq!(c.get_json("transport/link/tx/lease").unwrap(), "2000");

        // A link that only connects listens nowhere (not on every interface).
        let c = LinkConfig::connect_to("tcp/127.0.0.1:7447")
            .to_zenoh()
            .unwrap();
        assert_eq!(c.get_json("listen/endpoints").unwrap(), "[]");
    }

    #[test]
    fn bad_configs_are_named() {
        let err = LinkConfig::listen_on("udp/127.0.0.1:1")
            .to_zenoh()
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "zenoh link configuration: endpoint 'udp/127.0.0.1:1' is not TCP (expected tcp/HOST:PORT; only TCP is built in)"
        );
        let err = LinkConfig::connect_to("tcp/").to_zenoh().unwrap_err();
        assert!(err.to_string().contains("has no address"), "{err}");
        let client = LinkConfig {
            mode: Mode::Client,
            listen: vec!["tcp/127.0.0.1:1".into()],
            connect: vec![],
        };
        assert!(client
            .to_zenoh()
            .unwrap_err()
            .to_string()
            .contains("client mode"));
        assert!(LinkConfig::default().to_zenoh().is_err());
    }
}
