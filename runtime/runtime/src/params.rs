//! Decoding a node's parameters into the stage's typed struct, with errors that name the
//! node and the offending field.

use serde::de::DeserializeOwned;

/// Why a node's parameters were rejected.
#[derive(Debug, thiserror::Error)]
#[error("node '{node}' (kind {kind}): bad parameters{field}: {detail}")]
pub struct ParamsError {
    pub node: String,
    pub kind: String,
    /// ` at field \`name\`` when the field is known, else empty.
    pub field: String,
    pub detail: String,
}

/// Decodes `params` (a JSON object) into `P`.
///
/// Decoding goes through the compact JSON text so that serde_json's error position can be
/// mapped back to the key it falls in: type errors then name their field even though
/// serde's messages do not.
pub fn decode_params<P: DeserializeOwned>(
    node: &str,
    kind: &str,
    params: &serde_json::Value,
) -> Result<P, ParamsError> {
    let text = params.to_string();
    serde_json::from_str::<P>(&text).map_err(|e| {
        let detail = strip_position(&e.to_string());
        let named = detail.contains("field `");
        let field = if named {
            None
        } else {
            key_before(&text, e.column())
        };
        ParamsError {
            node: node.to_string(),
            kind: kind.to_string(),
            field: field
                .map(|f| format!(" at field `{f}`"))
                .unwrap_or_default(),
            detail,
        }
    })
}

fn strip_position(msg: &str) -> String {
    match msg.rfind(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg.to_string(),
    }
}

/// The last top-level-or-nested object key that starts before 1-based `column`.
fn key_before(text: &str, column: usize) -> Option<String> {
    let end = column.min(text.len());
    let bytes = text.as_bytes();
    let mut best = None;
    let mut i = 0;
    while i < end {
        if bytes[i] == b'"' {
            let start = i + 1;
            let mut j = start;
            while j < bytes.len() && bytes[j] != b'"' {
                if bytes[j] == b'\\' {
                    j += 1;
                }
                j += 1;
            }
            if j + 1 < bytes.len() && bytes[j + 1] == b':' && start <= end {
                best = text.get(start..j).map(str::to_string);
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct P {
        frames: u64,
        name: String,
        #[serde(default)]
        scale: f64,
    }

    #[test]
    fn type_error_names_field() {
        let v = serde_json::json!({"frames": 3, "name": 7});
        let e = decode_params::<P>("n1", "k.x", &v).unwrap_err();
        assert_eq!(e.to_string(), "node 'n1' (kind k.x): bad parameters at field `name`: invalid type: integer `7`, expected a string");
    }

    #[test]
    fn unknown_and_missing_fields_are_named() {
        let v = serde_json::json!({"frames": 3, "name": "a", "bogus": 1});
        let e = decode_params::<P>("n1", "k.x", &v).unwrap_err().to_string();
        assert!(
            e.starts_with("node 'n1' (kind k.x): bad parameters: unknown field `bogus`"),
            "{e}"
        );
        let v = serde_json::json!({"name": "a"});
        let e = decode_params::<P>("n1", "k.x", &v).unwrap_err().to_string();
        assert_eq!(
            e,
            "node 'n1' (kind k.x): bad parameters: missing field `frames`"
        );
    }

    #[test]
    fn good_params_decode() {
        let v = serde_json::json!({"frames": 3, "name": "a", "scale": 1.5});
        let p = decode_params::<P>("n1", "k.x", &v).unwrap();
        assert_eq!((p.frames, p.name.as_str(), p.scale), (3, "a", 1.5));
    }
}
