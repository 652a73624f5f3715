//! `smrun scene`, `smrun memory`: the scene renderer and ground-truth memories.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};

use crate::Exit;

/// The repository's data folder (textures, VSI-Bench layouts): `SM_DATA_DIR`, else the
/// `data/` folder of the source tree this binary was built from.
pub fn data_dir() -> PathBuf {
    std::env::var_os("SM_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data"))
}

#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Render a room layout into a scene directory with full ground truth and questions.
    Render(RenderArgs),
    /// Write every n-th frame of a scene as a new scene (the same walk at a lower frame
    /// rate, renumbered, with its fps in camera.json).
    Resample(ResampleArgs),
}

#[derive(Debug, Args)]
pub struct ResampleArgs {
    /// The scene directory to read.
    #[arg(long)]
    pub input: PathBuf,
    /// Keep every this many frames (3 turns 30 fps into 10).
    #[arg(long)]
    pub every: usize,
    /// The scene directory to write.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// VSI-Bench meta-info file with real room layouts.
    #[arg(long, conflicts_with = "random", requires = "scene")]
    pub vsibench: Option<PathBuf>,
    /// Scene id in the VSI-Bench file (or `all`, or a number N for the first N scenes).
    #[arg(long)]
    pub scene: Option<String>,
    /// A seeded random layout instead of a real one.
    #[arg(long)]
    pub random: bool,
    /// Frames to render (at least 1).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub frames: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (one sub-directory per scene when several are rendered).
    #[arg(long)]
    pub out: PathBuf,
    /// Print one JSON summary per scene.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum MemoryCommand {
    /// The ground-truth memory of a VSI-Bench layout.
    FromVsibench {
        meta: PathBuf,
        #[arg(long)]
        scene: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// The ground-truth memory of a rendered scene directory (from its gt/).
    FromScene {
        scene: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

fn usage(e: impl std::fmt::Display) -> Exit {
    Exit::usage(e.to_string())
}

fn resample(a: &ResampleArgs) -> Result<(), Exit> {
    if a.every == 0 {
        return Err(usage("--every must be >= 1"));
    }
    let scene = sm_scene::SceneDir::open(&a.input).map_err(usage)?;
    let r = sm_scene::resample::resample(&scene, a.every, &a.out)
        .map_err(|e| Exit::failure(e.to_string()))?;
    println!("{}: {} frames at {} fps", a.out.display(), r.frames, r.fps);
    Ok(())
}

pub fn scene(cmd: SceneCommand) -> Result<(), Exit> {
    let a = match cmd {
        SceneCommand::Render(a) => a,
        SceneCommand::Resample(a) => return resample(&a),
    };
    let mut jobs: Vec<(String, sm_memory::Memory, String)> = Vec::new();
    if a.random {
        let layout = sm_scene::random_layout(a.seed);
        jobs.push((
            format!("random-{}", a.seed),
            layout,
            format!("random:{}", a.seed),
        ));
    } else {
        let meta = a
            .vsibench
            .as_ref()
            .ok_or_else(|| usage("give --vsibench META.json --scene ID, or --random"))?;
        let scene = a.scene.as_deref().unwrap_or_default();
        let all = sm_memory::vsibench::load(meta).map_err(usage)?;
        let file = meta
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let picked: Vec<(String, sm_memory::Memory)> = if scene == "all" {
            all
        } else if let Ok(n) = scene.parse::<usize>().map_err(|_| ()).and_then(|n| {
            if n < 10_000 {
                Ok(n)
            } else {
                Err(())
            }
        }) {
            if all.iter().any(|(id, _)| id == scene) {
                all.into_iter().filter(|(id, _)| id == scene).collect()
            } else {
                all.into_iter().take(n).collect()
            }
        } else {
            let found: Vec<_> = all.into_iter().filter(|(id, _)| id == scene).collect();
            if found.is_empty() {
                return Err(usage(format!(
                    "--scene {scene}: no such scene in {}",
                    meta.display()
                )));
            }
            found
        };
        for (id, m) in picked {
            let source = format!("vsibench:{file}#{id}");
            jobs.push((id, m, source));
        }
    }
    let several = jobs.len() > 1;
    let bar = (several && !a.json).then(|| crate::progress_bar(jobs.len() as u64, "scenes"));
    for (i, (name, layout, source)) in jobs.into_iter().enumerate() {
        let out = if several {
            a.out.join(&name)
        } else {
            a.out.clone()
        };
        let opts = sm_scene::RenderOptions {
            frames: a.frames as usize,
            seed: a.seed.wrapping_add(i as u64),
            images_dir: data_dir().join("images"),
            name: name.clone(),
            source,
            ..Default::default()
        };
        let summary = sm_scene::render_scene(&layout, &opts, &out)
            .with_context(|| format!("rendering {name}"))?;
        if a.json {
            println!(
                "{}",
                serde_json::json!({ "scene": name, "out": out, "summary": summary })
            );
        } else if let Some(b) = &bar {
            b.inc(1);
        } else {
            eprintln!(
                "rendered {name}: {} frames, {} objects, {} questions, {:.1} frames/s -> {}",
                summary.frames,
                summary.objects,
                summary.questions,
                summary.fps,
                out.display()
            );
        }
    }
    if let Some(b) = bar {
        b.finish();
    }
    Ok(())
}

pub fn memory(cmd: MemoryCommand) -> Result<(), Exit> {
    let (memory, out) = match cmd {
        MemoryCommand::FromVsibench { meta, scene, out } => (
            sm_memory::vsibench::load_scene(&meta, &scene).map_err(usage)?,
            out,
        ),
        MemoryCommand::FromScene { scene, out } => {
            (sm_scene::memory_from_scene_gt(&scene).map_err(usage)?, out)
        }
    };
    memory
        .save(&out)
        .map_err(|e| Exit::failure(e.to_string()))?;
    eprintln!("wrote {} ({} objects)", out.display(), memory.objects.len());
    Ok(())
}

#[derive(Debug, Args)]
pub struct AskArgs {
    /// A saved spatial memory (memory.json).
    #[arg(long)]
    pub memory: PathBuf,
    /// The question.
    #[arg(long)]
    pub question: String,
    /// A multiple-choice option, e.g. "A. chair" (repeat for each).
    #[arg(long = "option")]
    pub options: Vec<String>,
    /// Answering backend: `geometric`, or `llama` (an embedded llama.cpp model: runs the
    /// `sm-vlm-llama` binary found next to smrun or on `SM_STAGE_PATH`).
    #[arg(long, default_value = "geometric", value_parser = ["geometric", "llama"])]
    pub backend: String,
    /// `--backend llama`: the GGUF model file.
    #[arg(long, required_if_eq("backend", "llama"))]
    pub model: Option<PathBuf>,
    /// `--backend llama`: a multimodal projector GGUF, for the BEV image.
    #[arg(long)]
    pub mmproj: Option<PathBuf>,
    /// Print `{"answer": PARSED, "raw": TEXT, "ms": t}`.
    #[arg(long)]
    pub json: bool,
}

pub fn ask(a: &AskArgs) -> Result<(), Exit> {
    use sm_answer::Answerer;
    if a.backend == "llama" {
        return ask_llama(a);
    }
    if a.model.is_some() || a.mmproj.is_some() {
        return Err(usage("--model and --mmproj need --backend llama"));
    }
    if a.question.trim().is_empty() {
        return Err(usage("--question is empty"));
    }
    // The geometric reasoner answers the questions it can parse; any other is a usage error.
    sm_answer::parse_question(&a.question).map_err(|e| usage(format!("--question: {e}")))?;
    let memory = sm_memory::Memory::load(&a.memory).map_err(usage)?;
    let ask = sm_answer::Ask {
        question: a.question.clone(),
        options: a.options.clone(),
    };
    let out = sm_answer::GeometricAnswerer.answer(&memory, &ask);
    if a.json {
        println!("{}", out.to_json());
    } else {
        println!("{}", out.raw);
    }
    Ok(())
}

/// The `vlm.llama` binary (llama.cpp is linked there, not in smrun).
pub fn llama_program() -> Result<PathBuf, Exit> {
    let binary = sm_answer::stage::LLAMA.binary;
    crate::run::find_binary(binary).ok_or_else(|| {
        Exit::failure(format!(
            "{binary} not found next to smrun or on SM_STAGE_PATH: build it with \
             `cargo build -p sm-vlm-llama`"
        ))
    })
}

/// `smrun ask --backend llama`: replaces this process with `sm-vlm-llama ask`, which links
/// llama.cpp (smrun does not), so its output and exit status are the answer's.
fn ask_llama(a: &AskArgs) -> Result<(), Exit> {
    use std::os::unix::process::CommandExt;
    let program = llama_program()?;
    let model = a
        .model
        .as_ref()
        .ok_or_else(|| usage("--backend llama needs --model PATH (a GGUF file)"))?;
    let mut cmd = std::process::Command::new(&program);
    cmd.arg("ask")
        .arg("--model")
        .arg(model)
        .arg("--memory")
        .arg(&a.memory)
        .arg("--question")
        .arg(&a.question);
    if let Some(mmproj) = &a.mmproj {
        cmd.arg("--mmproj").arg(mmproj);
    }
    for o in &a.options {
        cmd.arg(format!("--option={o}"));
    }
    if a.json {
        cmd.arg("--json");
    }
    let err = cmd.exec();
    Err(Exit::failure(format!(
        "running {}: {err}",
        program.display()
    )))
}
