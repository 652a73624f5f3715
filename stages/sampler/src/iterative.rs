//! Algorithm 1 (iterative key frame selection) as a resumable search.
//!
//! One [`IterativeSearch::step`] is one pass of the `while B > 0` loop: SAMPLE m frames from
//! `P ⊙ N`, DETECT them, add a similarity-width Gaussian kernel scaled by α_i for every frame
//! that shows a target or cue, mask the visited frames, renormalise P. Keeping the state in a
//! struct lets the stage run more iterations later (a larger budget, new frames).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_messages::Grounding;

use crate::detect::{Detector, Utility};
use crate::kernel::{gaussian_kernel, SigmaBounds};
use crate::similarity::WindowSimilarity;
use crate::SamplerError;

/// Parameters of Algorithm 1, defaults from Section 4 and Appendix C.
#[derive(Debug, Clone, PartialEq)]
pub struct IterativeParams {
    /// Search iterations; the algorithm's `B` counts frames, `B = iterations · m` (20).
    pub iterations: usize,
    /// Select batch `m`: frames scored per iteration.
    pub batch: usize,
    /// Utility threshold γ for selection (1.5).
    pub gamma: f64,
    /// Similarity window `r` (3).
    pub window: usize,
    /// Band multiplier `k` (2): σ ∈ [1/k, r/k].
    pub band_k: f64,
    /// Target weight `w_T` (> `w_cue`). 3 lets a target detected at confidence ≥ 0.5 reach
    /// γ = 1.5 by itself, and its neighbours too when the window is similar (σ ≈ 1.3 on the
    /// rendered scenes gives 3·e^{−1/2σ²} = 2.2 at distance 1).
    pub w_target: f64,
    /// Cue weight `w_C` (> 0): a cue alone reaches γ only at full weight and confidence.
    pub w_cue: f64,
    /// Detections below this confidence do not count.
    pub min_confidence: f64,
    /// Seed of SAMPLE's generator: the same seed gives the same selection.
    pub seed: u64,
    /// Off (the paper): P = NORMALIZE(S ⊙ N). On: frames already at `S ≥ γ` are masked out
    /// of P as well — scoring them cannot change their own selection, so the batch goes to
    /// the frames around them instead. A variant measured against the paper's rule in the
    /// benchmark (`iterative.mask_selected`).
    pub mask_selected: bool,
    /// Exploration share ε ∈ [0, 1] of SAMPLE: draws come from
    /// `(1 − ε)·NORMALIZE(S ⊙ N) + ε·uniform(N)`. 0 is the paper (uniform only while `S ⊙ N`
    /// is all zero), so segments far from the first hits are found only once the frontier
    /// around them is exhausted.
    pub explore: f64,
    /// Smallest temporal distance between a newly sampled frame and every frame already
    /// scored or drawn into the same batch (1 = the paper: only the frame itself is masked;
    /// relaxed when no other frame is left). Neighbours of a scored frame carry little new
    /// evidence under temporal locality. With a gap > 1 a frame's sampling weight is the
    /// best utility within the gap of it, `max_{|x−j|<gap} S[x]`, since the kernel of a hit
    /// rarely reaches past the gap.
    pub min_gap: usize,
    /// Off (the paper): line 13 keeps every frame at `S ≥ γ`. On: a frame DETECT scored and
    /// found no target or cue in is not selected, whatever its neighbours' kernels add.
    pub drop_scored_misses: bool,
    /// Off (the paper): cues weigh `w_C` always. On: when the grounding has no target at all
    /// (room size, "what is in this room"), its cues are weighted `w_T`. Cue weights are
    /// small (grounding scales them under every target), so with `w_C` a cue-only question
    /// can reach γ only where several cues overlap and selects almost no frames.
    pub promote_cues: bool,
}

impl Default for IterativeParams {
    /// The paper's parameters with the departures `smrun bench sampler` chose (see the crate
    /// docs): [`Self::mask_selected`], [`Self::min_gap`], [`Self::promote_cues`].
    /// [`Self::explore`] and [`Self::drop_scored_misses`] measured no better than the paper
    /// and stay off. [`Self::paper`] is the exact rule.
    fn default() -> Self {
        Self {
            mask_selected: true,
            min_gap: 3,
            promote_cues: true,
            ..Self::paper()
        }
    }
}

impl IterativeParams {
    /// Algorithm 1 exactly as the paper gives it, with its defaults.
    pub fn paper() -> Self {
        Self {
            iterations: 20,
            batch: 4,
            gamma: 1.5,
            window: 3,
            band_k: 2.0,
            w_target: 3.0,
            w_cue: 1.5,
            min_confidence: 0.0,
            seed: 0,
            mask_selected: false,
            explore: 0.0,
            min_gap: 1,
            drop_scored_misses: false,
            promote_cues: false,
        }
    }

    /// Rejects parameter sets that break the algorithm's assumptions.
    pub fn validate(&self) -> Result<(), SamplerError> {
        let bad = |why: &str| Err(SamplerError::BadParams(why.to_string()));
        if self.batch == 0 {
            return bad("select batch m must be > 0");
        }
        if !(self.w_target > self.w_cue && self.w_cue > 0.0) {
            return bad("weights must satisfy w_target > w_cue > 0");
        }
        if !(self.gamma.is_finite() && self.band_k > 0.0 && self.band_k.is_finite()) {
            return bad("gamma must be finite and band_k > 0");
        }
        if !(0.0..=1.0).contains(&self.explore) {
            return bad("explore must be in [0, 1]");
        }
        if self.min_gap == 0 {
            return bad("min_gap must be >= 1");
        }
        Ok(())
    }

    /// The batch that makes `iterations` passes score about `fraction` of `len` frames
    /// (Table 8: 20 iterations scored 26.1% of the frames).
    pub fn batch_for_fraction(len: usize, iterations: usize, fraction: f64) -> usize {
        let it = iterations.max(1) as f64;
        ((len as f64 * fraction.clamp(0.0, 1.0) / it).round() as usize).max(1)
    }
}

/// The result of a search: per-frame utility `S`, the frames DETECT saw, and the frames with
/// `S ≥ γ` (ascending).
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOutcome {
    pub scores: Vec<f64>,
    pub scored: Vec<usize>,
    pub selected: Vec<usize>,
}

/// State of Algorithm 1 over a video of `len` frames.
pub struct IterativeSearch {
    params: IterativeParams,
    bounds: SigmaBounds,
    utility: Utility,
    /// Accumulated utility `S`.
    scores: Vec<f64>,
    /// `N`: true while the frame has not been scored.
    unvisited: Vec<bool>,
    /// Sampling distribution `P` (before masking).
    p: Vec<f64>,
    scored: Vec<usize>,
    /// True for frames DETECT scored and found no target or cue in.
    missed: Vec<bool>,
    iterations_left: usize,
    rng: ChaCha8Rng,
}

impl IterativeSearch {
    pub fn new(
        len: usize,
        grounding: &Grounding,
        params: IterativeParams,
    ) -> Result<Self, SamplerError> {
        params.validate()?;
        let uniform = if len == 0 { 0.0 } else { 1.0 / len as f64 };
        Ok(Self {
            bounds: SigmaBounds::new(params.window, params.band_k),
            utility: Utility::from_params(grounding, &params),
            scores: vec![0.0; len],
            unvisited: vec![true; len],
            p: vec![uniform; len],
            scored: Vec::new(),
            missed: vec![false; len],
            iterations_left: params.iterations,
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            params,
        })
    }

    /// Grants `n` more iterations (e.g. after a budget increase).
    pub fn extend(&mut self, n: usize) {
        self.iterations_left += n;
    }

    /// Accumulated utility `S` so far.
    pub fn scores(&self) -> &[f64] {
        &self.scores
    }

    /// Frames scored so far, in the order they were scored.
    pub fn scored(&self) -> &[usize] {
        &self.scored
    }

    /// One iteration of the while loop. Returns false when the iteration budget is spent or
    /// every frame has been scored.
    pub fn step(
        &mut self,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
    ) -> Result<bool, SamplerError> {
        if self.iterations_left == 0 || !self.unvisited.iter().any(|&u| u) {
            return Ok(false);
        }
        // Line 3: I ← SAMPLE(P ⊙ N, m); B ← B − m.
        let batch = self.sample(self.params.batch);
        self.iterations_left -= 1;
        // Line 4: DETECT(V[I]).
        let detections = detector.detect(&batch)?;
        for &i in &batch {
            // Every scored frame is masked: scoring it again would give the same answer.
            self.unvisited[i] = false;
            self.scored.push(i);
        }
        let len = self.scores.len();
        for frame in detections {
            let i = usize::try_from(frame.index).unwrap_or(usize::MAX);
            if !batch.contains(&i) {
                return Err(SamplerError::Detector(format!(
                    "detector answered frame {} that was not asked for",
                    frame.index
                )));
            }
            // Line 5: only frames that show a target or cue.
            let Some(alpha) = self.utility.alpha(&frame.detections) else {
                self.missed[i] = true;
                continue;
            };
            // Lines 6-8: σ_i from the windowed similarity (Eq. 1), kernel K_i.
            let s = similarity.window_similarity(i, self.params.window)?;
            let sigma = self.bounds.sigma(s);
            let (first, kernel) = gaussian_kernel(i, sigma, self.bounds.k, len);
            // Lines 9-11: S ← S + α_i K_i.
            for (offset, k) in kernel.iter().enumerate() {
                self.scores[first + offset] += alpha * k;
            }
        }
        // Line 12: P ← NORMALIZE(S ⊙ N).
        self.renormalise();
        Ok(true)
    }

    /// Runs until the iteration budget is spent.
    pub fn run(
        &mut self,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
    ) -> Result<SearchOutcome, SamplerError> {
        while self.step(detector, similarity)? {}
        Ok(self.outcome())
    }

    /// Lines 13-15: the frames whose utility reached γ (without the frames DETECT found
    /// empty, with [`IterativeParams::drop_scored_misses`]).
    pub fn outcome(&self) -> SearchOutcome {
        let mut selected = select_above(&self.scores, self.params.gamma);
        if self.params.drop_scored_misses {
            selected.retain(|&i| !self.missed[i]);
        }
        SearchOutcome {
            scores: self.scores.clone(),
            scored: self.scored.clone(),
            selected,
        }
    }

    fn renormalise(&mut self) {
        let gamma = self.params.gamma;
        let mask = self.params.mask_selected;
        let open = |s: f64, u: bool| u && !(mask && s >= gamma);
        let total: f64 = self
            .scores
            .iter()
            .zip(&self.unvisited)
            .filter(|(s, &u)| open(**s, u))
            .map(|(s, _)| s.max(0.0))
            .sum();
        if total > 0.0 && total.is_finite() {
            for (p, (s, &u)) in self
                .p
                .iter_mut()
                .zip(self.scores.iter().zip(&self.unvisited))
            {
                *p = if open(*s, u) { s.max(0.0) / total } else { 0.0 };
            }
        } else {
            // S ⊙ N is all zero: nothing to exploit, explore uniformly.
            let left = self.unvisited.iter().filter(|&&u| u).count().max(1) as f64;
            for (p, &u) in self.p.iter_mut().zip(&self.unvisited) {
                *p = if u { 1.0 / left } else { 0.0 };
            }
        }
    }

    /// Draws up to `m` distinct unvisited frames with probability ∝
    /// `(1 − ε)·P ⊙ N + ε·uniform(N)` among the frames at least `min_gap` from every scored
    /// or already drawn frame (the gap is relaxed when nothing else is left); once the
    /// positive mass is used up inside a batch, the rest is drawn uniformly.
    fn sample(&mut self, m: usize) -> Vec<usize> {
        let len = self.unvisited.len();
        let reach = self.params.min_gap.saturating_sub(1);
        let mut near = vec![false; len];
        let mark = |near: &mut Vec<bool>, c: usize| {
            let last = (c + reach).min(len.saturating_sub(1));
            for n in &mut near[c.saturating_sub(reach)..=last] {
                *n = true;
            }
        };
        if reach > 0 {
            for &v in &self.scored {
                mark(&mut near, v);
            }
        }
        let gamma = self.params.gamma;
        let masked = |i: usize, s: &[f64]| self.params.mask_selected && s[i] >= gamma;
        let explore = self.params.explore;
        // With a gap, the frames next to a hit are out of reach; the evidence of a frame is
        // then the best utility within the gap of it, so the search still extends a found
        // segment, one gap further out (`max_{|x−j|<gap} S[x]`; the paper's P without one).
        let evidence: Vec<f64> = if reach > 0 {
            (0..len)
                .map(|j| {
                    let last = (j + reach).min(len.saturating_sub(1));
                    self.scores[j.saturating_sub(reach)..=last]
                        .iter()
                        .fold(0.0_f64, |a, &b| a.max(b))
                })
                .collect()
        } else {
            Vec::new()
        };
        let mut candidate: Vec<bool> = self.unvisited.clone();
        let mut picked = Vec::with_capacity(m);
        while picked.len() < m {
            let free: Vec<usize> = (0..len).filter(|&i| candidate[i] && !near[i]).collect();
            let pool: Vec<usize> = if free.is_empty() {
                (0..len).filter(|&i| candidate[i]).collect()
            } else {
                free
            };
            if pool.is_empty() {
                break;
            }
            let open = pool.iter().filter(|&&i| !masked(i, &self.scores)).count();
            let base: Vec<f64> = pool
                .iter()
                .map(|&i| {
                    let b = if masked(i, &self.scores) {
                        0.0
                    } else if reach > 0 {
                        evidence[i]
                    } else {
                        self.p[i]
                    };
                    if b.is_finite() {
                        b.max(0.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let base_total: f64 = base.iter().sum();
            let exploit = if base_total > 0.0 { 1.0 - explore } else { 0.0 };
            let share = if open > 0 {
                (1.0 - exploit) / open as f64
            } else {
                0.0
            };
            let weights: Vec<f64> = pool
                .iter()
                .zip(&base)
                .map(|(&i, &b)| {
                    if masked(i, &self.scores) {
                        0.0
                    } else if base_total > 0.0 {
                        exploit * b / base_total + share
                    } else {
                        share
                    }
                })
                .collect();
            let total: f64 = weights.iter().sum();
            let choice = if total > 0.0 {
                let mut x = self.rng.random::<f64>() * total;
                let mut chosen = None;
                for (&i, w) in pool.iter().zip(&weights) {
                    if *w <= 0.0 {
                        continue;
                    }
                    chosen = Some(i);
                    if x < *w {
                        break;
                    }
                    x -= w;
                }
                chosen
            } else {
                Some(pool[self.rng.random_range(0..pool.len())])
            };
            let Some(i) = choice else { break };
            candidate[i] = false;
            if reach > 0 {
                mark(&mut near, i);
            }
            picked.push(i);
        }
        picked
    }
}

/// Frames with utility ≥ γ, ascending.
pub fn select_above(scores: &[f64], gamma: f64) -> Vec<usize> {
    scores
        .iter()
        .enumerate()
        .filter(|(_, &s)| s >= gamma)
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::similarity::PrecomputedSimilarity;
    use sm_messages::{Detection, Detections, WeightedLabel};

    /// Distance of the second scored frame from the first, when every frame shows the target
    /// and every window similarity is 0.5 (σ = 1, band ±2: S = 3 at the hit, 1.82 at ±1,
    /// 0.41 at ±2, 0 beyond).
    fn second_step_distances(params: IterativeParams) -> Vec<usize> {
        let len = 101;
        let g = Grounding {
            targets: vec![WeightedLabel {
                label: "chair".into(),
                phrase: "chair".into(),
                weight: 1.0,
            }],
            cues: vec![],
        };
        let mut det = |p: &[usize]| -> Vec<Detections> {
            p.iter()
                .map(|&i| Detections {
                    index: i as u64,
                    detections: vec![Detection {
                        bbox: [0.0; 4],
                        label: "chair".into(),
                        score: 1.0,
                    }],
                    source: "test".into(),
                })
                .collect()
        };
        (0..60)
            .map(|seed| {
                let p = IterativeParams {
                    iterations: 2,
                    batch: 1,
                    seed,
                    ..params.clone()
                };
                let mut s = IterativeSearch::new(len, &g, p).unwrap();
                let mut sim = PrecomputedSimilarity(vec![0.5; len]);
                while s.step(&mut det, &mut sim).unwrap() {}
                s.scored()[0].abs_diff(s.scored()[1])
            })
            .collect()
    }

    #[test]
    fn second_draw_follows_the_kernel_one_gap_out() {
        // The paper: P ∝ S over unvisited frames, i.e. the kernel's support ±1, ±2.
        let paper = second_step_distances(IterativeParams::paper());
        assert!(paper.iter().all(|d| (1..=2).contains(d)), "{paper:?}");
        assert!(paper.iter().filter(|&&d| d == 1).count() > paper.len() / 2);
        // Masking selected frames (±1 are at 1.82 ≥ γ) leaves ±2.
        let masked = second_step_distances(IterativeParams {
            mask_selected: true,
            ..IterativeParams::paper()
        });
        assert!(masked.iter().all(|&d| d == 2), "{masked:?}");
        // Gap 3: the weight of j is the best S within 2 of it: 1.82 at ±3, 0.41 at ±4.
        let gapped = second_step_distances(IterativeParams::default());
        assert!(gapped.iter().all(|d| (3..=4).contains(d)), "{gapped:?}");
        let at_3 = gapped.iter().filter(|&&d| d == 3).count();
        assert!(at_3 * 10 >= gapped.len() * 6, "{gapped:?}");
    }

    #[test]
    fn exploration_share_draws_past_the_evidence() {
        // ε = 1: the draw ignores S and is uniform among the free frames (≥ 3 away), so
        // most second draws land beyond the evidence at ±3, ±4.
        let blind = second_step_distances(IterativeParams {
            explore: 1.0,
            ..IterativeParams::default()
        });
        assert!(blind.iter().all(|&d| d >= 3), "{blind:?}");
        assert!(blind.iter().filter(|&&d| d > 4).count() * 10 >= blind.len() * 8);
    }

    #[test]
    fn new_parameters_are_validated() {
        let bad_explore = IterativeParams {
            explore: 1.5,
            ..IterativeParams::default()
        };
        assert!(bad_explore.validate().is_err());
        let bad_gap = IterativeParams {
            min_gap: 0,
            ..IterativeParams::default()
        };
        assert!(bad_gap.validate().is_err());
        assert!(IterativeParams::default().validate().is_ok());
        assert!(IterativeParams::paper().validate().is_ok());
    }
}
