//! The worked example of README.md ("Writing a new stage"), compiled with the workspace so
//! that the README's code stays true. Run as a stage: `--node NODE.json`.

use serde::Deserialize;
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_memory::Memory;
use sm_messages::Answer;
use sm_runtime::{Stage, StageContext};

pub const DESCRIPTOR: StageDescriptor = StageDescriptor {
    kind: "answer.census",
    binary: "sm-census",
    doc: "Counts the objects of one label in the memory",
    inputs: &[PortDecl::input("memory", "Memory", "the spatial memory")],
    outputs: &[PortDecl::output("answer", "Answer", "the count")],
    params: &[ParamDecl::new(
        "label",
        ParamType::String,
        Some("\"chair\""),
        "label to count",
    )],
};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    label: String,
}

pub struct Census(Params);

impl Stage for Census {
    type Params = Params;

    fn new(p: Params, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Census(p))
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut memory = ctx.input("memory")?;
        let mut out = ctx.output("answer")?;
        while let Some(msg) = memory.recv()? {
            // None once the producer ended
            let m: Memory = msg.meta()?;
            let n = m.objects.iter().filter(|o| o.label == self.0.label).count();
            out.send(&Answer {
                question_id: None,
                question: format!("how many {}?", self.0.label),
                raw: n.to_string(),
                parsed: Some(n.into()),
                ms: 0.0,
                backend: "answer.census".into(),
            })?;
        }
        Ok(()) // dropping `out` ends its stream
    }
}

fn main() -> std::process::ExitCode {
    // src/bin/sm-census.rs
    sm_runtime::stage_main(&[sm_runtime::entry::<Census>("answer.census")])
}
