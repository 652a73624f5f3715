//! Process entry of `rasterise.bev`.

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_rasterise::stage::Rasterise>(
        "rasterise.bev",
    )])
}
