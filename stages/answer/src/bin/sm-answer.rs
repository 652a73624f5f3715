//! Process entry of the answerers.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[
        sm_runtime::entry::<sm_answer::stage::Geometric>("answer.geometric"),
        sm_runtime::entry::<sm_answer::stage::OpenAi>("vlm.openai"),
    ])
}
