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

#[cfg(test)]
mod tests {
    use super::registry;
    use sm_graph::{type_name, ParamDecl, ParamType};
    use toml::Value;

    /// A declared default as a graph file would hold it (`v = <literal>`).
    fn parse_literal(text: &str) -> Result<Value, String> {
        let mut t: toml::Table =
            toml::from_str(&format!("v = {text}")).map_err(|e| e.to_string())?;
        t.remove("v").ok_or_else(|| "no value".to_string())
    }

    /// Whether `v` is a value of the declared type.
    fn has_type(ty: ParamType, v: &Value) -> bool {
        let number = |x: &Value| matches!(x, Value::Float(_) | Value::Integer(_));
        match (ty, v) {
            (ParamType::Bool, Value::Boolean(_)) | (ParamType::Int, Value::Integer(_)) => true,
            (ParamType::Float, x) => number(x),
            (ParamType::String | ParamType::Path, Value::String(_)) => true,
            (ParamType::Enum(options), Value::String(s)) => options.contains(&s.as_str()),
            (ParamType::IntList, Value::Array(a)) => a.iter().all(Value::is_integer),
            (ParamType::FloatList, Value::Array(a)) => a.iter().all(number),
            (ParamType::StringList, Value::Array(a)) => a.iter().all(Value::is_str),
            _ => false,
        }
    }

    /// What is wrong with one declaration's default and bounds (empty: nothing).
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
        let v = match parse_literal(lit) {
            Ok(v) => v,
            Err(e) => {
                out.push(format!("default {lit} is not a TOML value: {e}"));
                return out;
            }
        };
        if !has_type(p.ty, &v) {
            out.push(format!("default {lit} is not {}", type_name(p.ty)));
        }
        let x = match v {
            Value::Integer(i) => Some(i as f64),
            Value::Float(f) => Some(f),
            _ => None,
        };
        if let Some(why) = x.and_then(|x| p.out_of_range(x)) {
            out.push(format!("default {lit} {why}"));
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
