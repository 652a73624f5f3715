//! Fuzz targets: each feeds arbitrary bytes to one reader of user input and returns
//! whether it was accepted. A reader may refuse anything; it may never panic or hang.
//!
//! `fuzz/` runs them under libFuzzer (`cargo +nightly fuzz run graph`); the stable test in
//! `tests/corpus.rs` replays `fuzz/corpus/<target>/` and a few thousand mutations of it on
//! every `cargo test`.

use std::path::Path;

use sm_graph::{parse_graph, ParamDecl, ParamType, PortDecl, Registry, StageDescriptor};

/// The target names, as `fuzz/fuzz_targets/<name>.rs` and `fuzz/corpus/<name>/`.
pub const TARGETS: [&str; 4] = ["graph", "memory", "camera", "questions"];

/// Runs target `name` on `data`; `None` for an unknown name.
pub fn run(name: &str, data: &[u8]) -> Option<bool> {
    Some(match name {
        "graph" => graph(data),
        "memory" => memory(data),
        "camera" => camera(data),
        "questions" => questions(data),
        _ => return None,
    })
}

/// A graph file, validated against stage kinds with every parameter type, a range, an
/// optional input, a service and a feedback edge (the parser's paths, not the real stages).
pub fn graph(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let registry = registry();
    match parse_graph(Path::new("fuzz.toml"), text, &registry, &[]) {
        Ok(g) => {
            // What `smrun` does next with an accepted graph.
            let _ = sm_graph::mermaid(&g);
            true
        }
        Err(e) => {
            let _ = e.to_string();
            false
        }
    }
}

/// A memory file (`memory.json`), checked as `smrun ask` loads it.
pub fn memory(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    match sm_memory::Memory::parse_json(text, "fuzz.json") {
        Ok(m) => {
            let _ = m.validate();
            true
        }
        Err(e) => {
            let _ = e.to_string();
            false
        }
    }
}

/// A scene's `camera.json`.
pub fn camera(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    sm_scene::parse_camera(text, Path::new("camera.json"))
        .map_err(|e| e.to_string())
        .is_ok()
}

/// A scene's `questions.jsonl`.
pub fn questions(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    sm_scene::parse_questions(text, Path::new("questions.jsonl"))
        .map_err(|e| e.to_string())
        .is_ok()
}

const SOURCE: StageDescriptor = StageDescriptor {
    kind: "source.scene",
    binary: "sm-source",
    doc: "reads a scene",
    inputs: &[],
    outputs: &[
        PortDecl::output("frames", "Frame", "video frames"),
        PortDecl::output("depth", "Depth", "depth maps"),
    ],
    params: &[
        ParamDecl::new("path", ParamType::Path, None, "scene directory"),
        ParamDecl::new("fps", ParamType::Float, Some("30.0"), "frame rate").min(0.0),
        ParamDecl::new("stride", ParamType::Int, Some("1"), "every n-th frame").range(1.0, 64.0),
        ParamDecl::new(
            "loop",
            ParamType::Bool,
            Some("false"),
            "start again at the end",
        ),
    ],
};

const SAMPLER: StageDescriptor = StageDescriptor {
    kind: "sampler.iterative",
    binary: "sm-sampler",
    doc: "Algorithm 1",
    inputs: &[
        PortDecl::input("frames", "Frame", "video frames"),
        PortDecl::optional("control", "Control", "budget changes"),
        PortDecl::client("detector", "DetectService", true, "scores frames").feedback(),
    ],
    outputs: &[PortDecl::output("keyframes", "KeyFrames", "selection")],
    params: &[
        ParamDecl::new("budget", ParamType::Int, Some("16"), "key frames").min(0.0),
        ParamDecl::new(
            "mode",
            ParamType::Enum(&["fast", "exact"]),
            Some("\"fast\""),
            "mode",
        ),
        ParamDecl::new("cues", ParamType::StringList, Some("[]"), "cue words"),
        ParamDecl::new(
            "weights",
            ParamType::FloatList,
            Some("[1.0]"),
            "cue weights",
        ),
        ParamDecl::new("bins", ParamType::IntList, Some("[8]"), "histogram bins"),
        ParamDecl::new("name", ParamType::String, Some("\"s\""), "a name"),
    ],
};

const DETECT: StageDescriptor = StageDescriptor {
    kind: "detect.centernet",
    binary: "sm-perceive",
    doc: "CenterNet",
    inputs: &[
        PortDecl::input("frames", "Frame", "frames"),
        PortDecl::optional("keyframes", "KeyFrames", "kf"),
    ],
    outputs: &[
        PortDecl::server("score", "DetectService", "scores frames"),
        PortDecl::output("detections", "Detections", "boxes"),
    ],
    params: &[ParamDecl::new("threshold", ParamType::Float, Some("0.3"), "score").range(0.0, 1.0)],
};

fn registry() -> Registry {
    let mut r = Registry::new();
    r.extend(&[SOURCE, SAMPLER, DETECT]);
    r
}
