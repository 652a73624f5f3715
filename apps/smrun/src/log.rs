//! `smrun log`: a recording's channels with their message counts and sizes, or the
//! messages of some of them (text, or JSON lines for tools).

use std::collections::BTreeSet;

use sm_record::{ChannelInfo, Recording};

use crate::args::LogArgs;
use crate::Exit;

pub fn log(args: &LogArgs) -> Result<(), Exit> {
    let rec = Recording::open(&args.recording).map_err(|e| Exit::usage(e.to_string()))?;
    let selected: Vec<&ChannelInfo> = rec
        .channels
        .values()
        .filter(|c| args.node.as_ref().is_none_or(|n| &c.node == n))
        .filter(|c| args.port.as_ref().is_none_or(|p| &c.port == p))
        .collect();
    if args.node.is_none() && args.port.is_none() {
        if args.json {
            println!("{}", summary_json(&rec));
        } else {
            print!("{}", summary_text(&rec));
        }
        return Ok(());
    }
    if selected.is_empty() {
        let wanted = format!(
            "{}/{}",
            args.node.as_deref().unwrap_or("*"),
            args.port.as_deref().unwrap_or("*")
        );
        return Err(Exit::usage(format!(
            "{}: no channel {wanted} (its channels: {})",
            rec.path.display(),
            rec.channels.keys().cloned().collect::<Vec<_>>().join(", ")
        )));
    }
    let topics: BTreeSet<&str> = selected.iter().map(|c| c.topic.as_str()).collect();
    let mut out = std::io::stdout().lock();
    rec.for_each_message::<sm_record::RecordError>(|m| {
        if !topics.contains(m.topic) {
            return Ok(());
        }
        use std::io::Write;
        let line = if args.json {
            let meta =
                serde_json::from_slice::<serde_json::Value>(m.envelope.meta).unwrap_or_else(|_| {
                    serde_json::Value::String(String::from_utf8_lossy(m.envelope.meta).into_owned())
                });
            serde_json::json!({
                "channel": m.topic,
                "seq": m.seq,
                "key": m.envelope.key,
                "sent_at_ns": m.sent_at_ns,
                "received_at_ns": m.received_at_ns,
                "blob_bytes": m.envelope.blob.len(),
                "meta": meta,
            })
            .to_string()
        } else {
            format!(
                "{} #{} key {} blob {} B: {}",
                m.topic,
                m.seq,
                m.envelope.key,
                m.envelope.blob.len(),
                String::from_utf8_lossy(m.envelope.meta)
            )
        };
        // A closed pipe (`| head`) ends the listing quietly.
        if writeln!(out, "{line}").is_err() {
            return Err(sm_record::RecordError::Io {
                path: rec.path.clone(),
                source: std::io::Error::from(std::io::ErrorKind::BrokenPipe),
            });
        }
        Ok(())
    })
    .or_else(|e| match e {
        sm_record::RecordError::Io { source, .. }
            if source.kind() == std::io::ErrorKind::BrokenPipe =>
        {
            Ok(())
        }
        e => Err(Exit::usage(e.to_string())),
    })
}

fn size(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.2} GiB", b / (1u64 << 30) as f64)
    } else if b >= (1u64 << 20) as f64 {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    } else if b >= 1024.0 {
        format!("{:.1} KiB", b / 1024.0)
    } else {
        format!("{bytes} B")
    }
}

fn summary_text(rec: &Recording) -> String {
    use std::fmt::Write;
    let r = &rec.run;
    let mut s = format!(
        "{}: graph \"{}\" ({}, sha256 {}), run {}, {}, {}\n",
        rec.path.display(),
        r.graph,
        r.graph_path,
        r.graph_sha256.get(..12).unwrap_or(&r.graph_sha256),
        r.run_id,
        if rec.complete {
            "complete"
        } else {
            "stopped before its streams ended"
        },
        size(rec.file_bytes)
    );
    let _ = writeln!(
        s,
        "{:<28} {:<14} {:>9} {:>12}",
        "channel", "type", "messages", "bytes"
    );
    let (mut messages, mut bytes) = (0, 0);
    for c in rec.channels.values() {
        messages += c.stats.messages;
        bytes += c.stats.bytes;
        let _ = writeln!(
            s,
            "{:<28} {:<14} {:>9} {:>12}",
            c.topic,
            c.ty,
            c.stats.messages,
            size(c.stats.bytes)
        );
    }
    let _ = writeln!(
        s,
        "{:<28} {:<14} {:>9} {:>12}",
        format!("{} channels", rec.channels.len()),
        "",
        messages,
        size(bytes)
    );
    s
}

fn summary_json(rec: &Recording) -> serde_json::Value {
    let channels: Vec<serde_json::Value> = rec
        .channels
        .values()
        .map(|c| {
            serde_json::json!({
                "channel": c.topic,
                "node": c.node,
                "port": c.port,
                "type": c.ty,
                "messages": c.stats.messages,
                "bytes": c.stats.bytes,
                "max_message_bytes": c.stats.max_message_bytes,
            })
        })
        .collect();
    serde_json::json!({
        "file": rec.path.display().to_string(),
        "graph": rec.run.graph,
        "graph_path": rec.run.graph_path,
        "graph_sha256": rec.run.graph_sha256,
        "run_id": rec.run.run_id,
        "complete": rec.complete,
        "file_bytes": rec.file_bytes,
        "channels": channels,
    })
}
