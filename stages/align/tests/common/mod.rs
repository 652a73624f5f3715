//! A tiny ray-cast scene for the tests: a floor (z = 0, world +z up) and axis-aligned
//! boxes, seen by pinhole cameras (x right, y down, z forward) placed with `look_at`.
#![allow(dead_code)]

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sm_messages::CameraIntrinsics;

pub const W: u32 = 96;
pub const H: u32 = 72;

pub fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 70.0,
        fy: 70.0,
        cx: (W as f64 - 1.0) / 2.0,
        cy: (H as f64 - 1.0) / 2.0,
        width: W,
        height: H,
    }
}

#[derive(Debug, Clone)]
pub struct SceneBox {
    pub id: u32,
    pub label: &'static str,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl SceneBox {
    pub fn centre(&self) -> [f64; 3] {
        [
            0.5 * (self.lo[0] + self.hi[0]),
            0.5 * (self.lo[1] + self.hi[1]),
            0.5 * (self.lo[2] + self.hi[2]),
        ]
    }
}

/// `world_from_camera` of a camera at `eye` looking at `target` (world +z up).
pub fn look_at(eye: [f64; 3], target: [f64; 3]) -> Isometry3<f64> {
    let e = Vector3::from(eye);
    let f = (Vector3::from(target) - e).normalize();
    let r = f.cross(&Vector3::z()).normalize();
    let d = f.cross(&r);
    let m = Matrix3::from_columns(&[r, d, f]);
    Isometry3::from_parts(
        Translation3::from(e),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
    )
}

fn ray_box(o: &Vector3<f64>, d: &Vector3<f64>, b: &SceneBox) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a] < b.lo[a] || o[a] > b.hi[a] {
                return None;
            }
            continue;
        }
        let ta = (b.lo[a] - o[a]) / d[a];
        let tb = (b.hi[a] - o[a]) / d[a];
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1 && t0 > 1e-6).then_some(t0)
}

/// Depth (metres along camera z) and instance ids (0 = floor or nothing).
pub fn render(world_from_camera: &Isometry3<f64>, boxes: &[SceneBox]) -> (Vec<f32>, Vec<u32>) {
    let k = intrinsics();
    let o = world_from_camera.translation.vector;
    let mut depth = vec![0.0f32; (W * H) as usize];
    let mut ids = vec![0u32; (W * H) as usize];
    for y in 0..H {
        for x in 0..W {
            let dc = Vector3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
            let d = world_from_camera.rotation * dc;
            let mut best = f64::INFINITY;
            let mut id = 0;
            if d.z < -1e-9 {
                let t = -o.z / d.z;
                if t > 0.0 && t < 20.0 {
                    best = t;
                }
            }
            for b in boxes {
                if let Some(t) = ray_box(&o, &d, b) {
                    if t < best {
                        best = t;
                        id = b.id;
                    }
                }
            }
            if best.is_finite() {
                let i = (y * W + x) as usize;
                depth[i] = best as f32;
                ids[i] = id;
            }
        }
    }
    (depth, ids)
}

pub fn label_of(boxes: &[SceneBox]) -> impl FnMut(u32) -> Option<String> + '_ {
    move |id| {
        boxes
            .iter()
            .find(|b| b.id == id)
            .map(|b| b.label.to_string())
    }
}

/// A small deterministic generator for test noise (splitmix64).
pub struct Noise(pub u64);

impl Noise {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately standard normal (sum of 12 uniforms).
    pub fn gauss(&mut self) -> f64 {
        (0..12).map(|_| self.unit()).sum::<f64>() - 6.0
    }
    pub fn vec3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma
    }
}

pub fn point(p: [f64; 3]) -> Point3<f64> {
    Point3::from(p)
}
