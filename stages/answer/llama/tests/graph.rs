//! `vlm.llama` in a graph: smrun runs source.query + source.memory + vlm.llama as real
//! processes, and the answer lands in OUT/answer.json like sm-answer's.
//! Needs the workspace's binaries (`cargo build --workspace --bins`, as the README says)
//! and the SmolLM2 model (tools/fetch-smollm2.sh).

use std::path::{Path, PathBuf};
use std::process::Command;

use sm_memory::{Memory, MemoryObject, OrientedBox};

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..")
}

/// `target/<profile>/`, where cargo put this package's `sm-vlm-llama` and, built by the
/// workspace build, `smrun` and `sm-source`.
fn bin_dir() -> PathBuf {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_sm-vlm-llama"));
    let dir = exe.parent().expect("binary folder").to_path_buf();
    for b in ["smrun", "sm-source"] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: run `cargo build --workspace --bins` before `cargo test`",
            dir.join(b).display()
        );
    }
    dir
}

fn model() -> PathBuf {
    let p = repo_root().join(sm_vlm_llama::SMOLLM2_PATH);
    assert!(
        p.is_file(),
        "SmolLM2 GGUF missing at {}: run tools/fetch-smollm2.sh",
        p.display()
    );
    p
}

fn save_memory(dir: &Path) -> PathBuf {
    let mut m = Memory::new("ground_truth");
    for (id, label, centre) in [
        (0, "bed", [0.0, 0.0, 0.3]),
        (1, "chair", [1.5, 0.0, 0.45]),
        (2, "tv", [0.0, 3.0, 1.2]),
        (3, "sofa", [-3.0, 2.0, 0.4]),
    ] {
        m.objects.push(MemoryObject {
            id,
            label: label.into(),
            colour: sm_memory::colour::palette(4)[id as usize],
            bbox: OrientedBox {
                centre,
                size: [0.8, 0.8, 0.8],
                yaw: 0.0,
            },
            point_count: 10,
            frames_seen: vec![0],
            first_seen_frame: Some(0),
        });
    }
    let path = dir.join("memory.json");
    m.save(&path).unwrap();
    path
}

#[test]
fn smrun_runs_vlm_llama_and_writes_answer_json() {
    let _ = model();
    let bins = bin_dir();
    let tmp = std::env::temp_dir().join(format!("sm-vlm-llama-graph-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let memory = save_memory(&tmp);
    let out = tmp.join("out");
    let graph = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/llama-graph.toml");
    let o = Command::new(bins.join("smrun"))
        .current_dir(repo_root())
        .arg(&graph)
        .arg("--out")
        .arg(&out)
        .arg("--set")
        .arg(format!("memory.path={:?}", memory.to_string_lossy()))
        .output()
        .expect("start smrun");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{log}");
    let answer: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("answer.json")).unwrap()).unwrap();
    assert_eq!(answer["backend"], "vlm.llama", "{answer}");
    assert_eq!(answer["question"], "Which object is closest to the bed?");
    let letter = answer["answer"].as_str().unwrap_or_default();
    assert!(["A", "B", "C"].contains(&letter), "{answer}");
    assert_eq!(answer["parsed"], answer["answer"]);
    assert_eq!(answer["raw"], letter, "the grammar admits the letter only");
    // answer.json holds no timing (a replayed run reproduces it byte for byte); the
    // latency is in the answer node's log line.
    assert!(answer.get("ms").is_none(), "{answer}");
    assert!(log.contains(" ms)"), "no latency logged: {log}");
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn ask_subcommand_with_a_missing_model_fails_naming_it() {
    let tmp = std::env::temp_dir().join(format!("sm-vlm-llama-ask-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let memory = save_memory(&tmp);
    let o = Command::new(env!("CARGO_BIN_EXE_sm-vlm-llama"))
        .args(["ask", "--model", "/nonexistent/model.gguf", "--memory"])
        .arg(&memory)
        .args(["--question", "How many chair(s) are in this room?"])
        .output()
        .expect("start sm-vlm-llama");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/nonexistent/model.gguf"), "{err}");
    assert!(o.stdout.is_empty());
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn smrun_ask_backend_llama_runs_sm_vlm_llama() {
    let bins = bin_dir();
    let tmp = std::env::temp_dir().join(format!("sm-vlm-llama-smrun-ask-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let memory = save_memory(&tmp);
    let o = Command::new(bins.join("smrun"))
        .args(["ask", "--backend", "llama", "--model"])
        .arg(model())
        .arg("--memory")
        .arg(&memory)
        .args([
            "--question",
            "How many chair(s) are in this room?",
            "--json",
        ])
        .output()
        .expect("start smrun");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim())
        .expect("one JSON line on stdout");
    // `smrun ask --json`'s shape: a number for a numeric question, the raw text, the time.
    assert_eq!(j["backend"], "vlm.llama", "{j}");
    assert!(j["answer"].as_f64().is_some_and(f64::is_finite), "{j}");
    assert!(
        j["raw"].is_string() && j["ms"].as_f64().is_some_and(|ms| ms > 0.0),
        "{j}"
    );

    // --backend llama without --model is a usage error.
    let o = Command::new(bins.join("smrun"))
        .args(["ask", "--backend", "llama", "--memory"])
        .arg(&memory)
        .args(["--question", "How many chair(s) are in this room?"])
        .output()
        .expect("start smrun");
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(&tmp).unwrap();
}
