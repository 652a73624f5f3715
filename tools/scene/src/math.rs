//! Minimal 3-vector and rigid-transform helpers.
//!
//! The renderer's inner loops work on plain `[f64; 3]` arrays so that debug-build tests stay
//! fast and the code reads like the formulas in the docs.

pub type V3 = [f64; 3];

pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

pub fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

/// A rigid transform `target_from_source`: `p_target = rot * p_source + trans`, with `rot`
/// stored row-major.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    pub rot: [[f64; 3]; 3],
    pub trans: V3,
}

impl Rigid {
    pub fn identity() -> Self {
        Rigid {
            rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            trans: [0.0; 3],
        }
    }

    /// Rotation part applied to a direction.
    pub fn rotate(&self, v: V3) -> V3 {
        [
            dot(self.rot[0], v),
            dot(self.rot[1], v),
            dot(self.rot[2], v),
        ]
    }

    pub fn apply(&self, p: V3) -> V3 {
        add(self.rotate(p), self.trans)
    }

    pub fn inverse(&self) -> Rigid {
        let r = self.rot;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = [
            -dot(rt[0], self.trans),
            -dot(rt[1], self.trans),
            -dot(rt[2], self.trans),
        ];
        Rigid { rot: rt, trans: t }
    }

    /// Row-major homogeneous 4x4.
    pub fn to_matrix(&self) -> [[f64; 4]; 4] {
        let r = self.rot;
        let t = self.trans;
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    pub fn from_matrix(m: &[[f64; 4]; 4]) -> Rigid {
        Rigid {
            rot: [
                [m[0][0], m[0][1], m[0][2]],
                [m[1][0], m[1][1], m[1][2]],
                [m[2][0], m[2][1], m[2][2]],
            ],
            trans: [m[0][3], m[1][3], m[2][3]],
        }
    }

    /// `world_from_camera` for a camera at `eye` whose optical axis has heading `yaw`
    /// (radians from +x towards +y), elevation `pitch` (positive looks up) and `roll` about
    /// the optical axis. Camera axes: x right, y down, z forward; world z up.
    pub fn world_from_camera(eye: V3, yaw: f64, pitch: f64, roll: f64) -> Rigid {
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let forward = [cp * cy, cp * sy, sp];
        let right0 = [sy, -cy, 0.0];
        let down0 = cross(forward, right0);
        let (sr, cr) = roll.sin_cos();
        let right = add(scale(right0, cr), scale(down0, sr));
        let down = sub(scale(down0, cr), scale(right0, sr));
        // Columns are the camera axes in world coordinates.
        Rigid {
            rot: [
                [right[0], down[0], forward[0]],
                [right[1], down[1], forward[1]],
                [right[2], down[2], forward[2]],
            ],
            trans: eye,
        }
    }
}

/// Rotation about world z by `angle`, as a rigid transform with translation `t`.
pub fn rot_z(angle: f64, t: V3) -> Rigid {
    let (s, c) = angle.sin_cos();
    Rigid {
        rot: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        trans: t,
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut x = a % tau;
    if x <= -std::f64::consts::PI {
        x += tau;
    } else if x > std::f64::consts::PI {
        x -= tau;
    }
    x
}
