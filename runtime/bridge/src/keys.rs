//! Zenoh key expressions of a graph across hosts, all under `sm/<graph>`.

/// A stream of producer `node/port`: `<prefix>/stream/<node>/<port>`.
pub fn stream(prefix: &str, name: &str) -> String {
    format!("{prefix}/stream/{name}")
}

/// The queries of service `node/port`: `<prefix>/service/<node>/<port>`.
pub fn service(prefix: &str, name: &str) -> String {
    format!("{prefix}/service/{name}")
}

/// The fetches of a bounded frame store `node/port` sent back to its source's host.
pub fn fetch(prefix: &str, name: &str) -> String {
    format!("{prefix}/fetch/{name}")
}

/// The liveliness token a host holds once it listens to stream `name` (its ingress) or
/// answers service `name` (the server's host).
pub fn ready(prefix: &str, host: &str, name: &str) -> String {
    format!("{prefix}/ready/{host}/{name}")
}

/// The liveliness token of a host's bridge.
pub fn host(prefix: &str, host: &str) -> String {
    format!("{prefix}/host/{host}")
}

/// Every host's liveliness token.
pub fn all_hosts(prefix: &str) -> String {
    format!("{prefix}/host/*")
}

/// Where a host says how its graph ended.
pub fn status(prefix: &str, host: &str) -> String {
    format!("{prefix}/status/{host}")
}

/// Every host's status.
pub fn all_statuses(prefix: &str) -> String {
    format!("{prefix}/status/*")
}

/// The last chunk of a key expression (a host name in the keys above).
pub fn last_chunk(key: &str) -> &str {
    key.rsplit('/').next().unwrap_or(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_nest_under_the_graph_prefix() {
        let p = "sm/demo";
        assert_eq!(stream(p, "source/frames"), "sm/demo/stream/source/frames");
        assert_eq!(
            ready(p, "gpu", "source/frames"),
            "sm/demo/ready/gpu/source/frames"
        );
        assert_eq!(host(p, "gpu"), "sm/demo/host/gpu");
        assert_eq!(last_chunk(&host(p, "gpu")), "gpu");
        assert_eq!(last_chunk(&status(p, "walk")), "walk");
        assert_eq!(all_statuses(p), "sm/demo/status/*");
        assert_eq!(all_hosts(p), "sm/demo/host/*");
    }
}
