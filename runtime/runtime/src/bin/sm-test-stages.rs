//! Hosts the runtime's test stage kinds (`test.*`).

fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&sm_runtime::test_stages::test_entries())
}
