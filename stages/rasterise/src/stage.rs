//! `rasterise.bev` as a stage: memory in, visual prompt out (and `memory.json`,
//! `memory.png`, `memory.txt` in `OUT/`).

use anyhow::Context;
use serde::Deserialize;
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_memory::Memory;
use sm_messages::{MemoryImage, ObjectPoints as PointsMsg};
use sm_runtime::{Event, OutputOptions, OutputPort, PortOptions, Received, Stage, StageContext};

use crate::{render_prompt, BevOptions, ObjectPoints, PromptFormat};

pub const DESCRIPTOR: StageDescriptor = StageDescriptor {
    kind: "rasterise.bev",
    binary: "sm-rasterise",
    doc: "Draws the allocentric memory as a top-down BEV image plus the text block of boxes",
    inputs: &[
        PortDecl::input("memory", "Memory", "the fused spatial memory"),
        PortDecl::optional(
            "objects",
            "ObjectPoints",
            "fused objects' points in the memory frame (for format = points)",
        ),
    ],
    outputs: &[PortDecl::output(
        "image",
        "MemoryImage",
        "the visual prompt: RGB image + text block",
    )],
    params: &[
        ParamDecl::new(
            "width",
            ParamType::Int,
            Some("640"),
            "image width in pixels",
        )
        .range(16.0, 16384.0),
        ParamDecl::new(
            "height",
            ParamType::Int,
            Some("640"),
            "image height in pixels",
        )
        .range(16.0, 16384.0),
        ParamDecl::new(
            "format",
            ParamType::Enum(&["bev+text", "text", "points"]),
            Some("\"bev+text\""),
            "prompt format (Table 5 ablation)",
        ),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[DESCRIPTOR];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub width: u32,
    pub height: u32,
    pub format: String,
}

pub struct Rasterise {
    format: PromptFormat,
    options: BevOptions,
}

impl Stage for Rasterise {
    type Params = Params;

    fn new(p: Params, _config: &NodeConfig) -> anyhow::Result<Self> {
        for (name, v) in [("width", p.width), ("height", p.height)] {
            anyhow::ensure!(
                (16..=16384).contains(&v),
                "parameter {name} must lie in [16, 16384] pixels, got {v}"
            );
        }
        let format: PromptFormat = p.format.parse()?;
        let options = BevOptions {
            width: p.width,
            height: p.height,
            ..BevOptions::default()
        };
        Ok(Rasterise { format, options })
    }

    fn port_options(&self) -> PortOptions {
        let bytes = self.options.width as usize * self.options.height as usize * 3 + 64 * 1024;
        PortOptions::default().output(
            "image",
            OutputOptions {
                initial_max_len: bytes,
                ..Default::default()
            },
        )
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut out = ctx.output("image")?;
        // A memory is drawn with every object's points, so it waits until `objects` ended
        // (refinement sends the points before the memory).
        let mut events = ctx.events(&["objects", "memory"])?;
        let mut points: Vec<ObjectPoints> = Vec::new();
        let mut waiting: Vec<Memory> = Vec::new();
        let mut drawn = 0usize;
        while let Some(event) = events.recv()? {
            match event {
                Event::Input {
                    port: "objects",
                    message,
                } => points.extend(object_points(&message)?),
                Event::Input {
                    port: "memory",
                    message,
                } => waiting.push(message.meta()?),
                // Said as soon as it is known: the producer's failure is the reason.
                Event::InputEnded { port: "memory" } if waiting.is_empty() && drawn == 0 => {
                    anyhow::bail!("no memory arrived on input `memory`")
                }
                Event::Input { .. } | Event::InputEnded { .. } => {}
            }
            if !events.is_open("objects") {
                for memory in waiting.drain(..) {
                    self.draw(ctx, &mut out, &memory, &points)?;
                    drawn += 1;
                }
            }
        }
        anyhow::ensure!(drawn > 0, "no memory arrived on input `memory`");
        Ok(())
    }
}

impl Rasterise {
    /// Draws `memory`, publishes it and writes `memory.json`, `memory.txt`, `memory.png`.
    fn draw(
        &self,
        ctx: &StageContext,
        out: &mut OutputPort,
        memory: &Memory,
        points: &[ObjectPoints],
    ) -> anyhow::Result<()> {
        let prompt = render_prompt(memory, self.format, &self.options, points)?;
        let dir = ctx.out_dir().to_path_buf();
        memory.save(dir.join("memory.json"))?;
        std::fs::write(dir.join("memory.txt"), &prompt.text).context("writing memory.txt")?;
        let meta = MemoryImage {
            width: prompt.width,
            height: prompt.height,
            text: prompt.text.clone(),
            format: self.format.as_str().to_string(),
        };
        match &prompt.png {
            Some(png) => {
                std::fs::write(dir.join("memory.png"), png).context("writing memory.png")?;
                let rgb = image::load_from_memory(png)
                    .context("decoding the rendered PNG")?
                    .to_rgb8();
                let raw = rgb.as_raw();
                out.send_with_blob(&meta, raw.len(), |buf| buf.copy_from_slice(raw))?;
            }
            None => out.send(&meta)?,
        }
        tracing::info!(
            "memory with {} objects rasterised ({})",
            memory.objects.len(),
            self.format.as_str()
        );
        Ok(())
    }
}

/// The objects' points of one `ObjectPoints` message.
fn object_points(msg: &Received) -> anyhow::Result<Vec<ObjectPoints>> {
    let mut points = Vec::new();
    let meta: PointsMsg = msg.meta()?;
    let xyz = msg.blob_f32()?;
    for e in &meta.objects {
        let start = e.offset as usize * 3;
        let end = start + e.count as usize * 3;
        let slice = xyz
            .get(start..end)
            .context("object points outside the message")?;
        points.push(ObjectPoints {
            object_id: e.detection,
            points: slice
                .chunks_exact(3)
                .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
                .collect(),
        });
    }
    Ok(points)
}
