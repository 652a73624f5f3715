fn main() -> std::process::ExitCode {
    sm_runtime::stage_main(&[sm_runtime::entry::<sm_match::MatchXFeat>(
        sm_match::DESCRIPTOR.kind,
    )])
}
