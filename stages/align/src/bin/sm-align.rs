//! Process entry of the pose-estimation stages.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[
        sm_runtime::entry::<sm_align::stage::AlignMst>("align.mst"),
        sm_runtime::entry::<sm_align::stage::AlignSequential>("align.sequential"),
    ])
}
