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
    r.extend(&[sm_census::DESCRIPTOR]);
    r.extend(sm_match::DESCRIPTORS);
    r.extend(sm_align::stage::DESCRIPTORS);
    r.extend(sm_refine::stage::DESCRIPTORS);
    r
}

#[cfg(test)]
mod tests {
    use super::registry;
    use sm_graph::{default_value, ParamDecl, ParamType};

    /// What is wrong with one declaration's default and bounds (empty: nothing): the
    /// default converted as the graph loader converts it.
    fn problems(p: &ParamDecl) -> Vec<String> {
        let mut out = Vec::new();
        if let (Some(lo), Some(hi)) = (p.min, p.max) {
            if lo > hi {
                out.push(format!("empty range [{lo}, {hi}]"));
            }
        }
        let Some(lit) = p.default else {
            return out;
        };
        match default_value(p, std::path::Path::new("")) {
            Err(expected) => out.push(format!("default {lit} is not {expected}")),
            Ok(v) => {
                if let Some(why) = v.as_f64().and_then(|x| p.out_of_range(x)) {
                    out.push(format!("default {lit} {why}"));
                }
            }
        }
        out
    }

    #[test]
    fn every_default_has_its_type_and_lies_in_its_range() {
        let r = registry();
        let mut bad = Vec::new();
        for d in r.stages() {
            for p in d.params {
                for why in problems(p) {
                    bad.push(format!("{}.{}: {why}", d.kind, p.name));
                }
            }
        }
        assert!(
            bad.is_empty(),
            "bad parameter declarations:\n{}",
            bad.join("\n")
        );
    }

    #[test]
    fn a_bad_default_is_named() {
        let p = ParamDecl::new("n", ParamType::Int, Some("0"), "").min(1.0);
        assert_eq!(problems(&p), ["default 0 must be >= 1"]);
        let p = ParamDecl::new("f", ParamType::Enum(&["a", "b"]), Some("\"c\""), "");
        assert_eq!(problems(&p), ["default \"c\" is not one of \"a\", \"b\""]);
        let p = ParamDecl::new("x", ParamType::Float, Some("1"), "").range(0.0, 1.0);
        assert!(problems(&p).is_empty());
    }
}
