//! Node output: line capture from the child's pipes, structured progress lines, and the
//! bounded tail of stderr kept for error reports.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read};
use std::sync::mpsc::Sender;
use std::thread::JoinHandle;

use serde::{Deserialize, Serialize};

use crate::event::{Event, Stream};

/// Marker that starts a structured progress line on a node's stderr.
pub const PROGRESS_MARKER: &str = "SM_PROGRESS ";

/// One line of a node's output, without its trailing newline.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine<'a> {
    pub node: &'a str,
    pub stream: Stream,
    pub line: &'a str,
}

/// A progress report from a node: `SM_PROGRESS {"stage":"sampler","done":3,"total":10}` on
/// its stderr. Parsed by the supervisor and handed to `RunOptions::on_progress` instead of
/// being printed, so that the CLI can draw progress bars.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// What is being counted (free text, e.g. `frames` or the stage name).
    pub stage: String,
    /// Units done so far.
    pub done: u64,
    /// Units in total, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total: Option<u64>,
    /// Optional short status text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
}

impl Progress {
    /// The line a node prints on stderr to report this progress.
    pub fn to_line(&self) -> String {
        // Serialising a struct of strings and integers cannot fail.
        let json = serde_json::to_string(self).unwrap_or_else(|_| String::from("{}"));
        format!("{PROGRESS_MARKER}{json}")
    }

    /// Parses a progress line; `None` when the line is not one (or is malformed, in which
    /// case the supervisor prints it like any other line rather than losing it).
    pub fn parse_line(line: &str) -> Option<Progress> {
        let json = line.strip_prefix(PROGRESS_MARKER)?;
        serde_json::from_str(json.trim()).ok()
    }
}

/// The last `capacity` lines of a stream.
#[derive(Debug, Clone)]
pub struct Tail {
    capacity: usize,
    lines: VecDeque<String>,
}

impl Tail {
    pub fn new(capacity: usize) -> Self {
        Tail {
            capacity,
            lines: VecDeque::with_capacity(capacity.min(64)),
        }
    }

    pub fn push(&mut self, line: &str) {
        if self.capacity == 0 {
            return;
        }
        if self.lines.len() == self.capacity {
            self.lines.pop_front();
        }
        self.lines.push_back(line.to_string());
    }

    pub fn lines(&self) -> Vec<String> {
        self.lines.iter().cloned().collect()
    }
}

/// Reads `pipe` line by line on its own thread and forwards each line (lossily decoded as
/// UTF-8) to the supervisor loop, then an end-of-stream event.
pub(crate) fn spawn_reader<R: Read + Send + 'static>(
    node: usize,
    stream: Stream,
    pipe: R,
    events: Sender<Event>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("sm-sup-read-{node}"))
        .spawn(move || {
            let mut reader = BufReader::new(pipe);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match reader.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        while matches!(buf.last(), Some(b'\n' | b'\r')) {
                            buf.pop();
                        }
                        let line = String::from_utf8_lossy(&buf).into_owned();
                        if events.send(Event::Line { node, stream, line }).is_err() {
                            break;
                        }
                    }
                }
            }
            let _ = events.send(Event::Eof { node });
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_round_trip_and_reject_other_text() {
        let p = Progress {
            stage: "frames".into(),
            done: 3,
            total: Some(10),
            message: None,
        };
        let line = p.to_line();
        assert_eq!(
            line,
            r#"SM_PROGRESS {"stage":"frames","done":3,"total":10}"#
        );
        assert_eq!(Progress::parse_line(&line), Some(p));
        assert_eq!(
            Progress::parse_line(r#"SM_PROGRESS {"stage":"x","done":1}"#).map(|p| p.total),
            Some(None)
        );
        assert_eq!(Progress::parse_line("SM_PROGRESS not json"), None);
        assert_eq!(Progress::parse_line("INFO sampler: done"), None);
    }

    #[test]
    fn tail_keeps_only_the_last_lines() {
        let mut t = Tail::new(3);
        for i in 0..5 {
            t.push(&format!("l{i}"));
        }
        assert_eq!(t.lines(), vec!["l2", "l3", "l4"]);
        let mut none = Tail::new(0);
        none.push("x");
        assert!(none.lines().is_empty());
    }
}
