//! Process entry of the perception stages (detectors, segmenters, embeddings, depth model).

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&sm_perceive::stage::entries())
}
