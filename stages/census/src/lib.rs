//! `answer.census`: the stage the README shows as "Writing a new stage", kept here so that it
//! compiles and a test graph runs it (tests/graphs/census.toml). It publishes, for every
//! memory it receives, the number of objects of one label as an answer.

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
            let answer = Answer {
                question_id: None,
                question: format!("how many {}?", self.0.label),
                raw: n.to_string(),
                parsed: Some(n.into()),
                ms: 0.0,
                backend: "answer.census".into(),
            };
            out.send(&answer)?;
            // What `smrun` prints at the end of a run.
            std::fs::write(
                ctx.out_dir().join("answer.json"),
                serde_json::to_vec(&answer)?,
            )?;
        }
        Ok(()) // dropping `out` ends its stream
    }
}
