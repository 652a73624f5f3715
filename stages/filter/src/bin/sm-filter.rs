//! Process entry of the redundant-frame filter.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_filter::stage::Redundant>(
        "filter.redundant",
    )])
}
