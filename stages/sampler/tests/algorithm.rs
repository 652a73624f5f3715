//! Algorithm 1 end to end on hand-built videos where the answer can be worked out by hand.

use std::collections::{BTreeMap, BTreeSet};

use sm_messages::{Detection, Detections, Grounding, WeightedLabel};
use sm_sampler::*;

fn wl(label: &str, weight: f64) -> WeightedLabel {
    WeightedLabel {
        label: label.into(),
        phrase: label.into(),
        weight,
    }
}

fn grounding() -> Grounding {
    Grounding {
        targets: vec![wl("chair", 1.0)],
        cues: vec![wl("tv", 1.0)],
    }
}

/// A detector that reports `labels[p]` (confidence 1) for position p.
fn scripted(labels: Vec<Vec<&'static str>>) -> impl FnMut(&[usize]) -> Vec<Detections> {
    move |positions: &[usize]| {
        positions
            .iter()
            .map(|&p| Detections {
                index: p as u64,
                detections: labels[p]
                    .iter()
                    .map(|l| Detection {
                        bbox: [0.0; 4],
                        label: l.to_string(),
                        score: 1.0,
                    })
                    .collect(),
                source: "test".into(),
            })
            .collect()
    }
}

/// One iteration scoring every frame, with w_T = 2, w_C = 1 so the sums below are easy.
fn one_pass(len: usize) -> IterativeParams {
    IterativeParams {
        iterations: 1,
        batch: len,
        w_target: 2.0,
        w_cue: 1.0,
        ..IterativeParams::default()
    }
}

#[test]
fn hand_built_scores_select_the_known_set() {
    // Target at 3, cue at 7; frame 3's window is fully similar (σ = 1.5, band ±3), frame 7's
    // is dissimilar (σ = 0.5, band ±1).
    let mut labels = vec![vec![]; 10];
    labels[3] = vec!["chair"];
    labels[7] = vec!["tv"];
    let mut sim = vec![0.0; 10];
    sim[3] = 1.0;
    let mut search = IterativeSearch::new(10, &grounding(), one_pass(10)).unwrap();
    let out = search
        .run(&mut scripted(labels), &mut PrecomputedSimilarity(sim))
        .unwrap();
    let g = |d: f64, s: f64| (-(d * d) / (2.0 * s * s)).exp();
    let expected = [
        2.0 * g(3.0, 1.5),
        2.0 * g(2.0, 1.5),
        2.0 * g(1.0, 1.5),
        2.0,
        2.0 * g(1.0, 1.5),
        2.0 * g(2.0, 1.5),
        2.0 * g(3.0, 1.5) + g(1.0, 0.5),
        1.0,
        g(1.0, 0.5),
        0.0,
    ];
    for (i, (s, e)) in out.scores.iter().zip(expected).enumerate() {
        assert!((s - e).abs() < 1e-12, "S[{i}] = {s}, expected {e}");
    }
    // 2·exp(−1/4.5) = 1.60 ≥ γ: the neighbours of the target are selected unscored-by-need;
    // the cue alone (α = 1) is not.
    assert_eq!(out.selected, vec![2, 3, 4]);
    assert_eq!(out.scored.len(), 10);
}

#[test]
fn scored_misses_can_be_kept_out_of_the_selection() {
    // Targets at 3 and 5, frame 4 scored and empty; σ = 1.5: S[4] = 2 · 2·e^{−1/4.5} = 3.2.
    let mut labels = vec![vec![]; 9];
    labels[3] = vec!["chair"];
    labels[5] = vec!["chair"];
    let run = |drop: bool| {
        let params = IterativeParams {
            drop_scored_misses: drop,
            ..one_pass(9)
        };
        let mut s = IterativeSearch::new(9, &grounding(), params).unwrap();
        s.run(
            &mut scripted(labels.clone()),
            &mut PrecomputedSimilarity(vec![1.0; 9]),
        )
        .unwrap()
    };
    // The paper's line 13 keeps every frame at S ≥ γ, the empty frame 4 included.
    assert_eq!(run(false).selected, vec![2, 3, 4, 5, 6]);
    assert_eq!(run(true).selected, vec![3, 5]);
}

#[test]
fn neighbouring_cues_accumulate_past_gamma() {
    let mut labels = vec![vec![]; 8];
    labels[4] = vec!["tv"];
    labels[5] = vec!["tv"];
    let mut search = IterativeSearch::new(8, &grounding(), one_pass(8)).unwrap();
    let out = search
        .run(
            &mut scripted(labels),
            &mut PrecomputedSimilarity(vec![1.0; 8]),
        )
        .unwrap();
    // Each cue frame: 1 + exp(−1/4.5) = 1.80 ≥ 1.5; frame 3: exp(−1/4.5) + exp(−4/4.5) = 1.21.
    assert_eq!(out.selected, vec![4, 5]);
}

#[test]
fn search_zooms_in_on_hits_and_never_rescores() {
    // 200 frames, objects only in 90..110.
    let len = 200;
    let labels: Vec<Vec<&'static str>> = (0..len)
        .map(|p| {
            if (90..110).contains(&p) {
                vec!["chair"]
            } else {
                vec![]
            }
        })
        .collect();
    // The paper's SAMPLE (P ∝ S over unvisited frames); the spaced search is tested below.
    let params = IterativeParams {
        iterations: 20,
        batch: 3,
        seed: 7,
        ..IterativeParams::paper()
    };
    let run = |seed: u64| {
        let mut p = params.clone();
        p.seed = seed;
        let mut s = IterativeSearch::new(len, &grounding(), p).unwrap();
        s.run(
            &mut scripted(labels.clone()),
            &mut PrecomputedSimilarity(vec![0.9; len]),
        )
        .unwrap()
    };
    let out = run(7);
    assert_eq!(out.scored.len(), 60);
    let distinct: BTreeSet<usize> = out.scored.iter().copied().collect();
    assert_eq!(distinct.len(), 60, "a frame was scored twice");
    // Same seed, same result.
    assert_eq!(run(7), out);
    // Once the segment is found, most scoring happens inside it: far more than the
    // 10% a uniform draw would put there.
    let inside = out.scored.iter().filter(|p| (88..112).contains(*p)).count();
    assert!(
        inside >= 18,
        "only {inside} of 60 scored frames near the objects"
    );
    // Every selected frame is in or next to the object segment.
    assert!(out.selected.iter().all(|p| (86..114).contains(p)));
    assert!(out.selected.len() >= 15);
}

#[test]
fn samplers_share_one_interface() {
    let len = 30;
    let labels: Vec<Vec<&'static str>> = (0..len)
        .map(|p| if p % 10 == 5 { vec!["chair"] } else { vec![] })
        .collect();
    let mut det = scripted(labels);
    let mut sim = PrecomputedSimilarity(vec![0.0; len]);
    let params = IterativeParams::default();
    let all = sampler_by_name("sampler.all", &params, 5, 10.0)
        .unwrap()
        .sample(len, &grounding(), &mut det, &mut sim)
        .unwrap();
    assert_eq!(all.selected, vec![0, 10, 20]);
    assert!(all.scored.is_empty());
    let uni = sampler_by_name("sampler.uniform", &params, 3, 10.0)
        .unwrap()
        .sample(len, &grounding(), &mut det, &mut sim)
        .unwrap();
    assert_eq!(uni.selected, vec![5, 15, 25]);
    let ex = sampler_by_name("sampler.exhaustive", &params, 3, 10.0)
        .unwrap()
        .sample(len, &grounding(), &mut det, &mut sim)
        .unwrap();
    assert_eq!(ex.selected, vec![5, 15, 25]);
    assert_eq!(ex.scored.len(), len);
    assert!(sampler_by_name("sampler.nope", &params, 3, 10.0).is_err());
}

#[test]
fn bench_reports_every_sampler_with_the_oracle() {
    // Two object segments in 240 frames.
    let len = 240;
    let visibility: Vec<BTreeMap<String, u64>> = (0..len)
        .map(|p| {
            let mut m = BTreeMap::new();
            if (40..60).contains(&p) {
                m.insert("chair".to_string(), 5000);
            }
            if (150..165).contains(&p) {
                m.insert("tv".to_string(), 3000);
            }
            m.insert("bed".to_string(), 9000);
            m
        })
        .collect();
    let scene = BenchScene {
        name: "synthetic".into(),
        visibility,
        grounding: grounding(),
        similarity: vec![0.9; len],
        fps: 10.0,
        instances: vec![],
    };
    let report = bench_sampler(&[scene], &BenchConfig::default()).unwrap();
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["detector"], "detect.oracle");
    for name in ["iterative", "uniform", "all", "exhaustive"] {
        let s = &json["samplers"][name];
        for key in [
            "precision",
            "recall",
            "f1",
            "scored_fraction",
            "detector_ms",
        ] {
            assert!(s[key].is_number(), "{name}.{key} missing");
        }
    }
    let it = report.samplers["iterative"];
    let uni = report.samplers["uniform"];
    let ex = report.samplers["exhaustive"];
    assert!((it.scored_fraction - 0.25).abs() < 0.01);
    assert!((ex.scored_fraction - 1.0).abs() < 1e-12);
    assert!(it.precision > 0.9, "{it:?}");
    assert!(it.f1 > uni.f1, "iterative {it:?} uniform {uni:?}");
    let w = report.warm_transitions;
    assert_eq!(w.kept_min_minus_one, w.transitions);
}

#[test]
fn mask_selected_sends_the_batch_past_selected_frames() {
    use std::cell::RefCell;
    use std::rc::Rc;
    // Objects in 20..40 of 60 frames; similar windows (σ = 1.5).
    let len = 60;
    let labels: Vec<Vec<&'static str>> = (0..len)
        .map(|p| {
            if (20..40).contains(&p) {
                vec!["chair"]
            } else {
                vec![]
            }
        })
        .collect();
    for mask in [false, true] {
        let mut violations = 0;
        for seed in 0..10 {
            let asked = Rc::new(RefCell::new(Vec::new()));
            let log = Rc::clone(&asked);
            let mut inner = scripted(labels.clone());
            let mut det = move |p: &[usize]| {
                log.borrow_mut().extend_from_slice(p);
                inner(p)
            };
            let params = IterativeParams {
                iterations: 30,
                batch: 1,
                seed,
                mask_selected: mask,
                ..IterativeParams::paper()
            };
            let mut s = IterativeSearch::new(len, &grounding(), params).unwrap();
            let mut sim = PrecomputedSimilarity(vec![1.0; len]);
            loop {
                let before: Vec<f64> = s.scores().to_vec();
                let scored: BTreeSet<usize> = s.scored().iter().copied().collect();
                let open_below =
                    (0..len).any(|i| !scored.contains(&i) && before[i] > 0.0 && before[i] < 1.5);
                asked.borrow_mut().clear();
                if !s.step(&mut det, &mut sim).unwrap() {
                    break;
                }
                let p = asked.borrow()[0];
                if open_below && before[p] >= 1.5 {
                    violations += 1;
                }
            }
        }
        if mask {
            assert_eq!(
                violations, 0,
                "masked search sampled an already selected frame"
            );
        } else {
            // The paper's rule samples already-selected neighbours most of the time.
            assert!(violations > 20, "only {violations}");
        }
    }
}

/// Segment `lo..hi` of `len` frames holds the target; everything else is empty.
fn segment(len: usize, lo: usize, hi: usize) -> Vec<Vec<&'static str>> {
    (0..len)
        .map(|p| {
            if (lo..hi).contains(&p) {
                vec!["chair"]
            } else {
                vec![]
            }
        })
        .collect()
}

#[test]
fn spaced_search_keeps_its_gap_and_extends_found_segments() {
    // 300 frames, the target only in 140..170; 30 frames scored (10%).
    let len = 300;
    let labels = segment(len, 140, 170);
    let run = |params: IterativeParams| {
        let mut s = IterativeSearch::new(len, &grounding(), params).unwrap();
        s.run(
            &mut scripted(labels.clone()),
            &mut PrecomputedSimilarity(vec![0.8; len]),
        )
        .unwrap()
    };
    let base = IterativeParams {
        iterations: 15,
        batch: 2,
        ..IterativeParams::default()
    };
    assert_eq!(base.min_gap, 3);
    let (mut found_spaced, mut found_blind) = (0usize, 0usize);
    for seed in 0..20 {
        let out = run(IterativeParams {
            seed,
            ..base.clone()
        });
        assert_eq!(out.scored.len(), 30);
        let mut scored = out.scored.clone();
        scored.sort_unstable();
        // No two scored frames closer than the gap (there is room for all 30).
        assert!(scored.windows(2).all(|w| w[1] - w[0] >= 3), "{scored:?}");
        found_spaced += out
            .selected
            .iter()
            .filter(|p| (140..170).contains(*p))
            .count();
        // The same gap with the evidence ignored (ε = 1: uniform among the free frames).
        let blind = run(IterativeParams {
            seed,
            explore: 1.0,
            ..base.clone()
        });
        found_blind += blind
            .selected
            .iter()
            .filter(|p| (140..170).contains(*p))
            .count();
    }
    // Following the evidence one gap outward covers far more of the segment than spreading
    // the same detector calls blindly.
    assert!(
        found_spaced as f64 >= 1.5 * found_blind as f64,
        "spaced {found_spaced} vs blind {found_blind}"
    );
}

#[test]
fn departures_beat_the_paper_on_sparse_videos_too() {
    // The benchmark scenes are dense (most frames show a target or cue); here the targets
    // fill 15 % and 7 % of the video. The defaults must not trade that regime away.
    for (len, segs) in [
        (240usize, vec![(40usize, 60usize), (150, 165)]),
        (600, vec![(100, 112), (380, 390), (500, 520)]),
    ] {
        let visibility: Vec<BTreeMap<String, u64>> = (0..len)
            .map(|p| {
                let mut m = BTreeMap::new();
                if segs.iter().any(|(a, b)| (*a..*b).contains(&p)) {
                    m.insert("chair".to_string(), 5000);
                }
                m
            })
            .collect();
        let scene = BenchScene {
            name: "sparse".into(),
            visibility,
            grounding: grounding(),
            similarity: vec![0.8; len],
            fps: 10.0,
            instances: vec![],
        };
        for fraction in [0.1, 0.25] {
            let cfg = BenchConfig {
                scored_fraction: Some(fraction),
                seeds: (0..10).collect(),
                budget: 0,
                ..BenchConfig::default()
            };
            let r = bench_sampler(std::slice::from_ref(&scene), &cfg).unwrap();
            let (ours, paper) = (r.samplers["iterative"].f1, r.samplers["iterative.paper"].f1);
            let uniform = r.samplers["uniform"].f1;
            assert!(
                ours >= paper - 0.01,
                "{len} frames, {fraction}: {ours} vs paper {paper}"
            );
            if fraction < 0.2 {
                // Short of detector calls, spacing them is worth more.
                assert!(
                    ours > paper + 0.05,
                    "{len} frames, {fraction}: {ours} vs {paper}"
                );
            }
            assert!(ours > uniform + 0.5, "{ours} vs uniform {uniform}");
        }
    }
}
