//! Weighted Kabsch / Umeyama without scale: the least-squares rigid transform between two
//! point sets. Depth from a metric sensor or a metric model already fixes the scale, so
//! solving for scale would only let noise shrink the map.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::AlignError;

/// Result of a rigid fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    /// Maps the first set onto the second: `b ≈ b_from_a * a`.
    pub b_from_a: Isometry3<f64>,
    /// Standard deviations of the first set along its principal axes, largest first
    /// (metres). The second value near zero means the points are collinear and the
    /// rotation about that line is not determined.
    pub spread_m: Vector3<f64>,
}

/// Weighted least-squares `b_from_a` minimising `Σ w |b - T a|²`.
///
/// Fails only on malformed input (lengths differ, fewer than 2 points, non-positive total
/// weight, non-finite values); judging whether the geometry is well conditioned is left to
/// the caller through [`RigidFit::spread_m`].
pub fn fit_rigid_weighted(
    a: &[Point3<f64>],
    b: &[Point3<f64>],
    w: &[f64],
) -> Result<RigidFit, AlignError> {
    if a.len() != b.len() || a.len() != w.len() {
        return Err(AlignError::InvalidInput(format!(
            "rigid fit: {} / {} / {} points / points / weights",
            a.len(),
            b.len(),
            w.len()
        )));
    }
    if a.len() < 2 {
        return Err(AlignError::InvalidInput("rigid fit needs 2 points".into()));
    }
    let finite = a
        .iter()
        .chain(b)
        .all(|p| p.coords.iter().all(|c| c.is_finite()))
        && w.iter().all(|x| x.is_finite() && *x >= 0.0);
    let total: f64 = w.iter().sum();
    if !finite || total <= 0.0 {
        return Err(AlignError::InvalidInput(
            "rigid fit: non-finite values or zero weight".into(),
        ));
    }
    let mut ca = Vector3::zeros();
    let mut cb = Vector3::zeros();
    for ((pa, pb), wi) in a.iter().zip(b).zip(w) {
        ca += pa.coords * *wi;
        cb += pb.coords * *wi;
    }
    ca /= total;
    cb /= total;
    let mut h = Matrix3::zeros();
    let mut cov_a = Matrix3::zeros();
    for ((pa, pb), wi) in a.iter().zip(b).zip(w) {
        let da = pa.coords - ca;
        let db = pb.coords - cb;
        h += da * db.transpose() * *wi;
        cov_a += da * da.transpose() * *wi;
    }
    cov_a /= total;
    let svd = h
        .try_svd(true, true, 1e-12, 1000)
        .ok_or_else(|| AlignError::Degenerate("SVD did not converge".into()))?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(AlignError::Degenerate("SVD without vectors".into()));
    };
    let v = v_t.transpose();
    // `try_svd` sorts singular values in decreasing order, so the reflection fix goes on the
    // last (least significant) axis.
    let d = (v * u.transpose()).determinant().signum();
    let d = if d == 0.0 { 1.0 } else { d };
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let t = cb - r * ca;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let mut eig: Vec<f64> = cov_a
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .map(|e| e.max(0.0).sqrt())
        .collect();
    eig.sort_by(|x, y| y.total_cmp(x));
    Ok(RigidFit {
        b_from_a: Isometry3::from_parts(Translation3::from(t), rotation),
        spread_m: Vector3::new(eig[0], eig[1], eig[2]),
    })
}

/// Unweighted convenience form of [`fit_rigid_weighted`].
pub fn fit_rigid(a: &[Point3<f64>], b: &[Point3<f64>]) -> Result<RigidFit, AlignError> {
    let w = vec![1.0; a.len()];
    fit_rigid_weighted(a, b, &w)
}

/// `b ≈ scale · rotation · a + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimilarityFit {
    pub scale: f64,
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl SimilarityFit {
    pub fn apply(&self, a: &Vector3<f64>) -> Vector3<f64> {
        self.scale * (self.rotation * a) + self.translation
    }
}

/// Umeyama's least-squares similarity (1991) of point pairs `a[k] -> b[k]`: the rotation is
/// the rigid fit's ([`fit_rigid`]; scale does not change it), the scale the one that then
/// best maps the centred `a` onto the centred `b`. `None` when the points are degenerate
/// (fewer than 3, or all at one place).
pub fn fit_similarity(a: &[Point3<f64>], b: &[Point3<f64>]) -> Option<SimilarityFit> {
    if a.len() < 3 || a.len() != b.len() {
        return None;
    }
    let rotation = *fit_rigid(a, b)
        .ok()?
        .b_from_a
        .rotation
        .to_rotation_matrix()
        .matrix();
    let n = a.len() as f64;
    let mean_a = a.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let mean_b = b.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let var_a = a
        .iter()
        .map(|p| (p.coords - mean_a).norm_squared())
        .sum::<f64>();
    if var_a <= 1e-12 * n {
        return None;
    }
    let scale = a
        .iter()
        .zip(b)
        .map(|(p, q)| (q.coords - mean_b).dot(&(rotation * (p.coords - mean_a))))
        .sum::<f64>()
        / var_a;
    Some(SimilarityFit {
        scale,
        rotation,
        translation: mean_b - scale * (rotation * mean_a),
    })
}

/// Converts a transform to the row-major 4x4 used in messages and memory files.
pub fn to_mat4(t: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = t.to_homogeneous();
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = m[(r, c)];
        }
    }
    out
}

/// Reads a row-major 4x4 rigid transform, re-orthonormalising its rotation.
pub fn from_mat4(m: &[[f64; 4]; 4]) -> Result<Isometry3<f64>, AlignError> {
    if m.iter().flatten().any(|x| !x.is_finite()) {
        return Err(AlignError::InvalidInput("non-finite 4x4".into()));
    }
    let r = Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    );
    if (r.determinant() - 1.0).abs() > 1e-3 {
        return Err(AlignError::InvalidInput(
            "4x4 rotation part is not a rotation".into(),
        ));
    }
    let rotation = UnitQuaternion::from_matrix(&r);
    Ok(Isometry3::from_parts(
        Translation3::new(m[0][3], m[1][3], m[2][3]),
        rotation,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_similarity_fit_recovers_scale_rotation_and_shift() {
        let rotation = *UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1)
            .to_rotation_matrix()
            .matrix();
        let a: Vec<Point3<f64>> = (0..7)
            .map(|k| {
                let f = k as f64;
                Point3::new(f.sin(), 0.3 * f, (0.7 * f).cos())
            })
            .collect();
        let b: Vec<Point3<f64>> = a
            .iter()
            .map(|p| Point3::from(0.8 * (rotation * p.coords) + Vector3::new(1.0, -2.0, 0.5)))
            .collect();
        let fit = fit_similarity(&a, &b).expect("fit");
        assert!((fit.scale - 0.8).abs() < 1e-9, "{fit:?}");
        assert!((fit.rotation - rotation).norm() < 1e-9);
        assert!((fit.apply(&a[3].coords) - b[3].coords).norm() < 1e-9);
        assert!(fit_similarity(&a[..2], &b[..2]).is_none());
        let same = vec![Point3::new(1.0, 2.0, 3.0); 4];
        assert!(fit_similarity(&same, &same).is_none());
    }

    #[test]
    fn mat4_round_trip_and_exact_fit() {
        let t = Isometry3::from_parts(
            Translation3::new(0.5, -1.0, 2.0),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 1.1)),
        );
        let back = from_mat4(&to_mat4(&t)).expect("rigid");
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-9);
        let a: Vec<_> = (0..6)
            .map(|i| Point3::new(i as f64, (i * i) as f64 * 0.1, 1.0 + (i % 2) as f64))
            .collect();
        let b: Vec<_> = a.iter().map(|p| t * p).collect();
        let fit = fit_rigid(&a, &b).expect("fit");
        assert!(fit.b_from_a.rotation.angle_to(&t.rotation) < 1e-9);
        assert!(fit.spread_m[1] > 0.1);
        let mut bad = to_mat4(&t);
        bad[0][0] = 3.0;
        assert!(from_mat4(&bad).is_err());
    }

    #[test]
    fn reflection_is_never_returned() {
        // Mirror-image sets: the best proper rotation, not a reflection.
        let a: Vec<_> = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
        ]
        .iter()
        .map(|p| Point3::from(*p))
        .collect();
        let b: Vec<_> = a.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let fit = fit_rigid(&a, &b).expect("fit");
        assert!(
            (fit.b_from_a
                .rotation
                .to_rotation_matrix()
                .matrix()
                .determinant()
                - 1.0)
                .abs()
                < 1e-9
        );
    }
}
