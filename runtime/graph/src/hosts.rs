//! Where nodes run: a graph may place nodes on several hosts.
//!
//! ```toml
//! [hosts.gpu]
//! listen = ["tcp/0.0.0.0:7447"]
//!
//! [hosts.robot]
//! connect = ["tcp/10.0.0.2:7447"]
//!
//! [[node]]
//! id = "detect"
//! kind = "detect.centernet"
//! host = "gpu"
//! ```
//!
//! A node without `host` runs on [`LOCAL_HOST`], the host of the `smrun` started without
//! `--host`. Edges within a host stay zero-copy shared memory; an edge between hosts (a
//! stream, or a request/response service) is carried over the network by each host's
//! bridge, so the checks here are what such an edge needs: both hosts declared, and one of
//! them reachable by the other.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::diagnose::{did_you_mean, valid_id, Ctx};

/// The host of the nodes that name none.
pub const LOCAL_HOST: &str = "local";

/// A host's network endpoints, as Zenoh locators (`tcp/ADDRESS:PORT`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Host {
    /// Where this host's `smrun` accepts the other hosts.
    pub listen: Vec<String>,
    /// Where this host's `smrun` reaches the other hosts.
    pub connect: Vec<String>,
}

/// A `[hosts.NAME]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct HostRepr {
    #[serde(default)]
    listen: Vec<Spanned<String>>,
    #[serde(default)]
    connect: Vec<Spanned<String>>,
}

/// One input wire as the hosts check sees it.
pub(crate) struct Wire<'a> {
    pub consumer: &'a str,
    pub input: &'a str,
    pub producer: &'a str,
    pub output: &'a str,
    /// Byte offset of the wire's text in the file.
    pub at: usize,
}

/// Checks the `[hosts]` tables and every node's `host`; returns the hosts (with
/// [`LOCAL_HOST`], declared or not) and each node's host.
pub(crate) fn check_hosts(
    ctx: &mut Ctx,
    declared: &BTreeMap<Spanned<String>, Spanned<HostRepr>>,
    placement: &[(&str, Option<&Spanned<String>>)],
    wires: &[Wire<'_>],
) -> (BTreeMap<String, Host>, BTreeMap<String, String>) {
    let mut hosts = BTreeMap::new();
    for (name, repr) in declared {
        if !valid_id(name.get_ref()) {
            ctx.at(
                name.span().start,
                format!(
                    "invalid host name \"{}\"; expected letters, digits, '_' or '-', starting with a letter",
                    name.get_ref()
                ),
            );
        }
        let repr = repr.get_ref();
        for endpoint in repr.listen.iter().chain(&repr.connect) {
            if let Err(why) = check_endpoint(endpoint.get_ref()) {
                ctx.at(endpoint.span().start, why);
            }
        }
        let strings = |v: &[Spanned<String>]| v.iter().map(|s| s.get_ref().clone()).collect();
        hosts.insert(
            name.get_ref().clone(),
            Host {
                listen: strings(&repr.listen),
                connect: strings(&repr.connect),
            },
        );
    }
    hosts.entry(LOCAL_HOST.to_string()).or_default();
    let mut host_of = BTreeMap::new();
    for (id, host) in placement {
        let name = host.map_or(LOCAL_HOST, |h| h.get_ref().as_str());
        if let Some(h) = host.filter(|h| !hosts.contains_key(h.get_ref())) {
            let hint = did_you_mean(h.get_ref(), hosts.keys().map(String::as_str));
            let names: Vec<&str> = hosts.keys().map(String::as_str).collect();
            ctx.at(
                h.span().start,
                format!(
                    "node \"{id}\" is placed on unknown host \"{}\"{hint}; declare it as a [hosts.{}] table, or use one of: {}",
                    h.get_ref(),
                    h.get_ref(),
                    names.join(", ")
                ),
            );
        }
        host_of.insert(id.to_string(), name.to_string());
    }
    for w in wires {
        check_crossing(ctx, w, &hosts, &host_of);
    }
    (hosts, host_of)
}

/// One of the two hosts of an edge between hosts must reach the other.
fn check_crossing(
    ctx: &mut Ctx,
    w: &Wire<'_>,
    hosts: &BTreeMap<String, Host>,
    host_of: &BTreeMap<String, String>,
) {
    let (Some(from), Some(to)) = (host_of.get(w.producer), host_of.get(w.consumer)) else {
        return;
    };
    if from == to {
        return;
    }
    let edge = format!(
        "input \"{}\" of node \"{}\" (on host \"{to}\") reads \"{}/{}\" on host \"{from}\"",
        w.input, w.consumer, w.producer, w.output
    );
    let (Some(a), Some(b)) = (hosts.get(from), hosts.get(to)) else {
        return;
    };
    let reaches = |x: &Host, y: &Host| !x.connect.is_empty() && !y.listen.is_empty();
    if !reaches(a, b) && !reaches(b, a) {
        ctx.at(
            w.at,
            format!(
                "{edge}, but neither host reaches the other: give one of them `listen = [\"tcp/ADDRESS:PORT\"]` and the other `connect = [...]`"
            ),
        );
    }
}

/// A Zenoh TCP locator: `tcp/ADDRESS:PORT` (an IPv6 address in brackets).
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let expected = "expected \"tcp/ADDRESS:PORT\", e.g. \"tcp/10.0.0.2:7447\"";
    let Some(address) = endpoint.strip_prefix("tcp/") else {
        return Err(format!(
            "endpoint \"{endpoint}\" is not supported; {expected}"
        ));
    };
    let port = address
        .rsplit_once(':')
        .filter(|(host, _)| !host.is_empty())
        .and_then(|(_, port)| port.parse::<u16>().ok());
    match port {
        Some(_) => Ok(()),
        None => Err(format!(
            "endpoint \"{endpoint}\" has no valid address and port; {expected}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_tcp_locators_with_a_port() {
        assert_eq!(check_endpoint("tcp/10.0.0.2:7447"), Ok(()));
        assert_eq!(check_endpoint("tcp/[::1]:7447"), Ok(()));
        assert_eq!(check_endpoint("tcp/robot.local:1"), Ok(()));
        assert_eq!(
            check_endpoint("udp/10.0.0.2:7447").unwrap_err(),
            "endpoint \"udp/10.0.0.2:7447\" is not supported; expected \"tcp/ADDRESS:PORT\", e.g. \"tcp/10.0.0.2:7447\""
        );
        for bad in ["tcp/10.0.0.2", "tcp/:7447", "tcp/10.0.0.2:99999"] {
            assert_eq!(
                check_endpoint(bad).unwrap_err(),
                format!("endpoint \"{bad}\" has no valid address and port; expected \"tcp/ADDRESS:PORT\", e.g. \"tcp/10.0.0.2:7447\"")
            );
        }
    }
}
