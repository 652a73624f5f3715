//! Progress lines that `smrun` draws as bars (`SM_PROGRESS {json}` on stderr).

/// Reports `done` of `total` units of `what` to the supervisor.
pub fn report(what: &str, done: u64, total: Option<u64>) {
    let line = serde_json::json!({ "stage": what, "done": done, "total": total });
    eprintln!("SM_PROGRESS {line}");
}
