//! Pairwise alignment (paper §5.1): matches inside task-object boxes, lifted to 3D with each
//! frame's depth, then a rigid `b_from_a` by weighted Kabsch inside RANSAC.

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_messages::{Detections, Grounding};

use crate::camera::{check_intrinsics, unproject};
use crate::consistency::{depth_consistency, label_consistency};
use crate::error::PairFailure;
use crate::icp::{refine_icp, IcpParams, IcpRefusal};
use crate::kabsch::fit_rigid_weighted;
use crate::reprojection::{refine_reprojection, ReprojectionParams};

use crate::view::pair_variance;
pub use crate::view::{Correspondence, DepthNoise, FrameView, PixelMatch};

/// Tuning of [`align_pair`].
#[derive(Debug, Clone, PartialEq)]
pub struct PairParams {
    /// Fewer usable 3D correspondences than this is [`PairFailure::TooFewMatches`].
    pub min_matches: usize,
    /// Fewer inliers than this is [`PairFailure::TooFewInliers`].
    pub min_inliers: usize,
    /// Inliers / usable correspondences below this is also too few inliers.
    pub min_inlier_ratio: f64,
    /// Depth error model of the frames' depth source.
    pub depth_noise: DepthNoise,
    /// Each match's depth is fitted over a `(2·r+1)²` pixel window of its surface
    /// (0: the pixel under the keypoint alone).
    pub depth_window_px: usize,
    /// The fitted depths' error as a share of one pixel's (`depth_noise`), when that noise
    /// is per pixel: thresholds and weights of the correspondences follow it, the depth-map
    /// checks keep `depth_noise`. Less than `1/(2r+1)` would claim more than the window
    /// holds; the default leaves room for pixels the fit drops and for noise that is not
    /// quite independent.
    pub depth_window_noise: f64,
    /// A residual within this many standard deviations (of both ends' depth error) is an
    /// inlier (isotropic model, used when `pixel_sigma_px` is `None`).
    pub inlier_sigmas: f64,
    /// Matcher keypoint noise in pixels. When set, a residual is judged by its Mahalanobis
    /// distance under an anisotropic model: each lifted point is uncertain by the depth
    /// error along its viewing ray but only by `pixel_sigma_px · z / f` across it. The
    /// isotropic model lets far matches err sideways by tens of centimetres, which admits
    /// wrong matches as inliers and tilts the fit by degrees.
    pub pixel_sigma_px: Option<f64>,
    /// Squared Mahalanobis distance below which a residual is an inlier (anisotropic model;
    /// 11.34 is the 99 % quantile of χ² with 3 degrees of freedom).
    pub inlier_chi2: f64,
    pub max_iterations: usize,
    /// RANSAC stops early once this confidence of having drawn an all-inlier sample.
    pub confidence: f64,
    pub seed: u64,
    /// Re-fit / re-classify rounds on the inliers after RANSAC.
    pub refine_rounds: usize,
    /// Second principal spread of the inliers below this (metres) is degenerate.
    pub min_spread_m: f64,
    /// Where matches are taken from: the task's object boxes (the paper's), or the whole
    /// image.
    pub match_region: MatchRegion,
    /// Boxes are grown by this many pixels before filtering matches.
    pub box_margin_px: f32,
    /// Both ends of a match must fall in a box of their frame (else either end suffices).
    pub require_both_in_boxes: bool,
    /// When the matches in boxes do not align the pair (too few, too few inliers, or a
    /// transform the consistency checks refuse), try again with all matches.
    pub fallback_to_all_matches: bool,
    /// Refine the RANSAC transform on the pixels' reprojection error (`None`: Kabsch only).
    pub reprojection: Option<ReprojectionParams>,
    /// Then refine it on the two depth maps ([`crate::icp`]; `None`: matches only, the
    /// paper's alignment). Kept only when the matches still support it. Off by default:
    /// it halves the worst pose errors but the demo's counts got worse (README).
    pub icp: Option<IcpParams>,
    /// The transform must put at least this share of each frame's comparable depth points on
    /// the other frame's surface rather than in front of it
    /// ([`crate::consistency::depth_consistency`]); 0 disables the check.
    pub min_depth_consistency: f64,
    /// Of the depth points on the other frame's surface, at least this share must also
    /// match in colour (when both frames have pixels); 0 disables it.
    pub min_colour_consistency: f64,
    /// Pixel grid of the consistency check.
    pub consistency_stride_px: usize,
    /// Of the objects the transform puts in view of the other frame, at least this share
    /// must land in a same-label box there ([`crate::consistency::label_consistency`]).
    pub min_label_consistency: f64,
}

impl Default for PairParams {
    fn default() -> Self {
        Self {
            min_matches: 12,
            min_inliers: 15,
            min_inlier_ratio: 0.2,
            depth_noise: DepthNoise::STRUCTURED_LIGHT,
            depth_window_px: 3,
            depth_window_noise: 0.25,
            inlier_sigmas: 2.5,
            pixel_sigma_px: Some(2.0),
            inlier_chi2: 11.34,
            max_iterations: 500,
            confidence: 0.999,
            seed: 0x5EED_A11C,
            refine_rounds: 3,
            min_spread_m: 0.02,
            match_region: MatchRegion::Boxes,
            box_margin_px: 4.0,
            require_both_in_boxes: false,
            fallback_to_all_matches: true,
            reprojection: Some(ReprojectionParams::default()),
            icp: None,
            min_depth_consistency: 0.97,
            min_colour_consistency: 0.8,
            consistency_stride_px: 8,
            min_label_consistency: 0.6,
        }
    }
}

/// A successful pairwise alignment and its confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairAlignment {
    /// Maps points in frame a's camera to frame b's camera.
    pub b_from_a: Isometry3<f64>,
    pub inliers: u32,
    /// Usable 3D correspondences RANSAC saw.
    pub candidates: u32,
    /// RMSE of the inlier residuals, metres.
    pub rmse_m: f64,
    /// Whether the box filter was applied (false when it fell back to all matches).
    pub box_filtered: bool,
    /// What the depth refinement did, so that a benchmark can say why a wrong edge stayed.
    pub icp: IcpOutcome,
    /// How well the inliers pin the transform down, under the pair's noise model.
    pub fit: FitQuality,
}

/// How well a pair's inliers determine its transform, from the same noise model that
/// classified them. RMSE in metres mixes near and far points; these are whitened.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitQuality {
    /// Mean squared Mahalanobis residual of the inliers: about 3 (less, as the inlier gate
    /// truncates it) when the transform is right and the noise model fits, closer to the
    /// gate's mean when wrong matches were fitted.
    pub mean_chi2: f64,
    /// Largest standard deviation of the rotation (degrees) and of frame a's camera centre
    /// in frame b (metres) that the inliers' geometry and noise allow (inverse of the
    /// Gauss-Newton information matrix): large when the inliers are few, far, or bunched.
    pub rotation_sigma_deg: f64,
    pub translation_sigma_m: f64,
}

/// What [`crate::icp::refine_icp`] did to one pair.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum IcpOutcome {
    /// ICP was not asked for.
    #[default]
    Off,
    /// The pair's transform is ICP's; it moved the start this much.
    Applied {
        rotation_deg: f64,
        translation_m: f64,
        points: usize,
    },
    /// ICP kept the start, for this reason.
    Refused(IcpRefusal),
    /// ICP's transform kept too few of the matches' inliers, so the matches' one stayed.
    LostMatches { kept: u32, had: u32 },
}

impl std::fmt::Display for IcpOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IcpOutcome::Off => write!(f, "off"),
            IcpOutcome::Applied {
                rotation_deg,
                translation_m,
                points,
            } => write!(
                f,
                "applied: moved {rotation_deg:.2} deg, {translation_m:.3} m on {points} points"
            ),
            IcpOutcome::Refused(r) => write!(f, "refused: {r:?}"),
            IcpOutcome::LostMatches { kept, had } => {
                write!(f, "refused: kept {kept} of {had} match inliers")
            }
        }
    }
}

/// Boxes of a frame's detections whose label is a target or cue of the question (paper
/// §5.1); every box when the grounding names no label.
pub fn task_boxes(detections: &Detections, grounding: &Grounding) -> Vec<[f32; 4]> {
    let wanted: Vec<&str> = grounding
        .targets
        .iter()
        .chain(&grounding.cues)
        .map(|l| l.label.as_str())
        .collect();
    detections
        .detections
        .iter()
        .filter(|d| wanted.is_empty() || wanted.contains(&d.label.as_str()))
        .map(|d| d.bbox)
        .collect()
}

fn in_any_box(p: [f32; 2], boxes: &[[f32; 4]], margin: f32) -> bool {
    boxes.iter().any(|b| {
        p[0] >= b[0] - margin
            && p[0] <= b[2] + margin
            && p[1] >= b[1] - margin
            && p[1] <= b[3] + margin
    })
}

/// Where a pair's matches are taken from.
///
/// The paper keeps matches inside the task's object boxes so that walls and floors do not
/// bias the fit; on rendered rooms with exact boxes that holds. On real structured-light
/// depth the matches bunched on two or three objects leave the camera's sideways motion
/// traded against its yaw (the office walk's key-frame steps come out half as long as
/// they are); matches spread over the whole view pin both (docs/RESULTS.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchRegion {
    Boxes,
    Image,
}

impl MatchRegion {
    /// The parameter's spelling (`"boxes"`, `"image"`).
    pub fn parse(s: &str) -> Option<MatchRegion> {
        match s {
            "boxes" => Some(MatchRegion::Boxes),
            "image" => Some(MatchRegion::Image),
            _ => None,
        }
    }
}

/// Keeps the matches inside the frames' object boxes (paper §5.1: walls and floors are
/// excluded because they bias the fit).
pub fn filter_matches_to_boxes(
    matches: &[PixelMatch],
    boxes_a: &[[f32; 4]],
    boxes_b: &[[f32; 4]],
    margin_px: f32,
    require_both: bool,
) -> Vec<PixelMatch> {
    matches
        .iter()
        .filter(|(pa, pb, _)| {
            let ina = in_any_box(*pa, boxes_a, margin_px);
            let inb = in_any_box(*pb, boxes_b, margin_px);
            if require_both {
                ina && inb
            } else {
                ina || inb
            }
        })
        .copied()
        .collect()
}

/// Lifts matches to 3D with each frame's depth; matches without valid depth at either end,
/// or with a non-finite or non-positive score, are dropped.
pub fn lift_matches(a: &FrameView, b: &FrameView, matches: &[PixelMatch]) -> Vec<Correspondence> {
    lift_matches_fitted(a, b, matches, 0, &DepthNoise::EXACT, 0.0)
}

/// [`lift_matches`] with each end's depth fitted over a window of `radius` pixels
/// ([`crate::camera::DepthView::sample_fitted`]), gated at 3 σ of `noise`; a keypoint
/// error of `pixel_sigma_px` along the fitted surface's gradient becomes each end's
/// [`Correspondence::extra_depth_sigma_m`].
pub fn lift_matches_fitted(
    a: &FrameView,
    b: &FrameView,
    matches: &[PixelMatch],
    radius: usize,
    noise: &DepthNoise,
    pixel_sigma_px: f64,
) -> Vec<Correspondence> {
    let gate = |z: f64| 3.0 * noise.sigma(z);
    matches
        .iter()
        .filter_map(|(pa, pb, score)| {
            if !(score.is_finite() && *score > 0.0) {
                return None;
            }
            let (ua, va) = (f64::from(pa[0]), f64::from(pa[1]));
            let (ub, vb) = (f64::from(pb[0]), f64::from(pb[1]));
            let fa = a.depth.sample_fitted(ua, va, radius, gate)?;
            let fb = b.depth.sample_fitted(ub, vb, radius, gate)?;
            Some(Correspondence {
                a: unproject(&a.intrinsics, ua, va, fa.z),
                b: unproject(&b.intrinsics, ub, vb, fb.z),
                weight: f64::from(*score),
                extra_depth_sigma_m: [
                    pixel_sigma_px * fa.gradient_m_per_px,
                    pixel_sigma_px * fb.gradient_m_per_px,
                ],
            })
        })
        .collect()
}

/// Aligns frame a to frame b from pixel matches: `b_from_a` or the reason it was refused.
pub fn align_pair(
    a: &FrameView,
    b: &FrameView,
    matches: &[PixelMatch],
    params: &PairParams,
) -> Result<PairAlignment, PairFailure> {
    for f in [a, b] {
        check_intrinsics(&f.intrinsics).map_err(|e| PairFailure::InvalidInput(e.to_string()))?;
        if f.depth.width() != f.intrinsics.width as usize
            || f.depth.height() != f.intrinsics.height as usize
        {
            return Err(PairFailure::InvalidInput(format!(
                "depth {}x{} does not match intrinsics {}x{}",
                f.depth.width(),
                f.depth.height(),
                f.intrinsics.width,
                f.intrinsics.height
            )));
        }
    }
    let boxed = match params.match_region {
        MatchRegion::Boxes => std::borrow::Cow::Owned(filter_matches_to_boxes(
            matches,
            a.boxes,
            b.boxes,
            params.box_margin_px,
            params.require_both_in_boxes,
        )),
        MatchRegion::Image => std::borrow::Cow::Borrowed(matches),
    };
    let lift = |m: &[PixelMatch]| {
        lift_matches_fitted(
            a,
            b,
            m,
            params.depth_window_px,
            &params.depth_noise,
            params.pixel_sigma_px.unwrap_or(0.0),
        )
    };
    let first = align_correspondences(a, b, &lift(&boxed), params);
    match first {
        Ok(mut out) => {
            out.box_filtered = params.match_region == MatchRegion::Boxes;
            Ok(out)
        }
        // Task boxes can hold too few correct matches (a bed's repeated texture, a small
        // box far away) while the rest of the view aligns the pair well; every check below
        // still applies to the retry, so a wrong transform is refused either way.
        Err(e) if params.fallback_to_all_matches && boxed.len() < matches.len() => {
            align_correspondences(a, b, &lift(matches), params).map_err(|e2| {
                // Report the attempt that got further.
                if matches!(e2, PairFailure::TooFewMatches { .. }) {
                    e
                } else {
                    e2
                }
            })
        }
        Err(e) => Err(e),
    }
}

/// RANSAC, reprojection refinement and the consistency checks on lifted correspondences.
fn align_correspondences(
    a: &FrameView,
    b: &FrameView,
    corr: &[Correspondence],
    params: &PairParams,
) -> Result<PairAlignment, PairFailure> {
    let focal = Some(0.5 * (b.intrinsics.fx + b.intrinsics.fy));
    let lifted = lifted_params(params);
    let judge = Judge::new(&lifted, focal, corr);
    let mut out = ransac_judged(corr, &judge)?;
    if let Some(rp) = &params.reprojection {
        let (inliers, _) = classify(corr, &out.b_from_a, &judge);
        if let Some(t) = refine_reprojection(
            corr,
            &inliers,
            &b.intrinsics,
            &lifted.depth_noise,
            out.b_from_a,
            rp,
        ) {
            // Keep the refinement only if the 3D evidence still supports it.
            if let Ok(refined) = finish(corr, t, &judge) {
                if refined.inliers as f64 >= 0.9 * out.inliers as f64 {
                    out = refined;
                }
            }
        }
    }
    if let Some(ip) = &params.icp {
        let start = out.b_from_a;
        out.icp = match refine_icp(a, b, start, &params.depth_noise, ip) {
            Err(r) => IcpOutcome::Refused(r),
            Ok(fit) => {
                let kept = finish(corr, fit.b_from_a, &judge);
                let kept_inliers = kept.as_ref().map_or(0, |r| r.inliers);
                match kept {
                    Ok(refined)
                        if refined.inliers as f64 >= ip.min_match_support * out.inliers as f64 =>
                    {
                        let moved = start.inverse() * fit.b_from_a;
                        out = refined;
                        IcpOutcome::Applied {
                            rotation_deg: moved.rotation.angle().to_degrees(),
                            translation_m: moved.translation.vector.norm(),
                            points: fit.points,
                        }
                    }
                    _ if (kept_inliers as f64) < ip.refuse_below_support * out.inliers as f64 => {
                        return Err(PairFailure::DepthMatchConflict {
                            kept: kept_inliers,
                            had: out.inliers,
                        });
                    }
                    _ => IcpOutcome::LostMatches {
                        kept: kept_inliers,
                        had: out.inliers,
                    },
                }
            }
        };
    }
    out.box_filtered = false;
    if params.min_depth_consistency > 0.0 || params.min_colour_consistency > 0.0 {
        let c = depth_consistency(
            a,
            b,
            &out.b_from_a,
            &params.depth_noise,
            params.consistency_stride_px,
        );
        let labels = label_consistency(a, b, &out.b_from_a);
        if c.ratio() < params.min_depth_consistency
            || c.colour_ratio() < params.min_colour_consistency
            || labels.contradicts(params.min_label_consistency)
        {
            return Err(PairFailure::DepthInconsistent {
                ratio: c.ratio(),
                colour_ratio: c.colour_ratio(),
                checked: c.checked,
                labels_agree: labels.agree,
                labels_checked: labels.checked,
            });
        }
    }
    Ok(out)
}

/// `params` with the depth noise of the lifted correspondences (see `depth_window_noise`).
fn lifted_params(params: &PairParams) -> PairParams {
    let mut p = params.clone();
    if params.depth_window_px > 0 && params.depth_noise.per_pixel {
        p.depth_noise = params.depth_noise.scaled(params.depth_window_noise);
    }
    p
}

fn threshold(c: &Correspondence, params: &PairParams) -> f64 {
    params.inlier_sigmas * pair_variance(&params.depth_noise, c).sqrt()
}

/// Covariance of a lifted point: `sigma_z` along its viewing ray, `angular · |p|` across it.
fn point_covariance(p: &Vector3<f64>, sigma_z: f64, angular: f64) -> Matrix3<f64> {
    let range = p.norm();
    let across = (angular * range).max(1e-6);
    let Some(d) = p.try_normalize(1e-12) else {
        return Matrix3::identity() * (sigma_z * sigma_z);
    };
    Matrix3::identity() * (across * across)
        + d * d.transpose() * (sigma_z * sigma_z - across * across)
}

/// How a transform's residual on one correspondence is judged.
struct Judge<'a> {
    params: &'a PairParams,
    /// Per correspondence, the covariances of its two lifted points in their own cameras,
    /// when the anisotropic model is used. They do not depend on the transform, so they are
    /// computed once per pair rather than in every RANSAC hypothesis.
    covariances: Option<Vec<(Matrix3<f64>, Matrix3<f64>)>>,
}

impl<'a> Judge<'a> {
    fn new(params: &'a PairParams, focal_px: Option<f64>, corr: &[Correspondence]) -> Self {
        let angular = match (params.pixel_sigma_px, focal_px) {
            (Some(s), Some(f)) if s > 0.0 && f > 0.0 => Some(s / f),
            _ => None,
        };
        let noise = &params.depth_noise;
        let covariances = angular.map(|ang| {
            corr.iter()
                .map(|c| {
                    (
                        point_covariance(
                            &c.a.coords,
                            noise.sigma_with(c.a.z, c.extra_depth_sigma_m[0]),
                            ang,
                        ),
                        point_covariance(
                            &c.b.coords,
                            noise.sigma_with(c.b.z, c.extra_depth_sigma_m[1]),
                            ang,
                        ),
                    )
                })
                .collect()
        });
        Self {
            params,
            covariances,
        }
    }

    /// Covariance of correspondence `i`'s residual under a transform whose rotation is
    /// `rot` (the isotropic model's when no anisotropic one was built).
    fn residual_covariance(
        &self,
        i: usize,
        c: &Correspondence,
        rot: &Matrix3<f64>,
    ) -> Matrix3<f64> {
        self.anisotropic_covariance(i, rot).unwrap_or_else(|| {
            Matrix3::identity() * pair_variance(&self.params.depth_noise, c).max(1e-12)
        })
    }

    /// Covariance of correspondence `i`'s residual under the anisotropic model, if built.
    fn anisotropic_covariance(&self, i: usize, rot: &Matrix3<f64>) -> Option<Matrix3<f64>> {
        let (cov_a, cov_b) = self.covariances.as_ref()?.get(i)?;
        Some(rot * cov_a * rot.transpose() + cov_b)
    }

    /// `(is inlier, MSAC cost)` of correspondence `i` under `t`, whose rotation is `rot`.
    fn judge(
        &self,
        i: usize,
        c: &Correspondence,
        t: &Isometry3<f64>,
        rot: &Matrix3<f64>,
    ) -> (bool, f64) {
        let r = t * c.a - c.b;
        match self.anisotropic_covariance(i, rot) {
            Some(cov) => {
                let d2 = cov
                    .try_inverse()
                    .map(|inv| (r.transpose() * inv * r)[(0, 0)])
                    .unwrap_or(f64::INFINITY);
                let chi2 = self.params.inlier_chi2;
                if d2 < chi2 {
                    (true, d2)
                } else {
                    (false, chi2)
                }
            }
            None => {
                let (r, th) = (r.norm(), threshold(c, self.params));
                if r < th {
                    (true, r * r)
                } else {
                    (false, th * th)
                }
            }
        }
    }
}

fn classify(corr: &[Correspondence], t: &Isometry3<f64>, judge: &Judge) -> (Vec<usize>, f64) {
    let rot = t.rotation.to_rotation_matrix().into_inner();
    let mut inliers = Vec::new();
    let mut cost = 0.0;
    for (i, c) in corr.iter().enumerate() {
        let (inlier, e) = judge.judge(i, c, t, &rot);
        if inlier {
            inliers.push(i);
        }
        cost += e;
    }
    (inliers, cost)
}

/// Draws three distinct indices whose points in a span a non-thin triangle.
fn sample_triangle(
    rng: &mut ChaCha8Rng,
    corr: &[Correspondence],
    min_side: f64,
) -> Option<[usize; 3]> {
    let n = corr.len();
    for _ in 0..20 {
        let i = rng.random_range(0..n);
        let j = rng.random_range(0..n);
        let k = rng.random_range(0..n);
        if i == j || j == k || i == k {
            continue;
        }
        let (p, q, r) = (corr[i].a, corr[j].a, corr[k].a);
        let area2 = (q - p).cross(&(r - p)).norm();
        if area2 > min_side * min_side {
            return Some([i, j, k]);
        }
    }
    None
}

/// RANSAC over 3D correspondences with a weighted Kabsch refit on the inliers.
/// Deterministic for a given `params.seed`.
pub fn ransac_rigid(
    corr: &[Correspondence],
    params: &PairParams,
) -> Result<PairAlignment, PairFailure> {
    ransac_rigid_with_focal(corr, params, None)
}

/// [`ransac_rigid`] with the cameras' focal length in pixels, which turns on the
/// anisotropic residual model when `params.pixel_sigma_px` is set.
pub fn ransac_rigid_with_focal(
    corr: &[Correspondence],
    params: &PairParams,
    focal_px: Option<f64>,
) -> Result<PairAlignment, PairFailure> {
    ransac_judged(corr, &Judge::new(params, focal_px, corr))
}

fn ransac_judged(corr: &[Correspondence], judge: &Judge) -> Result<PairAlignment, PairFailure> {
    let params = judge.params;
    let needed = params.min_matches.max(3);
    if corr.len() < needed {
        return Err(PairFailure::TooFewMatches {
            total: corr.len(),
            kept: corr.len(),
            needed,
        });
    }
    if corr.iter().any(|c| {
        !(c.a
            .coords
            .iter()
            .chain(c.b.coords.iter())
            .all(|x| x.is_finite())
            && c.weight.is_finite())
    }) {
        return Err(PairFailure::InvalidInput(
            "non-finite correspondence".into(),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(Vec<usize>, f64)> = None;
    let mut needed_iters = params.max_iterations;
    let mut it = 0;
    while it < needed_iters.min(params.max_iterations) {
        it += 1;
        let Some(s) = sample_triangle(&mut rng, corr, params.min_spread_m) else {
            continue;
        };
        let pa: Vec<_> = s.iter().map(|&i| corr[i].a).collect();
        let pb: Vec<_> = s.iter().map(|&i| corr[i].b).collect();
        let Ok(fit) = fit_rigid_weighted(&pa, &pb, &[1.0; 3]) else {
            continue;
        };
        let (inl, cost) = classify(corr, &fit.b_from_a, judge);
        let better = match &best {
            None => true,
            Some((bi, bc)) => inl.len() > bi.len() || (inl.len() == bi.len() && cost < *bc),
        };
        if better {
            let ratio = inl.len() as f64 / corr.len() as f64;
            let p_good = ratio.powi(3);
            if p_good >= 1.0 - 1e-12 {
                needed_iters = it;
            } else if p_good > 0.0 {
                let n = (1.0 - params.confidence).ln() / (1.0 - p_good).ln();
                needed_iters = n.ceil().max(1.0) as usize;
            }
            best = Some((inl, cost));
        }
    }
    let Some((mut inliers, _)) = best else {
        return Err(PairFailure::Degenerate(
            "no non-collinear sample of three correspondences".into(),
        ));
    };
    let mut transform = None;
    for _ in 0..params.refine_rounds.max(1) {
        if inliers.len() < 3 {
            break;
        }
        let pa: Vec<_> = inliers.iter().map(|&i| corr[i].a).collect();
        let pb: Vec<_> = inliers.iter().map(|&i| corr[i].b).collect();
        // Matcher confidence over residual variance: inverse-variance weighting.
        let w: Vec<_> = inliers
            .iter()
            .map(|&i| {
                corr[i].weight.max(1e-6) / pair_variance(&params.depth_noise, &corr[i]).max(1e-12)
            })
            .collect();
        let fit =
            fit_rigid_weighted(&pa, &pb, &w).map_err(|e| PairFailure::Degenerate(e.to_string()))?;
        if fit.spread_m[1] < params.min_spread_m {
            return Err(PairFailure::Degenerate(format!(
                "inliers are nearly collinear (second spread {:.4} m)",
                fit.spread_m[1]
            )));
        }
        let (next, _) = classify(corr, &fit.b_from_a, judge);
        transform = Some(fit.b_from_a);
        if next == inliers {
            break;
        }
        inliers = next;
    }
    let min_by_ratio = (params.min_inlier_ratio * corr.len() as f64).ceil() as usize;
    if inliers.len() < params.min_inliers.max(3) || inliers.len() < min_by_ratio {
        return Err(PairFailure::TooFewInliers {
            inliers: inliers.len(),
            candidates: corr.len(),
            needed: params.min_inliers.max(3),
            min_ratio: params.min_inlier_ratio,
        });
    }
    let Some(b_from_a) = transform else {
        return Err(PairFailure::Degenerate("no refit possible".into()));
    };
    finish(corr, b_from_a, judge)
}

/// Final inliers, support checks and RMSE of a transform.
fn finish(
    corr: &[Correspondence],
    b_from_a: Isometry3<f64>,
    judge: &Judge,
) -> Result<PairAlignment, PairFailure> {
    let params = judge.params;
    let min_by_ratio = (params.min_inlier_ratio * corr.len() as f64).ceil() as usize;
    let (inliers, _) = classify(corr, &b_from_a, judge);
    if inliers.len() < params.min_inliers.max(3) || inliers.len() < min_by_ratio {
        return Err(PairFailure::TooFewInliers {
            inliers: inliers.len(),
            candidates: corr.len(),
            needed: params.min_inliers.max(3),
            min_ratio: params.min_inlier_ratio,
        });
    }
    let sq: f64 = inliers
        .iter()
        .map(|&i| (b_from_a * corr[i].a - corr[i].b).norm_squared())
        .sum();
    Ok(PairAlignment {
        b_from_a,
        inliers: inliers.len() as u32,
        candidates: corr.len() as u32,
        rmse_m: (sq / inliers.len() as f64).sqrt(),
        box_filtered: false,
        icp: IcpOutcome::Off,
        fit: fit_quality(corr, &inliers, &b_from_a, judge),
    })
}

/// [`FitQuality`] of `b_from_a` on the given inliers.
fn fit_quality(
    corr: &[Correspondence],
    inliers: &[usize],
    b_from_a: &Isometry3<f64>,
    judge: &Judge,
) -> FitQuality {
    let rot = b_from_a.rotation.to_rotation_matrix().into_inner();
    let mut information = Matrix6::<f64>::zeros();
    let mut chi2 = 0.0;
    for &i in inliers {
        let c = &corr[i];
        let cov = judge.residual_covariance(i, c, &rot);
        let Some(inv) = cov.try_inverse() else {
            continue;
        };
        let r = b_from_a * c.a - c.b;
        chi2 += (r.transpose() * inv * r)[(0, 0)];
        // Residual's Jacobian for a left perturbation (dθ, dt) of b_from_a: [-[R a]x, I].
        let ra = rot * c.a.coords;
        let mut j = nalgebra::Matrix3x6::<f64>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-ra.cross_matrix()));
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        information += j.transpose() * inv * j;
    }
    let sigma = |block: Matrix3<f64>| {
        block
            .symmetric_eigenvalues()
            .iter()
            .fold(0.0f64, |m, &v| m.max(v))
            .max(0.0)
            .sqrt()
    };
    let (rotation_sigma_deg, translation_sigma_m) = match information.try_inverse() {
        Some(cov) => (
            sigma(cov.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees(),
            sigma(cov.fixed_view::<3, 3>(3, 3).into_owned()),
        ),
        None => (f64::INFINITY, f64::INFINITY),
    };
    FitQuality {
        mean_chi2: chi2 / inliers.len().max(1) as f64,
        rotation_sigma_deg,
        translation_sigma_m,
    }
}
