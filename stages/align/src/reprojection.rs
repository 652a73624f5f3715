//! Joint pixel-and-depth refinement of a pairwise transform. Depth noise lies along the
//! viewing ray and grows fast with range, while matched pixel positions are precise; the
//! maximum-likelihood transform weighs each measurement by its own precision: every match
//! contributes its reprojection error (a's point into b's pixel and back, in units of the
//! matcher's pixel noise) and its depth disagreement (in units of the depth model's σ).

use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, SMatrix, Vector3, Vector6};
use sm_messages::CameraIntrinsics;

use crate::camera::project;
use crate::view::{Correspondence, DepthNoise};

/// Tuning of [`refine_reprojection`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReprojectionParams {
    pub iterations: usize,
    /// Matcher pixel noise, pixels.
    pub pixel_sigma: f64,
    /// Normalised residuals beyond this are down-weighted (Huber).
    pub huber: f64,
}

impl Default for ReprojectionParams {
    fn default() -> Self {
        Self {
            iterations: 15,
            pixel_sigma: 1.0,
            huber: 2.0,
        }
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Normalised residual (du, dv, dz) of point `q` (already in the observing camera) against
/// the observed pixel and depth, and its Jacobian with respect to `q`.
fn residual(
    k: &CameraIntrinsics,
    q: &Point3<f64>,
    uv: [f64; 2],
    z: f64,
    sigma_px: f64,
    sigma_z: f64,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    if q.z <= 1e-6 {
        return None;
    }
    let p = project(k, q)?;
    let iz = 1.0 / q.z;
    let r = Vector3::new(
        (p[0] - uv[0]) / sigma_px,
        (p[1] - uv[1]) / sigma_px,
        (q.z - z) / sigma_z,
    );
    let j = Matrix3::new(
        k.fx * iz / sigma_px,
        0.0,
        -k.fx * q.x * iz * iz / sigma_px,
        0.0,
        k.fy * iz / sigma_px,
        -k.fy * q.y * iz * iz / sigma_px,
        0.0,
        0.0,
        1.0 / sigma_z,
    );
    Some((r, j))
}

fn huber_weight(r: f64, k: f64) -> f64 {
    if r <= k {
        1.0
    } else {
        k / r
    }
}

fn huber_cost(r: f64, k: f64) -> f64 {
    if r <= k {
        0.5 * r * r
    } else {
        k * (r - 0.5 * k)
    }
}

/// One match as the refinement sees it: the ray through a's pixel, a's measured depth,
/// b's pixel and depth, and their standard deviations.
struct Obs {
    ray_a: Vector3<f64>,
    z_a: f64,
    sigma_a: f64,
    uv_b: [f64; 2],
    z_b: f64,
    sigma_b: f64,
    weight: f64,
}

fn observations(
    corr: &[Correspondence],
    inliers: &[usize],
    kb: &CameraIntrinsics,
    noise: &DepthNoise,
) -> Vec<Obs> {
    inliers
        .iter()
        .filter_map(|&i| {
            let c = corr.get(i)?;
            if c.a.z <= 1e-6 || c.b.z <= 1e-6 {
                return None;
            }
            Some(Obs {
                ray_a: c.a.coords / c.a.z,
                z_a: c.a.z,
                sigma_a: noise.sigma_with(c.a.z, c.extra_depth_sigma_m[0]).max(1e-6),
                uv_b: project(kb, &c.b)?,
                z_b: c.b.z,
                sigma_b: noise.sigma_with(c.b.z, c.extra_depth_sigma_m[1]).max(1e-6),
                weight: c.weight,
            })
        })
        .collect()
}

/// Robust cost of `b_from_a` with a's depths `d`.
fn total_cost(
    obs: &[Obs],
    d: &[f64],
    kb: &CameraIntrinsics,
    b_from_a: &Isometry3<f64>,
    params: &ReprojectionParams,
) -> f64 {
    obs.iter()
        .zip(d)
        .map(|(o, &di)| {
            let q = b_from_a * Point3::from(o.ray_a * di);
            let r = residual(kb, &q, o.uv_b, o.z_b, params.pixel_sigma, o.sigma_b)
                .map_or(1e6, |(r, _)| huber_cost(r.norm(), params.huber));
            let prior = ((di - o.z_a) / o.sigma_a).abs();
            o.weight * (r + huber_cost(prior, params.huber))
        })
        .sum()
}

/// Two-view bundle adjustment of `b_from_a`: each match's point lies on a's pixel ray at
/// an unknown depth (a's measured depth is its prior); b's pixel and depth are
/// observations. The per-point depths are eliminated by the Schur complement, so a step
/// costs one 6x6 solve. Levenberg-Marquardt from `init`; returns the refined transform only
/// when it lowers the robust cost.
pub fn refine_reprojection(
    corr: &[Correspondence],
    inliers: &[usize],
    kb: &CameraIntrinsics,
    noise: &DepthNoise,
    init: Isometry3<f64>,
    params: &ReprojectionParams,
) -> Option<Isometry3<f64>> {
    let obs = observations(corr, inliers, kb, noise);
    if obs.len() < 6 {
        return None;
    }
    let mut d: Vec<f64> = obs.iter().map(|o| o.z_a).collect();
    let mut t = init;
    let start = total_cost(&obs, &d, kb, &t, params);
    let mut current = start;
    let mut lambda = 1e-4;
    for _ in 0..params.iterations {
        let rot = *t.rotation.to_rotation_matrix().matrix();
        let mut s = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        let mut blocks: Vec<(Vector6<f64>, f64, f64)> = Vec::with_capacity(obs.len());
        for (o, &di) in obs.iter().zip(&d) {
            let q = t * Point3::from(o.ray_a * di);
            let (mut h_xd, mut h_dd, mut g_d) = (Vector6::zeros(), 0.0, 0.0);
            if let Some((r, jq)) = residual(kb, &q, o.uv_b, o.z_b, params.pixel_sigma, o.sigma_b) {
                let mut dq = SMatrix::<f64, 3, 6>::zeros();
                dq.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&Matrix3::identity());
                dq.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-skew(&q.coords)));
                let j_x = jq * dq;
                let j_d = jq * (rot * o.ray_a);
                let w = o.weight * huber_weight(r.norm(), params.huber);
                s += j_x.transpose() * j_x * w;
                b -= j_x.transpose() * r * w;
                h_xd = j_x.transpose() * j_d * w;
                h_dd = j_d.dot(&j_d) * w;
                g_d = j_d.dot(&r) * w;
            }
            let e_p = (di - o.z_a) / o.sigma_a;
            let w_p = o.weight * huber_weight(e_p.abs(), params.huber);
            h_dd += w_p / (o.sigma_a * o.sigma_a);
            g_d += w_p * e_p / o.sigma_a;
            blocks.push((h_xd, h_dd, g_d));
        }
        let mut improved = false;
        let mut small = false;
        for _ in 0..12 {
            let mut sc = s;
            let mut bc = b;
            for (h_xd, h_dd, g_d) in &blocks {
                let hd = h_dd * (1.0 + lambda);
                if hd > 0.0 {
                    sc -= h_xd * h_xd.transpose() / hd;
                    bc += h_xd * (*g_d / hd);
                }
            }
            for k in 0..6 {
                sc[(k, k)] += lambda * s[(k, k)].max(1e-9);
            }
            let Some(step) = sc.cholesky().map(|ch| ch.solve(&bc)) else {
                lambda *= 10.0;
                continue;
            };
            if step.iter().any(|x| !x.is_finite()) {
                lambda *= 10.0;
                continue;
            }
            let next_d: Vec<f64> = blocks
                .iter()
                .zip(&d)
                .map(|((h_xd, h_dd, g_d), di)| {
                    let hd = h_dd * (1.0 + lambda);
                    if hd > 0.0 {
                        (di - (g_d + h_xd.dot(&step)) / hd).max(1e-3)
                    } else {
                        *di
                    }
                })
                .collect();
            let update = Isometry3::new(
                Vector3::new(step[0], step[1], step[2]),
                Vector3::new(step[3], step[4], step[5]),
            );
            let next = update * t;
            let c = total_cost(&obs, &next_d, kb, &next, params);
            if c < current {
                t = next;
                d = next_d;
                current = c;
                lambda = (lambda * 0.1).max(1e-9);
                improved = true;
                small = step.norm() < 1e-9;
                break;
            }
            lambda *= 10.0;
        }
        if !improved || small {
            break;
        }
    }
    (current < start).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn recovers_truth_from_perturbed_start_with_noisy_depth() {
        let k = CameraIntrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 79.5,
            cy: 59.5,
            width: 160,
            height: 120,
        };
        let truth = Isometry3::from_parts(
            Translation3::new(0.3, -0.05, 0.1),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.02, 0.25, -0.01)),
        );
        let noise = DepthNoise {
            abs_m: 0.003,
            rel: 0.0,
            quad_per_m: 0.01,
            per_pixel: true,
        };
        let mut corr = Vec::new();
        let mut s = 1u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for i in 0..60 {
            // Points in a small image region (an object box) at 2.5-3.5 m.
            let (u, v) = (60.0 + (i % 10) as f64 * 3.0, 50.0 + (i / 10) as f64 * 3.0);
            let z = 3.0 + 0.5 * rnd();
            let a = crate::camera::unproject(&k, u, v, z);
            let bt = truth * a;
            let uvb = project(&k, &bt).expect("visible");
            // Depth noise on both ends, pixels exact.
            let za = z + noise.sigma(z) * rnd();
            let zb = bt.z + noise.sigma(bt.z) * rnd();
            corr.push(Correspondence::new(
                crate::camera::unproject(&k, u, v, za),
                crate::camera::unproject(&k, uvb[0], uvb[1], zb),
                1.0,
            ));
        }
        let start = Isometry3::from_parts(
            Translation3::new(0.05, 0.02, -0.03),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.05, 0.03)),
        ) * truth;
        let inliers: Vec<usize> = (0..corr.len()).collect();
        let t = refine_reprojection(
            &corr,
            &inliers,
            &k,
            &noise,
            start,
            &ReprojectionParams::default(),
        )
        .expect("improves");
        let rerr = t.rotation.angle_to(&truth.rotation).to_degrees();
        let terr = (t.translation.vector - truth.translation.vector).norm();
        assert!(
            rerr < 0.3 && terr < 0.03,
            "rotation {rerr:.3} deg, translation {terr:.4} m"
        );
    }
}
