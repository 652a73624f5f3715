//! Every stage kind this build of `smrun` can launch.

use sm_graph::Registry;

/// The registry of all stage kinds, from each stage crate's descriptors.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.extend(sm_runtime::TEST_DESCRIPTORS);
    r.extend(sm_source::DESCRIPTORS);
    r.extend(sm_rasterise::stage::DESCRIPTORS);
    r.extend(sm_answer::stage::DESCRIPTORS);
    r.extend(sm_sink_rerun_descriptor::DESCRIPTORS);
    r.extend(sm_perceive::stage::DESCRIPTORS);
    r.extend(sm_grounding::stage::DESCRIPTORS);
    r.extend(sm_filter::stage::DESCRIPTORS);
    r.extend(sm_sampler::stage::DESCRIPTORS);
    r.extend(sm_align::stage::DESCRIPTORS);
    r
}
