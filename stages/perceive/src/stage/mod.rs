//! The perception stage kinds bound to ports (binary `sm-perceive`): detectors with their
//! `DetectService`, object points, key frame embeddings and model depth. The contract is
//! docs/PIPELINE.md; what each leaves in `OUT/` is in [`artefacts`].
//!
//! Frame stores are received with every other input through the runtime's `Events` and kept
//! in `sm_runtime::Held` maps, so that no queue a stage is not looking at fills up and
//! stalls the source (the detector, which also serves requests, drains its inputs itself).
//! A `keyframes` input left unwired means "every frame of the store".

pub mod artefacts;
mod depth;
mod descriptors;
mod detect;
mod embed;
mod held;
mod keyframed;
mod segment;
pub mod service;

pub use depth::{DepthParams, DepthStage};
pub use descriptors::{
    CENTERNET, DEPTH_MODEL, DESCRIPTORS, EMBED, NANODET, ORACLE, SEGMENT_DEPTH, SEGMENT_ORACLE,
    SEGMENT_SAM,
};
pub use detect::{ModelDetect, ModelParams, OracleDetect, OracleParams};
pub use embed::{Embed, EmbedParams};
pub use segment::{
    DepthClusterParams, OracleSegmentParams, SamParams, SegmentDepth, SegmentOracle, SegmentSam,
};
pub use service::{DetectRequest, DetectResponse};

/// The `stage_main` entries of every kind, in [`DESCRIPTORS`] order.
pub fn entries() -> Vec<sm_runtime::StageEntry> {
    vec![
        sm_runtime::entry::<ModelDetect>(CENTERNET.kind),
        sm_runtime::entry::<ModelDetect>(NANODET.kind),
        sm_runtime::entry::<OracleDetect>(ORACLE.kind),
        sm_runtime::entry::<SegmentDepth>(SEGMENT_DEPTH.kind),
        sm_runtime::entry::<SegmentSam>(SEGMENT_SAM.kind),
        sm_runtime::entry::<SegmentOracle>(SEGMENT_ORACLE.kind),
        sm_runtime::entry::<Embed>(EMBED.kind),
        sm_runtime::entry::<DepthStage>(DEPTH_MODEL.kind),
    ]
}

/// A descriptor's defaults as the JSON object smrun hands the stage, plus `extra`.
#[cfg(test)]
pub(crate) fn test_defaults(
    d: &sm_graph::StageDescriptor,
    extra: &[(&str, serde_json::Value)],
) -> serde_json::Value {
    let mut v = sm_graph::default_params(d).expect("descriptor defaults");
    for (k, x) in extra {
        v[*k] = x.clone();
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::DetectConfig;
    use crate::objects::{MaskParams, ObjectParams};
    use crate::segment::SamConfig;

    use super::test_defaults as defaults;

    #[test]
    fn every_kind_has_an_entry_and_the_binary() {
        let kinds: Vec<&str> = entries().iter().map(|e| e.kind).collect();
        let declared: Vec<&str> = DESCRIPTORS.iter().map(|d| d.kind).collect();
        assert_eq!(kinds, declared);
        assert!(DESCRIPTORS.iter().all(|d| d.binary == "sm-perceive"));
    }

    #[test]
    fn model_detector_defaults_are_the_library_defaults() {
        for d in [CENTERNET, NANODET] {
            let p: ModelParams =
                serde_json::from_value(defaults(&d, &[])).expect("defaults decode");
            let lib = DetectConfig::default();
            assert_eq!(p.batch as usize, lib.batch_size);
            assert_eq!(p.score_threshold as f32, lib.score_threshold);
            assert_eq!(p.iou_threshold as f32, lib.iou_threshold);
            assert_eq!(p.max_detections as usize, lib.max_detections);
        }
    }

    #[test]
    fn the_oracle_needs_a_scene_and_nothing_else() {
        assert!(serde_json::from_value::<OracleParams>(defaults(&ORACLE, &[])).is_err());
        let p: OracleParams =
            serde_json::from_value(defaults(&ORACLE, &[("scene", "/s".into())])).expect("ok");
        assert_eq!((p.scene.to_str(), p.min_pixels), (Some("/s"), 100));
    }

    #[test]
    fn segment_defaults_are_the_library_defaults() {
        let p: DepthClusterParams =
            serde_json::from_value(defaults(&SEGMENT_DEPTH, &[])).expect("defaults decode");
        let lib = ObjectParams::default();
        let mask = MaskParams::default();
        assert_eq!(p.min_gap_m as f32, mask.min_gap_m);
        assert_eq!(p.relative_gap as f32, mask.relative_gap);
        assert_eq!(p.border_weight as f32, mask.border_weight);
        assert_eq!(p.floor_fraction as f32, mask.floor_fraction);
        assert_eq!(p.background_planes, mask.structure.is_some());
        assert_eq!(p.outlier_k as f32, lib.outlier_k);
        assert_eq!(p.stride as u32, lib.stride);
        assert_eq!(p.min_points as usize, lib.min_points);
        let s: SamParams =
            serde_json::from_value(defaults(&SEGMENT_SAM, &[])).expect("defaults decode");
        let sam = SamConfig::default();
        assert_eq!((s.encoder, s.decoder), (sam.encoder, sam.decoder));
        assert_eq!(s.batch as usize, sam.batch_size);
        assert_eq!(s.mask_threshold as f32, sam.mask_threshold);
    }

    #[test]
    fn embed_and_depth_defaults_decode() {
        let e: EmbedParams = serde_json::from_value(defaults(&EMBED, &[])).expect("embed");
        assert_eq!(e.batch, 8);
        let d: DepthParams = serde_json::from_value(defaults(&DEPTH_MODEL, &[])).expect("depth");
        assert_eq!(
            (d.model.as_str(), d.batch, d.max_frames),
            ("depth.anything_v2", 1, 256)
        );
        let unknown = defaults(&EMBED, &[("batch_size", 4.into())]);
        assert!(serde_json::from_value::<EmbedParams>(unknown).is_err());
    }

    #[test]
    fn depth_model_without_its_manifest_entry_names_the_entry() {
        let d: DepthParams = serde_json::from_value(defaults(&DEPTH_MODEL, &[])).expect("depth");
        let config: sm_graph::NodeConfig = serde_json::from_value(serde_json::json!({
            "run_id": "t", "graph": "g", "id": "depth", "kind": "depth.model",
            "params": {}, "inputs": {}, "outputs": {}, "out_dir": "/tmp",
            "iceoryx_prefix": "iox2_t_",
        }))
        .expect("node config");
        let err = match <DepthStage as sm_runtime::Stage>::new(d, &config) {
            Ok(_) => panic!("depth.model loaded without a model"),
            Err(e) => format!("{e:#}"),
        };
        assert!(err.contains("`depth.anything_v2`"), "{err}");
        assert!(err.contains("manifest.toml"), "{err}");
        assert!(err.contains("not listed"), "{err}");
    }
}
