//! Where a recording goes: a file, a running viewer, or a viewer started for it.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::SinkError;

/// Default address of a viewer started with plain `rerun` (its gRPC proxy).
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";
/// Environment variable naming the viewer binary for `spawn` (checked before `PATH`).
pub const RERUN_BIN_ENV: &str = "SM_RERUN_BIN";
/// The SDK version this crate is pinned to; a spawned viewer of another version may refuse
/// or misread the stream, so a mismatch is warned about.
pub const SDK_VERSION: &str = "0.36.3";

/// How the sink delivers the recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SinkMode {
    /// Write an `.rrd` file (with footer) at `path`.
    Save {
        /// Target file; its parent directory is created.
        path: PathBuf,
    },
    /// Stream to an already running viewer at a `rerun+http://HOST:PORT/proxy` address.
    Connect {
        /// Viewer address.
        url: String,
    },
    /// Start a viewer (or reuse one listening on `port`) and stream to it.
    Spawn {
        /// Viewer binary; `None` = `$SM_RERUN_BIN`, then `rerun` on `PATH`.
        executable: Option<PathBuf>,
        /// Port the viewer listens on.
        port: u16,
    },
}

impl SinkMode {
    /// Builds a mode from a graph's parameters: `mode` is `save`, `connect` or `spawn`;
    /// `target` is the file (save, required), the address (connect, default
    /// [`DEFAULT_CONNECT_URL`]) or the viewer binary (spawn, optional).
    pub fn from_params(mode: &str, target: Option<&str>) -> Result<Self, SinkError> {
        let target = target.map(str::trim).filter(|t| !t.is_empty());
        match mode.trim() {
            "save" => match target {
                Some(path) => Ok(SinkMode::Save {
                    path: PathBuf::from(path),
                }),
                None => Err(SinkError::Mode("`save` needs a file path".into())),
            },
            "connect" => {
                let url = target.unwrap_or(DEFAULT_CONNECT_URL).to_owned();
                if !url.starts_with("rerun+http://") && !url.starts_with("rerun+https://") {
                    return Err(SinkError::Mode(format!(
                        "`connect` needs an address like {DEFAULT_CONNECT_URL}, got {url:?}"
                    )));
                }
                Ok(SinkMode::Connect { url })
            }
            "spawn" => Ok(SinkMode::Spawn {
                executable: target.map(PathBuf::from),
                port: rerun::DEFAULT_SERVER_PORT,
            }),
            other => Err(SinkError::Mode(format!(
                "unknown mode {other:?} (expected save, connect or spawn)"
            ))),
        }
    }
}

impl FromStr for SinkMode {
    type Err = SinkError;

    /// `save:PATH`, `connect[:URL]`, `spawn[:BINARY]`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.split_once(':') {
            Some((mode, target)) => SinkMode::from_params(mode, Some(target)),
            None => SinkMode::from_params(s, None),
        }
    }
}

/// Finds the viewer binary for `spawn`: the explicit path, then `$SM_RERUN_BIN`, then
/// `rerun` on `PATH`. Done here rather than left to the SDK so that a missing viewer is a
/// clear [`SinkError::ViewerNotInstalled`] before anything is started.
pub fn find_viewer(explicit: Option<&Path>) -> Result<PathBuf, SinkError> {
    if let Some(path) = explicit {
        return if is_executable(path) {
            Ok(path.to_path_buf())
        } else {
            Err(SinkError::ViewerNotInstalled {
                searched: format!("{} does not exist or is not executable", path.display()),
            })
        };
    }
    let mut searched = Vec::new();
    if let Some(from_env) = std::env::var_os(RERUN_BIN_ENV) {
        let path = PathBuf::from(from_env);
        if is_executable(&path) {
            return Ok(path);
        }
        searched.push(format!("${RERUN_BIN_ENV}={}", path.display()));
    }
    if let Some(dirs) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&dirs) {
            let candidate = dir.join("rerun");
            if is_executable(&candidate) {
                return Ok(candidate);
            }
        }
    }
    searched.push("`rerun` on PATH".into());
    Err(SinkError::ViewerNotInstalled {
        searched: searched.join(", "),
    })
}

fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The viewer's `--version` line, when it runs.
pub fn viewer_version(executable: &Path) -> Option<String> {
    let out = std::process::Command::new(executable)
        .arg("--version")
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines().next().map(str::to_owned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_modes() {
        assert_eq!(
            "save:/tmp/x.rrd".parse::<SinkMode>().ok(),
            Some(SinkMode::Save {
                path: "/tmp/x.rrd".into()
            })
        );
        assert_eq!(
            SinkMode::from_params("connect", None).ok(),
            Some(SinkMode::Connect {
                url: DEFAULT_CONNECT_URL.into()
            })
        );
        assert_eq!(
            "connect:rerun+http://10.0.0.2:9000/proxy"
                .parse::<SinkMode>()
                .ok(),
            Some(SinkMode::Connect {
                url: "rerun+http://10.0.0.2:9000/proxy".into()
            })
        );
        assert!(matches!(
            "spawn".parse::<SinkMode>(),
            Ok(SinkMode::Spawn {
                executable: None,
                ..
            })
        ));
        assert!(matches!(
            "save".parse::<SinkMode>(),
            Err(SinkError::Mode(_))
        ));
        assert!(matches!(
            "connect:http://x".parse::<SinkMode>(),
            Err(SinkError::Mode(_))
        ));
        assert!(matches!(
            "print".parse::<SinkMode>(),
            Err(SinkError::Mode(_))
        ));
    }

    #[test]
    fn missing_viewer_is_a_clear_error() {
        let err = find_viewer(Some(Path::new("/nonexistent/rerun"))).err();
        let text = err.map(|e| e.to_string()).unwrap_or_default();
        assert!(
            text.contains("not installed") && text.contains("tools/fetch-rerun.sh"),
            "{text}"
        );
    }
}
