//! Process entry of the memory-building stage.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_refine::stage::RefineGeometry>(
        "refine.geometry",
    )])
}
