//! Ground-truth stand-ins for models, for benchmarks and tests only. Everything here is an
//! oracle and must be reported as such (`matches.oracle`, `similarity.oracle`,
//! `detect.oracle`).

use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_messages::CameraIntrinsics;

use crate::camera::{in_image, project, unproject, DepthView};
use crate::objects::ObservedObject;
use sm_vision::matching::PixelMatch;

/// A pixel in one frame and where it lands in another.
type PixelPair = ([f64; 2], [f64; 2]);

/// Points, pixel box and pixel count of one instance.
type Instance = (Vec<Point3<f64>>, [f32; 4], usize);

/// A frame as the oracles see it.
#[derive(Debug, Clone, Copy)]
pub struct OracleFrame<'a> {
    pub intrinsics: CameraIntrinsics,
    pub depth: DepthView<'a>,
    pub world_from_camera: Isometry3<f64>,
}

/// Pixels of `a` (on a grid of `stride_px`) that are visible in `b`, with their position in
/// `b`: lifted with `a`'s depth, moved with the true poses, kept when `b`'s depth agrees
/// within `max(3 cm, 3 %)`.
fn covisible(a: &OracleFrame, b: &OracleFrame, stride_px: usize) -> (usize, Vec<PixelPair>) {
    let b_from_a = b.world_from_camera.inverse() * a.world_from_camera;
    let s = stride_px.max(1);
    let mut total = 0;
    let mut out = Vec::new();
    for y in (s / 2..a.depth.height()).step_by(s) {
        for x in (s / 2..a.depth.width()).step_by(s) {
            let Some(z) = a.depth.at(x, y) else { continue };
            total += 1;
            let q = b_from_a * unproject(&a.intrinsics, x as f64, y as f64, z);
            let Some(uv) = project(&b.intrinsics, &q) else {
                continue;
            };
            if !in_image(&b.intrinsics, uv) {
                continue;
            }
            let Some(zb) = b.depth.sample(uv[0], uv[1]) else {
                continue;
            };
            if (zb - q.z).abs() <= (0.03 * q.z).max(0.03) {
                out.push(([x as f64, y as f64], uv));
            }
        }
    }
    (total, out)
}

/// `matches.oracle`: ground-truth pixel correspondences from depth and true poses, with
/// Gaussian-like pixel noise of `noise_px` (uniform sum, deterministic for `seed`).
pub fn oracle_matches(
    a: &OracleFrame,
    b: &OracleFrame,
    stride_px: usize,
    noise_px: f64,
    seed: u64,
) -> Vec<PixelMatch> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (_, pairs) = covisible(a, b, stride_px);
    pairs
        .into_iter()
        .map(|(pa, pb)| {
            let mut jitter = || -> f64 {
                if noise_px <= 0.0 {
                    return 0.0;
                }
                let s: f64 = (0..3).map(|_| rng.random_range(-1.0..1.0)).sum();
                s * noise_px
            };
            let nb = [pb[0] + jitter(), pb[1] + jitter()];
            (
                [pa[0] as f32, pa[1] as f32],
                [nb[0] as f32, nb[1] as f32],
                1.0,
            )
        })
        .collect()
}

/// `similarity.oracle`: the symmetric fraction of co-visible pixels, standing in for CLIP
/// cosine similarity (row-major `n x n`, 1 on the diagonal).
pub fn covisibility_similarity(frames: &[OracleFrame], stride_px: usize) -> Vec<f64> {
    let n = frames.len();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0;
        for j in i + 1..n {
            let (ti, ij) = covisible(&frames[i], &frames[j], stride_px);
            let (tj, ji) = covisible(&frames[j], &frames[i], stride_px);
            let f = |t: usize, c: usize| if t == 0 { 0.0 } else { c as f64 / t as f64 };
            let w = 0.5 * (f(ti, ij.len()) + f(tj, ji.len()));
            m[i * n + j] = w;
            m[j * n + i] = w;
        }
    }
    m
}

/// `detect.oracle`: one object per instance id of a row-major instance mask (0 =
/// background), with its box and depth-lifted points; `label_of(id)` names the instance
/// (`None` skips it, e.g. walls and floor).
pub fn objects_from_instance_mask<L>(
    mask: &[u32],
    depth: &DepthView,
    intrinsics: &CameraIntrinsics,
    min_pixels: usize,
    mut label_of: L,
) -> Vec<ObservedObject>
where
    L: FnMut(u32) -> Option<String>,
{
    use std::collections::BTreeMap;
    let w = depth.width();
    if mask.len() != w * depth.height() {
        return Vec::new();
    }
    let mut by_id: BTreeMap<u32, Instance> = BTreeMap::new();
    for (i, &id) in mask.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let e = by_id
            .entry(id)
            .or_insert_with(|| (Vec::new(), [f32::MAX, f32::MAX, f32::MIN, f32::MIN], 0));
        e.2 += 1;
        let (xf, yf) = (x as f32, y as f32);
        e.1 = [
            e.1[0].min(xf),
            e.1[1].min(yf),
            e.1[2].max(xf),
            e.1[3].max(yf),
        ];
        if let Some(z) = depth.at(x, y) {
            e.0.push(unproject(intrinsics, x as f64, y as f64, z));
        }
    }
    by_id
        .into_iter()
        .filter(|(_, (_, _, n))| *n >= min_pixels)
        .filter_map(|(id, (points, bbox, _))| {
            Some(ObservedObject {
                label: label_of(id)?,
                score: 1.0,
                bbox,
                points_in_camera: points,
                recovered_from: None,
            })
        })
        .collect()
}
