//! Process entry of the key frame samplers.

fn main() -> std::process::ExitCode {
    use sm_sampler::stage::SamplerStage;
    sm_runtime::stage_main(&[
        sm_runtime::entry::<SamplerStage>("sampler.iterative"),
        sm_runtime::entry::<SamplerStage>("sampler.uniform"),
        sm_runtime::entry::<SamplerStage>("sampler.all"),
        sm_runtime::entry::<SamplerStage>("sampler.exhaustive"),
    ])
}
