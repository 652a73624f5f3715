//! Loading and saving `memory.json` with errors that name the file and the field.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::{Memory, MemoryObject, OrientedBox, RoomExtent, MEMORY_VERSION};

#[derive(Debug, thiserror::Error)]
pub enum MemoryError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: field `{field}`: {message}")]
    Parse {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(
        "{path}: memory.json version {found} is not supported (this build reads version {expected})"
    )]
    Version {
        path: PathBuf,
        found: u64,
        expected: u32,
    },
    #[error("{path}: field `{field}`: {reason}")]
    Invalid {
        path: PathBuf,
        field: String,
        reason: String,
    },
}

impl Memory {
    /// Read and validate a `memory.json`.
    pub fn load(path: impl AsRef<Path>) -> Result<Memory, MemoryError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| MemoryError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_json(&text, path)
    }

    /// Parse and validate memory JSON text; `origin` names it in errors.
    pub fn parse_json(text: &str, origin: impl AsRef<Path>) -> Result<Memory, MemoryError> {
        let path = origin.as_ref().to_path_buf();
        let value: Value = serde_json::from_str(text).map_err(|e| MemoryError::Parse {
            path: path.clone(),
            field: "(document)".into(),
            message: e.to_string(),
        })?;
        let memory = from_value_located(value, &path)?;
        memory
            .validate()
            .map_err(|(field, reason)| MemoryError::Invalid {
                path: path.clone(),
                field,
                reason,
            })?;
        Ok(memory)
    }

    /// Write pretty JSON, via a temporary file renamed into place so that a reader never
    /// sees half a memory.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), MemoryError> {
        let path = path.as_ref();
        self.validate()
            .map_err(|(field, reason)| MemoryError::Invalid {
                path: path.to_path_buf(),
                field,
                reason,
            })?;
        let text = self.to_json_pretty();
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let io = |source| MemoryError::Io {
            path: path.to_path_buf(),
            source,
        };
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Pretty JSON text of the memory.
    pub fn to_json_pretty(&self) -> String {
        // Serialising plain data with f64/ints/strings cannot fail except on non-finite
        // floats, which serde_json writes as null; validate() rejects those before saving.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| String::from("{}"))
    }

    /// Check the invariants every reader relies on; `Err((field, reason))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.version != MEMORY_VERSION {
            return Err((
                "version".into(),
                format!("is {}, expected {MEMORY_VERSION}", self.version),
            ));
        }
        let up_len = self.up_axis.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !up_len.is_finite() || (up_len - 1.0).abs() > 1e-6 {
            return Err((
                "up_axis".into(),
                format!("is not a unit vector (length {up_len})"),
            ));
        }
        if let Some(m) = &self.world_from_root_camera {
            if m.iter().flatten().any(|v| !v.is_finite()) {
                return Err((
                    "world_from_root_camera".into(),
                    "has a non-finite entry".into(),
                ));
            }
        }
        let mut ids = HashSet::new();
        let mut colours = HashSet::new();
        for (i, o) in self.objects.iter().enumerate() {
            let field = |f: &str| format!("objects[{i}].{f}");
            if !ids.insert(o.id) {
                return Err((field("id"), format!("{} is used twice", o.id)));
            }
            if !colours.insert(o.colour) {
                return Err((field("colour"), format!("{:?} is used twice", o.colour)));
            }
            if o.label.trim().is_empty() {
                return Err((field("label"), "is empty".into()));
            }
            let b = &o.bbox;
            if b.centre.iter().chain([&b.yaw]).any(|v| !v.is_finite()) {
                return Err((field("bbox"), "has a non-finite centre or yaw".into()));
            }
            if b.size.iter().any(|v| !v.is_finite() || *v < 0.0) {
                return Err((
                    field("bbox.size"),
                    format!("{:?} must be finite and >= 0", b.size),
                ));
            }
        }
        if let Some(r) = &self.room {
            if r.min.iter().chain(&r.max).any(|v| !v.is_finite()) {
                return Err(("room".into(), "has a non-finite bound".into()));
            }
            if let Some(a) = r.floor_area_m2 {
                if !a.is_finite() || a < 0.0 {
                    return Err(("room.floor_area_m2".into(), format!("{a} must be >= 0")));
                }
            }
        }
        Ok(())
    }
}

/// Deserialise field by field so that an error names the exact field.
fn from_value_located(value: Value, path: &Path) -> Result<Memory, MemoryError> {
    let parse_err = |field: String, message: String| MemoryError::Parse {
        path: path.to_path_buf(),
        field,
        message,
    };
    let Value::Object(map) = &value else {
        return Err(parse_err(
            "(document)".into(),
            "expected a JSON object".into(),
        ));
    };
    match map.get("version") {
        None => return Err(parse_err("version".into(), "missing".into())),
        Some(v) => match v.as_u64() {
            Some(n) if n == u64::from(MEMORY_VERSION) => {}
            Some(n) => {
                return Err(MemoryError::Version {
                    path: path.to_path_buf(),
                    found: n,
                    expected: MEMORY_VERSION,
                })
            }
            None => {
                return Err(parse_err(
                    "version".into(),
                    format!("expected an integer, got {v}"),
                ))
            }
        },
    }
    let known = [
        "version",
        "provenance",
        "root_frame",
        "up_axis",
        "world_from_root_camera",
        "objects",
        "room",
        "up_source",
        "unplaced_frames",
    ];
    if let Some(k) = map.keys().find(|k| !known.contains(&k.as_str())) {
        return Err(parse_err(k.clone(), "unknown field".into()));
    }
    check::<String>(map.get("provenance"), "provenance", true, &parse_err)?;
    check::<Option<u64>>(map.get("root_frame"), "root_frame", false, &parse_err)?;
    check::<[f64; 3]>(map.get("up_axis"), "up_axis", true, &parse_err)?;
    check::<Option<[[f64; 4]; 4]>>(
        map.get("world_from_root_camera"),
        "world_from_root_camera",
        false,
        &parse_err,
    )?;
    check::<Option<RoomExtent>>(map.get("room"), "room", false, &parse_err)?;
    check::<Vec<u64>>(
        map.get("unplaced_frames"),
        "unplaced_frames",
        false,
        &parse_err,
    )?;
    check::<Option<String>>(map.get("up_source"), "up_source", false, &parse_err)?;
    match map.get("objects") {
        None => return Err(parse_err("objects".into(), "missing".into())),
        Some(Value::Array(objects)) => {
            for (i, o) in objects.iter().enumerate() {
                if let Err(e) = MemoryObject::deserialize_ref(o) {
                    let bbox = o.get("bbox");
                    if let Some(Err(be)) = bbox.map(OrientedBox::deserialize_ref) {
                        return Err(parse_err(format!("objects[{i}].bbox"), be.to_string()));
                    }
                    return Err(parse_err(format!("objects[{i}]"), e.to_string()));
                }
            }
        }
        Some(other) => {
            return Err(parse_err(
                "objects".into(),
                format!("expected an array, got {other}"),
            ))
        }
    }
    serde_json::from_value(value).map_err(|e| parse_err("(document)".into(), e.to_string()))
}

fn check<T: DeserializeOwned>(
    v: Option<&Value>,
    field: &str,
    required: bool,
    err: &dyn Fn(String, String) -> MemoryError,
) -> Result<(), MemoryError> {
    match v {
        None if required => Err(err(field.into(), "missing".into())),
        None => Ok(()),
        Some(v) => T::deserialize_ref(v)
            .map(|_| ())
            .map_err(|e| err(field.into(), e.to_string())),
    }
}

/// Deserialise from a borrowed JSON value.
trait DeserializeRef: Sized {
    fn deserialize_ref(v: &Value) -> Result<Self, serde_json::Error>;
}

impl<T: DeserializeOwned> DeserializeRef for T {
    fn deserialize_ref(v: &Value) -> Result<Self, serde_json::Error> {
        serde::Deserialize::deserialize(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Memory {
        let mut m = Memory::new("ground_truth");
        m.objects.push(MemoryObject {
            id: 3,
            label: "chair".into(),
            colour: [200, 10, 10],
            bbox: OrientedBox {
                centre: [1.0, 2.0, 0.45],
                size: [0.5, 0.5, 0.9],
                yaw: 0.3,
            },
            point_count: 0,
            frames_seen: vec![4, 9],
            first_seen_frame: Some(4),
        });
        m.room = Some(RoomExtent {
            min: [0.0, 0.0, 0.0],
            max: [4.0, 5.0, 2.5],
            floor_area_m2: Some(20.0),
        });
        m
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("memory.json");
        let m = sample();
        m.save(&p).unwrap();
        assert_eq!(Memory::load(&p).unwrap(), m);
        let mut partial = sample();
        partial.unplaced_frames = vec![50, 54];
        partial.save(&p).unwrap();
        assert_eq!(Memory::load(&p).unwrap(), partial);
    }

    #[test]
    fn unplaced_frames_must_be_frame_indices() {
        let mut v: Value = serde_json::to_value(sample()).unwrap();
        assert!(
            v.get("unplaced_frames").is_none(),
            "absent when every frame is placed"
        );
        v["unplaced_frames"] = serde_json::json!([50, "x"]);
        let s = Memory::parse_json(&v.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(s.contains("m.json") && s.contains("unplaced_frames"), "{s}");
    }

    #[test]
    fn errors_name_file_and_field() {
        let m = sample();
        let mut v: Value = serde_json::to_value(&m).unwrap();
        v["objects"][0]["bbox"]["size"] = serde_json::json!("big");
        let e = Memory::parse_json(&v.to_string(), "x/memory.json").unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("x/memory.json") && s.contains("objects[0].bbox"),
            "{s}"
        );

        let mut v: Value = serde_json::to_value(&m).unwrap();
        v["objects"][0].as_object_mut().unwrap().remove("label");
        let s = Memory::parse_json(&v.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(s.contains("objects[0]") && s.contains("label"), "{s}");

        let mut v: Value = serde_json::to_value(&m).unwrap();
        v["version"] = serde_json::json!(7);
        let e = Memory::parse_json(&v.to_string(), "m.json").unwrap_err();
        assert!(matches!(e, MemoryError::Version { found: 7, .. }), "{e}");

        let mut v: Value = serde_json::to_value(&m).unwrap();
        v["up_axis"] = serde_json::json!([0.0, 0.0, 2.0]);
        let s = Memory::parse_json(&v.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(s.contains("up_axis"), "{s}");

        let mut m2 = m.clone();
        m2.objects.push(m.objects[0].clone());
        let s = Memory::parse_json(&serde_json::to_string(&m2).unwrap(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(s.contains("objects[1].id"), "{s}");

        let e = Memory::load("/nonexistent/memory.json").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/memory.json"));
        let s = Memory::parse_json("{", "m.json").unwrap_err().to_string();
        assert!(s.contains("m.json"), "{s}");
    }
}
