//! The swappable samplers behind one interface: `sampler.iterative` (Algorithm 1) and the
//! baselines `sampler.uniform`, `sampler.all`, `sampler.exhaustive`.

use sm_messages::Grounding;

use crate::detect::{Detector, TimedDetector, Utility};
use crate::iterative::{select_above, IterativeParams, IterativeSearch};
use crate::kernel::{gaussian_kernel, SigmaBounds};
use crate::similarity::WindowSimilarity;
use crate::SamplerError;

/// What a sampler chose and what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Selected positions, ascending.
    pub selected: Vec<usize>,
    /// Utility per position (length = video length); what the budget buffer ranks by.
    pub utilities: Vec<f64>,
    /// Positions DETECT was run on.
    pub scored: Vec<usize>,
    /// Wall time spent inside DETECT.
    pub detector_ms: f64,
}

/// A key frame sampler over a video of `len` frames (positions `0..len`).
pub trait Sampler {
    /// Stage kind, e.g. `sampler.iterative`.
    fn name(&self) -> &'static str;
    fn sample(
        &mut self,
        len: usize,
        grounding: &Grounding,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
    ) -> Result<Selection, SamplerError>;
}

/// `sampler.iterative`: Algorithm 1.
#[derive(Debug, Clone, Default)]
pub struct IterativeSampler {
    pub params: IterativeParams,
}

impl Sampler for IterativeSampler {
    fn name(&self) -> &'static str {
        "sampler.iterative"
    }
    fn sample(
        &mut self,
        len: usize,
        grounding: &Grounding,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
    ) -> Result<Selection, SamplerError> {
        let mut timed = TimedDetector::new(detector);
        let mut search = IterativeSearch::new(len, grounding, self.params.clone())?;
        let out = search.run(&mut timed, similarity)?;
        Ok(Selection {
            selected: out.selected,
            utilities: out.scores,
            scored: out.scored,
            detector_ms: timed.ms,
        })
    }
}

/// `sampler.uniform`: `budget` evenly spaced frames, no detector.
#[derive(Debug, Clone)]
pub struct UniformSampler {
    pub budget: usize,
}

/// Centres of `budget` equal segments of `0..len`.
pub fn uniform_positions(len: usize, budget: usize) -> Vec<usize> {
    let b = budget.min(len);
    let mut out: Vec<usize> = (0..b)
        .map(|k| (((k as f64 + 0.5) * len as f64 / b as f64).floor() as usize).min(len - 1))
        .collect();
    out.dedup();
    out
}

impl Sampler for UniformSampler {
    fn name(&self) -> &'static str {
        "sampler.uniform"
    }
    fn sample(
        &mut self,
        len: usize,
        _grounding: &Grounding,
        _detector: &mut dyn Detector,
        _similarity: &mut dyn WindowSimilarity,
    ) -> Result<Selection, SamplerError> {
        let selected = uniform_positions(len, self.budget);
        Ok(flat_selection(len, selected))
    }
}

/// `sampler.all`: every frame at 1 fps (one frame per second of video), no detector.
#[derive(Debug, Clone)]
pub struct AllSampler {
    /// Frame rate of the video.
    pub fps: f64,
}

impl Sampler for AllSampler {
    fn name(&self) -> &'static str {
        "sampler.all"
    }
    fn sample(
        &mut self,
        len: usize,
        _grounding: &Grounding,
        _detector: &mut dyn Detector,
        _similarity: &mut dyn WindowSimilarity,
    ) -> Result<Selection, SamplerError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(SamplerError::BadParams(format!(
                "fps must be > 0, got {}",
                self.fps
            )));
        }
        let step = self.fps.round().max(1.0) as usize;
        Ok(flat_selection(len, (0..len).step_by(step).collect()))
    }
}

fn flat_selection(len: usize, selected: Vec<usize>) -> Selection {
    let mut utilities = vec![0.0; len];
    for &i in &selected {
        utilities[i] = 1.0;
    }
    Selection {
        selected,
        utilities,
        scored: Vec::new(),
        detector_ms: 0.0,
    }
}

/// `sampler.exhaustive`, the retrieval baseline: DETECT on every frame, the same kernel
/// utility `S` as Algorithm 1 from every hit, keep `S ≥ γ`. It is what Algorithm 1 would
/// reach with an unlimited iteration budget.
#[derive(Debug, Clone, Default)]
pub struct ExhaustiveSampler {
    pub params: IterativeParams,
}

impl Sampler for ExhaustiveSampler {
    fn name(&self) -> &'static str {
        "sampler.exhaustive"
    }
    fn sample(
        &mut self,
        len: usize,
        grounding: &Grounding,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
    ) -> Result<Selection, SamplerError> {
        let p = &self.params;
        p.validate()?;
        let utility = Utility::from_params(grounding, p);
        let bounds = SigmaBounds::new(p.window, p.band_k);
        let mut timed = TimedDetector::new(detector);
        let mut scores = vec![0.0; len];
        let all: Vec<usize> = (0..len).collect();
        for chunk in all.chunks(p.batch.max(1)) {
            for frame in timed.detect(chunk)? {
                let i = usize::try_from(frame.index).unwrap_or(usize::MAX);
                if i >= len {
                    return Err(SamplerError::FrameOutOfRange { position: i, len });
                }
                let Some(alpha) = utility.alpha(&frame.detections) else {
                    continue;
                };
                let sigma = bounds.sigma(similarity.window_similarity(i, p.window)?);
                let (first, kernel) = gaussian_kernel(i, sigma, bounds.k, len);
                for (o, k) in kernel.iter().enumerate() {
                    scores[first + o] += alpha * k;
                }
            }
        }
        Ok(Selection {
            selected: select_above(&scores, p.gamma),
            utilities: scores,
            scored: all,
            detector_ms: timed.ms,
        })
    }
}

/// Builds a sampler by stage kind; `budget` is the uniform baseline's frame count and `fps`
/// the video's frame rate for `sampler.all`.
pub fn sampler_by_name(
    name: &str,
    params: &IterativeParams,
    budget: usize,
    fps: f64,
) -> Result<Box<dyn Sampler>, SamplerError> {
    Ok(match name {
        "sampler.iterative" | "iterative" => Box::new(IterativeSampler {
            params: params.clone(),
        }),
        "sampler.uniform" | "uniform" => Box::new(UniformSampler { budget }),
        "sampler.all" | "all" => Box::new(AllSampler { fps }),
        "sampler.exhaustive" | "exhaustive" => Box::new(ExhaustiveSampler {
            params: params.clone(),
        }),
        other => return Err(SamplerError::UnknownSampler(other.to_string())),
    })
}
