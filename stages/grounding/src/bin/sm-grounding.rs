//! Process entry of task grounding.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[
        sm_runtime::entry::<sm_grounding::stage::Lexical>("grounding.lexical"),
        sm_runtime::entry::<sm_grounding::stage::Vlm>("grounding.vlm"),
    ])
}
