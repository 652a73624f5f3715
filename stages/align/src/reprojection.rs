//! Reprojection refinement of a pairwise transform. Depth noise lies along the viewing ray
//! and grows fast with range, while matched pixel positions are precise; minimising the
//! symmetric reprojection error (a's points into b's pixels and back) lets the precise
//! pixels decide the rotation that noisy 3D residuals leave loose.

use nalgebra::{
    Isometry3, Matrix2x3, Matrix3, Matrix6, Point3, SMatrix, Vector2, Vector3, Vector6,
};
use sm_messages::CameraIntrinsics;

use crate::camera::project;
use crate::pairwise::Correspondence;

/// Tuning of [`refine_reprojection`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReprojectionParams {
    pub iterations: usize,
    /// Residuals beyond this many pixels are down-weighted (Huber).
    pub huber_px: f64,
}

impl Default for ReprojectionParams {
    fn default() -> Self {
        Self {
            iterations: 15,
            huber_px: 2.0,
        }
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn d_project(k: &CameraIntrinsics, q: &Point3<f64>) -> Matrix2x3<f64> {
    let iz = 1.0 / q.z;
    Matrix2x3::new(
        k.fx * iz,
        0.0,
        -k.fx * q.x * iz * iz,
        0.0,
        k.fy * iz,
        -k.fy * q.y * iz * iz,
    )
}

fn huber(r: f64, k: f64) -> f64 {
    if r <= k {
        1.0
    } else {
        k / r
    }
}

/// Robust symmetric reprojection cost of `b_from_a` over `inliers`.
fn cost(
    corr: &[Correspondence],
    inliers: &[usize],
    ka: &CameraIntrinsics,
    kb: &CameraIntrinsics,
    b_from_a: &Isometry3<f64>,
    params: &ReprojectionParams,
) -> Option<f64> {
    let a_from_b = b_from_a.inverse();
    let mut total = 0.0;
    for &i in inliers {
        let c = &corr[i];
        let (uva, uvb) = (project(ka, &c.a)?, project(kb, &c.b)?);
        for (uv, q, k) in [(uvb, b_from_a * c.a, kb), (uva, a_from_b * c.b, ka)] {
            let Some(p) = project(k, &q) else {
                total += 1e6;
                continue;
            };
            let r = ((p[0] - uv[0]).powi(2) + (p[1] - uv[1]).powi(2)).sqrt();
            let h = params.huber_px;
            total += c.weight
                * if r <= h {
                    0.5 * r * r
                } else {
                    h * (r - 0.5 * h)
                };
        }
    }
    Some(total)
}

/// Gauss-Newton on SE(3) (left perturbation) from `init`; returns the refined `b_from_a`
/// only when it lowers the robust cost.
pub fn refine_reprojection(
    corr: &[Correspondence],
    inliers: &[usize],
    ka: &CameraIntrinsics,
    kb: &CameraIntrinsics,
    init: Isometry3<f64>,
    params: &ReprojectionParams,
) -> Option<Isometry3<f64>> {
    if inliers.len() < 6 {
        return None;
    }
    let start = cost(corr, inliers, ka, kb, &init, params)?;
    let mut t = init;
    let mut current = start;
    for _ in 0..params.iterations {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        let r_t = t.rotation.to_rotation_matrix().matrix().transpose();
        let t_inv = t.inverse();
        for &i in inliers {
            let c = &corr[i];
            let (Some(uva), Some(uvb)) = (project(ka, &c.a), project(kb, &c.b)) else {
                continue;
            };
            // a's point seen in b.
            let q = t * c.a;
            if q.z > 1e-6 {
                if let Some(p) = project(kb, &q) {
                    let r = Vector2::new(p[0] - uvb[0], p[1] - uvb[1]);
                    let mut dq = SMatrix::<f64, 3, 6>::zeros();
                    dq.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&Matrix3::identity());
                    dq.fixed_view_mut::<3, 3>(0, 3)
                        .copy_from(&(-skew(&q.coords)));
                    let j = d_project(kb, &q) * dq;
                    let w = c.weight * huber(r.norm(), params.huber_px);
                    h += j.transpose() * j * w;
                    g += j.transpose() * r * w;
                }
            }
            // b's point seen in a: s = T⁻¹ exp(-ξ) b.
            let s = t_inv * c.b;
            if s.z > 1e-6 {
                if let Some(p) = project(ka, &s) {
                    let r = Vector2::new(p[0] - uva[0], p[1] - uva[1]);
                    let mut ds = SMatrix::<f64, 3, 6>::zeros();
                    ds.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-r_t));
                    ds.fixed_view_mut::<3, 3>(0, 3)
                        .copy_from(&(r_t * skew(&c.b.coords)));
                    let j = d_project(ka, &s) * ds;
                    let w = c.weight * huber(r.norm(), params.huber_px);
                    h += j.transpose() * j * w;
                    g += j.transpose() * r * w;
                }
            }
        }
        // Light Levenberg damping keeps weakly constrained directions from jumping.
        let mut damped = h;
        for d in 0..6 {
            damped[(d, d)] += 1e-6 * h[(d, d)].max(1e-9);
        }
        let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-g))) else {
            break;
        };
        if step.iter().any(|x| !x.is_finite()) {
            break;
        }
        let update = Isometry3::new(
            Vector3::new(step[0], step[1], step[2]),
            Vector3::new(step[3], step[4], step[5]),
        );
        let next = update * t;
        let Some(c) = cost(corr, inliers, ka, kb, &next, params) else {
            break;
        };
        if c > current {
            break;
        }
        let done = step.norm() < 1e-9;
        t = next;
        current = c;
        if done {
            break;
        }
    }
    (current < start).then_some(t)
}
