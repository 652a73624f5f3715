//! The little rigid-body algebra the sink needs, on the row-major `Mat4` of `sm-messages`.
//! Kept here rather than pulling in nalgebra because the sink only moves points and
//! converts matrices into Rerun's column-major layout.

use sm_messages::Mat4;

/// `a_from_c = a_from_b * b_from_c`.
pub fn compose(a_from_b: &Mat4, b_from_c: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, cell) in row.iter_mut().enumerate() {
            *cell = (0..4).map(|k| a_from_b[r][k] * b_from_c[k][c]).sum();
        }
    }
    out
}

/// `a_from_b * point_in_b` for a point (w = 1).
pub fn transform_point(a_from_b: &Mat4, p: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (r, o) in out.iter_mut().enumerate() {
        *o = a_from_b[r][0] * p[0] + a_from_b[r][1] * p[1] + a_from_b[r][2] * p[2] + a_from_b[r][3];
    }
    out
}

/// Inverse of a rigid transform (`b_from_a` from `a_from_b`): `[R^T | -R^T t]`. Only
/// valid for rotation + translation; the sink uses it for synthetic scenes and checks.
pub fn rigid_inverse(a_from_b: &Mat4) -> Mat4 {
    let mut out = IDENTITY;
    for (r, row) in out.iter_mut().take(3).enumerate() {
        for (c, cell) in row.iter_mut().take(3).enumerate() {
            *cell = a_from_b[c][r];
        }
        // -R^T t, row r of R^T is column r of R.
        row[3] = -(0..3).map(|k| a_from_b[k][r] * a_from_b[k][3]).sum::<f64>();
    }
    out
}

/// Translation column: where `b`'s origin lies in `a` (a camera centre for `root_from_camera`).
pub fn translation(a_from_b: &Mat4) -> [f64; 3] {
    [a_from_b[0][3], a_from_b[1][3], a_from_b[2][3]]
}

/// The upper-left 3x3 block in Rerun's column-major flat order.
pub fn mat3_column_major(a_from_b: &Mat4) -> [f32; 9] {
    let mut out = [0.0_f32; 9];
    for c in 0..3 {
        for r in 0..3 {
            out[c * 3 + r] = a_from_b[r][c] as f32;
        }
    }
    out
}

/// True when every entry is finite and the bottom row is `[0, 0, 0, 1]`, i.e. the matrix
/// can be drawn as an affine transform. Why not check orthonormality: similarity transforms
/// (scale-aligned monocular poses) are legitimate and Rerun draws them correctly.
pub fn is_affine(m: &Mat4) -> bool {
    m.iter().flatten().all(|v| v.is_finite())
        && m[3][0].abs() < 1e-9
        && m[3][1].abs() < 1e-9
        && m[3][2].abs() < 1e-9
        && (m[3][3] - 1.0).abs() < 1e-9
}

/// Identity transform.
pub const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// Reads little-endian `f32` xyz triples; `None` when the length is not a multiple of 12.
pub fn xyz_from_le_bytes(bytes: &[u8]) -> Option<Vec<[f32; 3]>> {
    if !bytes.len().is_multiple_of(12) {
        return None;
    }
    Some(
        bytes
            .chunks_exact(12)
            .map(|c| {
                let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                [f(0), f(4), f(8)]
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(yaw: f64, t: [f64; 3]) -> Mat4 {
        let (s, c) = yaw.sin_cos();
        [
            [c, -s, 0.0, t[0]],
            [s, c, 0.0, t[1]],
            [0.0, 0.0, 1.0, t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    #[test]
    fn compose_matches_sequential_transforms() {
        let a_from_b = pose(0.3, [1.0, 2.0, 3.0]);
        let b_from_c = pose(-1.1, [0.5, -0.2, 0.1]);
        let p = [0.7, -0.4, 2.0];
        let direct = transform_point(&compose(&a_from_b, &b_from_c), p);
        let stepwise = transform_point(&a_from_b, transform_point(&b_from_c, p));
        for i in 0..3 {
            assert!((direct[i] - stepwise[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn rigid_inverse_undoes_the_transform() {
        let a_from_b = compose(&pose(0.7, [1.0, -2.0, 0.5]), &pose(-0.2, [0.0, 0.3, 0.0]));
        let b_from_a = rigid_inverse(&a_from_b);
        let p = [0.3, 0.2, -1.0];
        let back = transform_point(&b_from_a, transform_point(&a_from_b, p));
        for i in 0..3 {
            assert!((back[i] - p[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn column_major_layout() {
        let m = pose(std::f64::consts::FRAC_PI_2, [0.0; 3]);
        let flat = mat3_column_major(&m);
        // column 0 = image of x axis = (0, 1, 0) for a +90 degree yaw.
        assert!((flat[0]).abs() < 1e-6 && (flat[1] - 1.0).abs() < 1e-6 && flat[2].abs() < 1e-6);
    }

    #[test]
    fn affine_check_and_decoding() {
        assert!(is_affine(&IDENTITY));
        let mut bad = IDENTITY;
        bad[0][0] = f64::NAN;
        assert!(!is_affine(&bad));
        let bytes: Vec<u8> = [1.0_f32, 2.0, 3.0, 4.0, 5.0, 6.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(
            xyz_from_le_bytes(&bytes),
            Some(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
        );
        assert_eq!(xyz_from_le_bytes(&bytes[..7]), None);
    }
}
