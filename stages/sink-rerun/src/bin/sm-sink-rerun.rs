//! Process entry of the Rerun sink.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_sink_rerun::stage::RerunSink>(
        "sink.rerun",
    )])
}
