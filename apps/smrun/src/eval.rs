//! `smrun eval`: runs a graph on rendered scenes and scores its answers with VSI-Bench's
//! metrics, printing a table in the layout of the paper's Table 1.
//!
//! Two ways to spend compute:
//! - `--per-question`: the graph runs once per question (grounding, key frames and memory
//!   are specific to that question), exactly as a user's query would run.
//! - default: the graph runs once per scene with all of that scene's questions as the query
//!   text (so grounding sees every object they mention), and each question is then answered
//!   over the memory that run wrote (`OUT/memory.json`) by the geometric answerer.
//!
//! `--ground-truth-memory` skips the graph and answers over each scene's `gt/memory.json`:
//! the "ground-truth spatial memory" row.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use sm_answer::Answerer;
use sm_scene::{Question, QuestionResult, SceneDir};

use crate::run::{execute, QuerySpec, RunRequest};
use crate::Exit;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The graph to evaluate (omit with --ground-truth-memory).
    pub graph: Option<PathBuf>,
    /// Scene directories (rendered with `smrun scene render`), or folders holding them.
    #[arg(long, num_args = 1.., required = true)]
    pub scenes: Vec<PathBuf>,
    /// Output folder: results.json, table.txt and one run folder per scene or question.
    #[arg(long)]
    pub out: PathBuf,
    /// Run the graph once per question instead of once per scene.
    #[arg(long)]
    pub per_question: bool,
    /// Answer over each scene's ground-truth memory instead of running a graph.
    #[arg(long, conflicts_with = "graph")]
    pub ground_truth_memory: bool,
    /// Answer over the memories an earlier `smrun eval --out DIR` saved
    /// (`DIR/runs/<scene>/memory.json`) instead of running a graph again.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["graph", "ground_truth_memory"])]
    pub memories_from: Option<PathBuf>,
    /// Who answers over the memories (default mode, --ground-truth-memory, --memories-from):
    /// the geometric reasoner, or vlm.llama (`sm-vlm-llama ask`) with --model.
    #[arg(long, default_value = "geometric", value_parser = ["geometric", "llama"])]
    pub answerer: String,
    /// GGUF model of --answerer llama.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// At most this many questions per scene (0 = all).
    #[arg(long, default_value_t = 0)]
    pub max_questions: usize,
    /// Row name in the table (default: the graph's file name).
    #[arg(long)]
    pub name: Option<String>,
    /// Parameter overrides for the graph, NODE.PARAM=VALUE.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// Stop a graph run after this many seconds.
    #[arg(long, default_value_t = 600)]
    pub timeout: u64,
    /// Record each graph run's messages to its run folder (`runs/<scene>/run.mcap`), for a
    /// later `--replay-from`.
    #[arg(long)]
    pub record: bool,
    /// Chunk compression of --record: lz4 about halves the files for some CPU.
    #[arg(long, default_value = "none", value_parser = ["none", "lz4"], requires = "record")]
    pub record_compression: String,
    /// Replay each graph run from the recordings of an earlier `smrun eval --record --out
    /// DIR`: the nodes that --from, --upstream-of or --changed select do not run (an
    /// alignment ablation skips perception).
    #[arg(long, value_name = "DIR", requires = "graph")]
    pub replay_from: Option<PathBuf>,
    /// With --replay-from: the nodes whose outputs come from the recordings.
    #[arg(long, value_delimiter = ',', value_name = "NODE[,NODE...]", requires = "replay_from", conflicts_with_all = ["upstream_of", "changed"])]
    pub from: Vec<String>,
    /// With --replay-from: replay every node that NODE depends on.
    #[arg(
        long,
        value_name = "NODE",
        requires = "replay_from",
        conflicts_with = "changed"
    )]
    pub upstream_of: Option<String>,
    /// With --replay-from: run these nodes and every node that reads them; replay the rest.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "NODE[,NODE...]",
        requires = "replay_from"
    )]
    pub changed: Vec<String>,
}

/// Scene directories under the given paths (a path with `frames/` is a scene itself).
pub fn collect_scenes(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Exit> {
    let mut out = Vec::new();
    for p in paths {
        if p.join("frames").is_dir() {
            out.push(p.clone());
            continue;
        }
        let entries = std::fs::read_dir(p)
            .map_err(|e| Exit::usage(format!("--scenes {}: {e}", p.display())))?;
        let mut found: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|d| d.join("frames").is_dir())
            .collect();
        found.sort();
        if found.is_empty() {
            return Err(Exit::usage(format!(
                "--scenes {}: not a scene directory and holds none",
                p.display()
            )));
        }
        out.extend(found);
    }
    Ok(out)
}

/// The prediction text a question is scored on.
fn prediction(answer: &serde_json::Value) -> String {
    match answer.get("parsed").or_else(|| answer.get("answer")) {
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(serde_json::Value::Number(n)) => n.to_string(),
        _ => answer
            .get("raw")
            .and_then(|r| r.as_str())
            .unwrap_or_default()
            .to_string(),
    }
}

/// Prints a failure above the progress bar, or to stderr when there is no bar (not a
/// terminal: indicatif would drop the line and the log would not say what failed).
fn report(bar: &indicatif::ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// Who answers a question over a saved memory.
enum Answering {
    Geometric,
    /// `sm-vlm-llama ask` per question (the model is loaded each time: slow, but it keeps
    /// llama.cpp out of smrun).
    Llama {
        program: PathBuf,
        model: PathBuf,
    },
}

impl Answering {
    fn from_args(a: &EvalArgs) -> Result<Self, Exit> {
        match a.answerer.as_str() {
            "llama" => {
                let model = a.model.clone().ok_or_else(|| {
                    Exit::usage("--answerer llama needs --model PATH (a GGUF file)")
                })?;
                if !model.is_file() {
                    return Err(Exit::usage(format!(
                        "--model {}: no such file",
                        model.display()
                    )));
                }
                let program = crate::tools::llama_program()?;
                Ok(Answering::Llama { program, model })
            }
            _ => Ok(Answering::Geometric),
        }
    }

    /// The prediction for `q` over the memory saved at `path` (loaded as `memory`), or why
    /// there is none.
    fn answer(
        &self,
        path: &Path,
        memory: &sm_memory::Memory,
        q: &Question,
    ) -> Result<String, String> {
        let options = q.options.clone().unwrap_or_default();
        match self {
            Answering::Geometric => {
                let ask = sm_answer::Ask {
                    question: q.question.clone(),
                    options,
                };
                Ok(prediction(
                    &sm_answer::GeometricAnswerer.answer(memory, &ask).to_json(),
                ))
            }
            Answering::Llama { program, model } => {
                let mut cmd = std::process::Command::new(program);
                cmd.arg("ask")
                    .arg("--model")
                    .arg(model)
                    .arg("--memory")
                    .arg(path)
                    .arg("--question")
                    .arg(&q.question)
                    .arg("--json");
                for o in &options {
                    cmd.arg(format!("--option={o}"));
                }
                let out = cmd
                    .output()
                    .map_err(|e| format!("running {}: {e}", program.display()))?;
                if !out.status.success() {
                    return Err(format!(
                        "{} {}: {}",
                        program.display(),
                        out.status,
                        String::from_utf8_lossy(&out.stderr).trim()
                    ));
                }
                let v: serde_json::Value = serde_json::from_slice(&out.stdout)
                    .map_err(|e| format!("{}: reply is not JSON: {e}", program.display()))?;
                Ok(prediction(&v))
            }
        }
    }
}

pub fn eval(a: &EvalArgs) -> Result<(), Exit> {
    if a.graph.is_none() && !a.ground_truth_memory && a.memories_from.is_none() {
        return Err(Exit::usage(
            "give a GRAPH to evaluate, --ground-truth-memory or --memories-from DIR",
        ));
    }
    let answering = Answering::from_args(a)?;
    let selection = match &a.replay_from {
        Some(_) => Some(crate::record::Selection::from_args(
            &a.from,
            a.upstream_of.as_deref(),
            &a.changed,
        )?),
        None => None,
    };
    // The recording a run folder of the earlier evaluation holds.
    let replay = |run: &Path| {
        a.replay_from
            .as_ref()
            .zip(selection.clone())
            .map(|(dir, selection)| crate::record::ReplayRequest {
                recording: dir.join("runs").join(run).join("run.mcap"),
                selection,
            })
    };
    let record = a.record.then(|| crate::record::RecordRequest {
        file: PathBuf::new(),
        compression: sm_record::Compression::parse(&a.record_compression).unwrap_or_default(),
    });
    let scenes = collect_scenes(&a.scenes)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Exit::usage(format!("--out {}: {e}", a.out.display())))?;
    let mut work: Vec<(PathBuf, String, Vec<Question>)> = Vec::new();
    for s in &scenes {
        let dir = SceneDir::open(s).map_err(|e| Exit::usage(e.to_string()))?;
        let mut qs = dir.questions().map_err(|e| Exit::usage(e.to_string()))?;
        if a.max_questions > 0 {
            qs.truncate(a.max_questions);
        }
        work.push((s.clone(), dir.name(), qs));
    }
    let total: usize = work.iter().map(|w| w.2.len()).sum();
    let bar = crate::progress_bar(total as u64, "questions");
    let mut results: Vec<QuestionResult> = Vec::new();
    let mut failures = 0usize;
    // A Ctrl-C (or SIGTERM) that stops a graph stops the evaluation; what was answered
    // before it is kept (results.json is rewritten after every scene as well).
    let mut interrupted: Option<Exit> = None;
    let partial = a.out.join("results.json");
    'scenes: for (scene_path, name, questions) in &work {
        if !results.is_empty() {
            let _ = sm_scene::write_results(&partial, &results);
        }
        let saved = if a.ground_truth_memory {
            Some(scene_path.join("gt/memory.json"))
        } else {
            a.memories_from
                .as_ref()
                .map(|d| d.join("runs").join(name).join("memory.json"))
        };
        if let Some(path) = saved {
            match sm_memory::Memory::load(&path) {
                Ok(memory) => {
                    for q in questions {
                        let pred = answering.answer(&path, &memory, q).unwrap_or_else(|e| {
                            failures += 1;
                            report(&bar, format!("{name}: {}: {e}", q.id));
                            String::new()
                        });
                        results.push(QuestionResult::new(q, pred));
                        bar.inc(1);
                    }
                }
                // A ground-truth memory is part of the scene: missing is a usage error. A
                // saved pipeline memory may be missing because that graph run failed.
                Err(e) if a.ground_truth_memory => return Err(Exit::usage(e.to_string())),
                Err(e) => {
                    failures += 1;
                    report(&bar, format!("{name}: {e}"));
                    for q in questions {
                        results.push(QuestionResult::new(q, ""));
                        bar.inc(1);
                    }
                }
            }
            continue;
        }
        let graph = a.graph.clone().unwrap_or_default();
        if a.per_question {
            for q in questions {
                let started = Instant::now();
                let req = RunRequest {
                    graph: graph.clone(),
                    set: a.set.clone(),
                    input: Some(scene_path.clone()),
                    query: Some(QuerySpec {
                        text: q.question.clone(),
                        options: q.options.clone().unwrap_or_default(),
                        question_type: Some(q.question_type.clone()),
                        id: Some(q.id.clone()),
                    }),
                    out: Some(a.out.join("runs").join(name).join(&q.id)),
                    timeout: Some(std::time::Duration::from_secs(a.timeout)),
                    stall_timeout: None,
                    stopped_timeout: None,
                    quiet: true,
                    record: record.clone(),
                    replay: replay(&Path::new(name).join(&q.id)),
                    host: None,
                };
                let pred = match execute(&req) {
                    Ok(out) => read_answer(&out),
                    Err(e) if is_interrupt(&e) => {
                        interrupted = Some(e);
                        break 'scenes;
                    }
                    Err(e) => {
                        failures += 1;
                        report(&bar, format!("{}: {}: {}", name, q.id, e.message));
                        String::new()
                    }
                };
                let mut r = QuestionResult::new(q, pred);
                r.seconds = Some(started.elapsed().as_secs_f64());
                results.push(r);
                bar.inc(1);
            }
        } else {
            let started = Instant::now();
            let mut seen = BTreeSet::new();
            let text: Vec<&str> = questions
                .iter()
                .map(|q| q.question.as_str())
                .filter(|t| seen.insert(*t))
                .collect();
            let req = RunRequest {
                graph: graph.clone(),
                set: a.set.clone(),
                input: Some(scene_path.clone()),
                query: Some(QuerySpec {
                    // One question per line: grounding takes every line's objects.
                    text: text.join("\n"),
                    ..Default::default()
                }),
                out: Some(a.out.join("runs").join(name)),
                timeout: Some(std::time::Duration::from_secs(a.timeout)),
                stall_timeout: None,
                stopped_timeout: None,
                quiet: true,
                record: record.clone(),
                replay: replay(Path::new(name)),
                host: None,
            };
            let memory = match execute(&req) {
                Err(e) if is_interrupt(&e) => {
                    interrupted = Some(e);
                    break 'scenes;
                }
                Ok(out) => {
                    let path = out.join("memory.json");
                    sm_memory::Memory::load(&path)
                        .map(|m| (path, m))
                        .map_err(|e| e.to_string())
                }
                Err(e) => Err(e.message),
            };
            let secs = started.elapsed().as_secs_f64() / questions.len().max(1) as f64;
            match memory {
                Ok((path, m)) => {
                    for q in questions {
                        let pred = answering.answer(&path, &m, q).unwrap_or_else(|e| {
                            failures += 1;
                            report(&bar, format!("{name}: {}: {e}", q.id));
                            String::new()
                        });
                        let mut r = QuestionResult::new(q, pred);
                        r.seconds = Some(secs);
                        results.push(r);
                        bar.inc(1);
                    }
                }
                Err(e) => {
                    failures += 1;
                    report(&bar, format!("{name}: graph failed: {e}"));
                    for q in questions {
                        results.push(QuestionResult::new(q, ""));
                        bar.inc(1);
                    }
                }
            }
        }
    }
    bar.finish_and_clear();
    let scores = sm_scene::write_results(&a.out.join("results.json"), &results)
        .map_err(|e| Exit::failure(e.to_string()))?;
    let row = a
        .name
        .clone()
        .unwrap_or_else(|| match (&a.graph, a.ground_truth_memory) {
            (_, true) => "ground-truth memory".to_string(),
            (None, false) => a
                .memories_from
                .as_ref()
                .and_then(|d| d.file_name())
                .map(|s| format!("memories of {}", s.to_string_lossy()))
                .unwrap_or_default(),
            (Some(g), _) => g
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        });
    let table = sm_scene::format_table(&[(row, scores)]);
    let _ = std::fs::write(a.out.join("table.txt"), &table);
    print!("{table}");
    if !table.ends_with('\n') {
        println!();
    }
    eprintln!(
        "{} scenes, {} questions, {} failures; results in {}",
        work.len(),
        results.len(),
        failures,
        a.out.join("results.json").display()
    );
    match interrupted {
        Some(e) => Err(Exit {
            code: e.code,
            message: format!(
                "{}; stopped after {} questions (kept in {})",
                e.message,
                results.len(),
                partial.display()
            ),
        }),
        None => Ok(()),
    }
}

/// Exit codes of a graph stopped by SIGINT (130) or SIGTERM (143).
fn is_interrupt(e: &Exit) -> bool {
    e.code == 130 || e.code == 143
}

fn read_answer(out: &Path) -> String {
    std::fs::read_to_string(out.join("answer.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|v| prediction(&v))
        .unwrap_or_default()
}
