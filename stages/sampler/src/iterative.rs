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
}

impl Default for IterativeParams {
    fn default() -> Self {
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
        }
    }
}

impl IterativeParams {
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
            utility: Utility::new(
                grounding,
                params.w_target,
                params.w_cue,
                params.min_confidence,
            ),
            scores: vec![0.0; len],
            unvisited: vec![true; len],
            p: vec![uniform; len],
            scored: Vec::new(),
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

    /// Lines 13-15: the frames whose utility reached γ.
    pub fn outcome(&self) -> SearchOutcome {
        SearchOutcome {
            scores: self.scores.clone(),
            scored: self.scored.clone(),
            selected: select_above(&self.scores, self.params.gamma),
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

    /// Draws up to `m` distinct unvisited frames with probability ∝ `P ⊙ N`; once the
    /// positive mass is used up inside a batch, the rest is drawn uniformly.
    fn sample(&mut self, m: usize) -> Vec<usize> {
        let mut weights: Vec<f64> = self
            .p
            .iter()
            .zip(&self.unvisited)
            .map(|(p, &u)| if u && p.is_finite() { p.max(0.0) } else { 0.0 })
            .collect();
        let mut open: Vec<bool> = self.unvisited.clone();
        let mut picked = Vec::with_capacity(m);
        while picked.len() < m {
            let total: f64 = weights.iter().sum();
            let choice = if total > 0.0 {
                let mut x = self.rng.random::<f64>() * total;
                let mut chosen = None;
                for (i, w) in weights.iter().enumerate() {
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
                let left: Vec<usize> = (0..open.len()).filter(|&i| open[i]).collect();
                if left.is_empty() {
                    None
                } else {
                    Some(left[self.rng.random_range(0..left.len())])
                }
            };
            let Some(i) = choice else { break };
            weights[i] = 0.0;
            open[i] = false;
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
