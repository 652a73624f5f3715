//! Background surfaces for the depth-cluster mask. A detection box is the object's extent in
//! the image, so a surface that goes on well past the box (the floor under a chair, the wall
//! behind a toilet) is background there, even where it shares the object's depth layer. The
//! planes are found once per frame by RANSAC over sampled depth pixels and split into
//! connected pieces of the image (the seats of two chairs lie in one plane but are two
//! pieces); a piece is background for a box when its density in a ring around the box is
//! comparable to its density inside.

use sm_messages::CameraIntrinsics;

use crate::depth::DepthMap;

/// Tuning of [`find_planes`] and [`background_in_box`].
#[derive(Debug, Clone, PartialEq)]
pub struct StructureParams {
    /// Sample every n-th pixel each way for the plane search.
    pub stride: u32,
    /// RANSAC hypotheses per plane.
    pub iterations: usize,
    /// Planes extracted per frame at most.
    pub max_planes: usize,
    /// A plane needs at least this fraction of the frame's sampled valid pixels.
    pub min_fraction: f32,
    /// Inlier distance: `max(distance_m, relative_distance * depth)`; 2 % is about 1.5x the
    /// median relative error of the simulated sensor depth (a tighter band leaves most of a
    /// noisy floor off its plane, a wider one takes more of an object's base with it).
    pub distance_m: f32,
    pub relative_distance: f32,
    /// The ring around a box extends this fraction of the box's width/height on each side.
    pub ring: f32,
    /// A plane piece is background in a box when its pixel density in the ring is at least
    /// this fraction of its density in the box.
    pub density_ratio: f32,
    /// When removing the background would leave less than this fraction of the box's valid
    /// pixels, nothing is removed (the object itself is planar and fills its box's surround,
    /// or the box holds nothing else).
    pub min_kept: f32,
}

impl Default for StructureParams {
    fn default() -> Self {
        StructureParams {
            stride: 4,
            iterations: 200,
            max_planes: 6,
            min_fraction: 0.03,
            distance_m: 0.02,
            relative_distance: 0.02,
            ring: 0.5,
            density_ratio: 0.5,
            min_kept: 0.1,
        }
    }
}

/// Planes of one frame and, per pixel, which one it lies on.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePlanes {
    /// `[nx, ny, nz, d]` with unit normal, `n . p + d = 0` for points `p` in camera
    /// coordinates.
    pub planes: Vec<[f32; 4]>,
    pub width: u32,
    pub height: u32,
    /// Row-major; 0 = on no plane (or invalid depth), `k` = on `planes[k - 1]`.
    pub labels: Vec<u8>,
    /// Row-major; 0 = on no plane, `k` = on connected piece `k` (4-neighbours on the same
    /// plane).
    pub pieces: Vec<u32>,
    /// Number of pieces (the largest id).
    pub piece_count: u32,
}

impl FramePlanes {
    fn piece(&self, x: u32, y: u32) -> u32 {
        self.pieces[y as usize * self.width as usize + x as usize]
    }
}

/// Connected pieces of equal non-zero labels (4-neighbours), numbered from 1.
fn connected_pieces(labels: &[u8], width: usize, height: usize) -> (Vec<u32>, u32) {
    let mut pieces = vec![0u32; labels.len()];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..labels.len() {
        if labels[start] == 0 || pieces[start] != 0 {
            continue;
        }
        next += 1;
        pieces[start] = next;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % width, i / width);
            let neighbours = [
                (x > 0).then(|| i - 1),
                (x + 1 < width).then(|| i + 1),
                (y > 0).then(|| i - width),
                (y + 1 < height).then(|| i + width),
            ];
            for j in neighbours.into_iter().flatten() {
                if pieces[j] == 0 && labels[j] == labels[i] {
                    pieces[j] = next;
                    stack.push(j);
                }
            }
        }
    }
    (pieces, next)
}

fn point(depth: &DepthMap, camera: &CameraIntrinsics, x: u32, y: u32) -> Option<[f32; 3]> {
    let z = depth.at(x, y)?;
    (z > 0.0 && z.is_finite()).then(|| {
        let zf = f64::from(z);
        [
            ((f64::from(x) - camera.cx) * zf / camera.fx) as f32,
            ((f64::from(y) - camera.cy) * zf / camera.fy) as f32,
            z,
        ]
    })
}

fn plane_through(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Option<[f32; 4]> {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len.is_nan() || len <= 1e-6 {
        return None;
    }
    let n = [n[0] / len, n[1] / len, n[2] / len];
    Some([n[0], n[1], n[2], -(n[0] * a[0] + n[1] * a[1] + n[2] * a[2])])
}

fn on_plane(plane: &[f32; 4], p: &[f32; 3], params: &StructureParams) -> bool {
    let d = plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] + plane[3];
    d.abs() <= params.distance_m.max(params.relative_distance * p[2])
}

/// Deterministic xorshift, so that a frame always gives the same planes.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n as u64) as usize
    }
}

/// The frame's large planes, largest first, and every pixel's plane. `depth` must be metric.
pub fn find_planes(
    depth: &DepthMap,
    camera: &CameraIntrinsics,
    params: &StructureParams,
) -> FramePlanes {
    let stride = params.stride.max(1);
    let mut samples: Vec<[f32; 3]> = Vec::new();
    for y in (0..depth.height).step_by(stride as usize) {
        for x in (0..depth.width).step_by(stride as usize) {
            if let Some(p) = point(depth, camera, x, y) {
                samples.push(p);
            }
        }
    }
    let min_inliers = ((samples.len() as f32 * params.min_fraction).ceil() as usize).max(3);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut planes = Vec::new();
    while planes.len() < params.max_planes.min(u8::MAX as usize) && samples.len() >= min_inliers {
        let mut best: Option<([f32; 4], usize)> = None;
        for _ in 0..params.iterations {
            let n = samples.len();
            let (a, b, c) = (rng.below(n), rng.below(n), rng.below(n));
            let Some(plane) = plane_through(samples[a], samples[b], samples[c]) else {
                continue;
            };
            let count = samples
                .iter()
                .filter(|p| on_plane(&plane, p, params))
                .count();
            if best.is_none_or(|(_, c)| count > c) {
                best = Some((plane, count));
            }
        }
        let Some((plane, _)) = best.filter(|(_, c)| *c >= min_inliers) else {
            break;
        };
        samples.retain(|p| !on_plane(&plane, p, params));
        planes.push(plane);
    }
    let mut labels = vec![0u8; depth.width as usize * depth.height as usize];
    for y in 0..depth.height {
        for x in 0..depth.width {
            if let Some(p) = point(depth, camera, x, y) {
                if let Some(k) = planes.iter().position(|pl| on_plane(pl, &p, params)) {
                    labels[y as usize * depth.width as usize + x as usize] = (k + 1) as u8;
                }
            }
        }
    }
    let (pieces, piece_count) =
        connected_pieces(&labels, depth.width as usize, depth.height as usize);
    FramePlanes {
        planes,
        width: depth.width,
        height: depth.height,
        labels,
        pieces,
        piece_count,
    }
}

/// Per pixel of `bbox` (row-major over the clipped box, as `BoxMask`), whether it lies on a
/// plane piece that is background for this box; `None` when nothing in the box is.
pub fn background_in_box(
    planes: &FramePlanes,
    bbox: [f32; 4],
    params: &StructureParams,
) -> Option<Vec<bool>> {
    if planes.planes.is_empty() {
        return None;
    }
    let (w, h) = (planes.width as f32, planes.height as f32);
    let clip = |v: f32, max: f32| v.clamp(0.0, max) as u32;
    let (x0, y0) = (clip(bbox[0].floor(), w), clip(bbox[1].floor(), h));
    let (x1, y1) = (clip(bbox[2].ceil(), w), clip(bbox[3].ceil(), h));
    if x1 <= x0 || y1 <= y0 {
        return None;
    }
    let (bw, bh) = ((x1 - x0) as f32, (y1 - y0) as f32);
    let rx0 = clip((x0 as f32 - params.ring * bw).floor(), w);
    let ry0 = clip((y0 as f32 - params.ring * bh).floor(), h);
    let rx1 = clip((x1 as f32 + params.ring * bw).ceil(), w);
    let ry1 = clip((y1 as f32 + params.ring * bh).ceil(), h);
    let n = planes.piece_count as usize + 1;
    let (mut inside, mut ring) = (vec![0usize; n], vec![0usize; n]);
    let (mut inside_all, mut ring_all) = (0usize, 0usize);
    for y in ry0..ry1 {
        for x in rx0..rx1 {
            let in_box = (x0..x1).contains(&x) && (y0..y1).contains(&y);
            let l = planes.piece(x, y) as usize;
            if in_box {
                inside[l] += 1;
                inside_all += 1;
            } else {
                ring[l] += 1;
                ring_all += 1;
            }
        }
    }
    if ring_all == 0 {
        return None;
    }
    let background: Vec<bool> = (0..n)
        .map(|l| {
            l > 0
                && inside[l] > 0
                && (ring[l] as f32 / ring_all as f32)
                    >= params.density_ratio * (inside[l] as f32 / inside_all as f32)
        })
        .collect();
    let removed: usize = (1..n).filter(|&l| background[l]).map(|l| inside[l]).sum();
    if removed == 0 {
        return None;
    }
    let mut bits = Vec::with_capacity((x1 - x0) as usize * (y1 - y0) as usize);
    for y in y0..y1 {
        for x in x0..x1 {
            bits.push(background[planes.piece(x, y) as usize]);
        }
    }
    Some(bits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::OutputKind;
    use crate::objects::mask::{dominant_depth_mask_without, MaskParams};
    use crate::objects::mask_score::{score_mask, MaskScore};

    const W: u32 = 200;
    const H: u32 = 150;

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics {
            fx: 150.0,
            fy: 150.0,
            cx: 99.5,
            cy: 74.5,
            width: W,
            height: H,
        }
    }

    /// A box: centre and half-extents in camera coordinates, yaw about the camera's y axis,
    /// instance id.
    type Solid = ([f64; 3], [f64; 3], f64, u16);

    /// Cabinets 0.6 x 0.7 x 0.6 m turned 45 degrees, 3 m ahead on a floor 1.2 m below the
    /// camera, a wall at 5 m; one per x offset, all of one height (their tops coplanar).
    fn cabinets(offsets: &[f64]) -> Vec<Solid> {
        offsets
            .iter()
            .enumerate()
            .map(|(k, dx)| {
                (
                    [*dx, 0.85, 3.0],
                    [0.3, 0.35, 0.3],
                    0.25 * std::f64::consts::PI,
                    k as u16 + 1,
                )
            })
            .collect()
    }

    /// Ray-cast depth (metres along z) and instance ids (0 = floor and wall).
    fn render(solids: &[Solid]) -> (DepthMap, Vec<u16>) {
        let k = camera();
        let mut values = vec![0.0f32; (W * H) as usize];
        let mut ids = vec![0u16; (W * H) as usize];
        for v in 0..H {
            for u in 0..W {
                let d = [
                    (f64::from(u) - k.cx) / k.fx,
                    (f64::from(v) - k.cy) / k.fy,
                    1.0,
                ];
                let mut best = (5.0, 0u16);
                if d[1] > 0.0 && 1.2 / d[1] < best.0 {
                    best = (1.2 / d[1], 0);
                }
                for (c, half, yaw, id) in solids {
                    // The ray from the origin in the box's frame.
                    let (sy, cy) = yaw.sin_cos();
                    let local = |p: [f64; 3]| [cy * p[0] - sy * p[2], p[1], sy * p[0] + cy * p[2]];
                    let o = local([-c[0], -c[1], -c[2]]);
                    let r = local(d);
                    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                    for a in 0..3 {
                        if r[a].abs() < 1e-12 {
                            if o[a].abs() > half[a] {
                                t0 = f64::INFINITY;
                            }
                            continue;
                        }
                        let (ta, tb) = ((-half[a] - o[a]) / r[a], (half[a] - o[a]) / r[a]);
                        t0 = t0.max(ta.min(tb));
                        t1 = t1.min(ta.max(tb));
                    }
                    if t0 <= t1 && t0 < best.0 {
                        best = (t0, *id);
                    }
                }
                let i = (v * W + u) as usize;
                values[i] = best.0 as f32;
                ids[i] = best.1;
            }
        }
        let depth = DepthMap {
            width: W,
            height: H,
            values,
            kind: OutputKind::Metric,
        };
        (depth, ids)
    }

    fn pixel_box(ids: &[u16], id: u16) -> [f32; 4] {
        let (mut x0, mut y0, mut x1, mut y1) = (W, H, 0, 0);
        for (i, v) in ids.iter().enumerate() {
            if *v == id {
                let (x, y) = (i as u32 % W, i as u32 / W);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
            }
        }
        [x0 as f32, y0 as f32, x1 as f32, y1 as f32]
    }

    #[test]
    fn the_floor_and_the_wall_are_found() {
        let (depth, _) = render(&cabinets(&[0.0]));
        let planes = find_planes(&depth, &camera(), &StructureParams::default());
        let has = |axis: usize| planes.planes.iter().any(|p| p[axis].abs() > 0.99);
        assert!(has(1), "no floor among {:?}", planes.planes);
        assert!(has(2), "no wall among {:?}", planes.planes);
    }

    #[test]
    fn the_floor_beside_a_turned_cabinet_leaves_its_mask() {
        let (depth, ids) = render(&cabinets(&[0.0]));
        let bbox = pixel_box(&ids, 1);
        let valid = |x: u32, y: u32| depth.at(x, y).is_some_and(|z| z > 0.0);
        let off = MaskParams {
            structure: None,
            ..MaskParams::default()
        };
        let plain = score_mask(
            &dominant_depth_mask_without(&depth, bbox, &off, None),
            &ids,
            W,
            1,
            valid,
        );
        // The floor in the box's lower corners lies in the cabinet's depth layer.
        assert!(plain.on_room > 200, "{plain:?}");
        let params = MaskParams::default();
        let s = params.structure.clone().expect("on by default");
        let planes = find_planes(&depth, &camera(), &s);
        let background = background_in_box(&planes, bbox, &s);
        let mask = dominant_depth_mask_without(&depth, bbox, &params, background.as_deref());
        let with = score_mask(&mask, &ids, W, 1, valid);
        assert!(
            with.on_room * 10 < plain.on_room,
            "floor pixels {} with planes, {} without",
            with.on_room,
            plain.on_room
        );
        // What the floor's inlier band (sensor noise allows 8 cm at 3 m) takes of the
        // cabinet's base, and no more.
        assert!(
            with.hit as f64 >= 0.9 * plain.hit as f64,
            "{with:?} vs {plain:?}"
        );
    }

    /// The cabinet's mask with background planes, scored against its instance.
    fn planes_mask_score(solids: &[Solid], id: u16) -> MaskScore {
        let (depth, ids) = render(solids);
        let s = StructureParams::default();
        let planes = find_planes(&depth, &camera(), &s);
        let bbox = pixel_box(&ids, id);
        let background = background_in_box(&planes, bbox, &s);
        let mask = dominant_depth_mask_without(
            &depth,
            bbox,
            &MaskParams::default(),
            background.as_deref(),
        );
        score_mask(&mask, &ids, W, id, |x, y| {
            depth.at(x, y).is_some_and(|z| z > 0.0)
        })
    }

    #[test]
    fn a_coplanar_neighbour_does_not_make_a_top_background() {
        // Two cabinets of one height: their tops lie in one plane but are two pieces, so the
        // neighbour's top in the ring does not make this one's top background.
        let alone = planes_mask_score(&cabinets(&[0.7]), 1);
        let paired = planes_mask_score(&cabinets(&[-0.7, 0.7]), 2);
        assert!(alone.truth > 1000 && paired.truth > 1000);
        assert!(
            paired.hit as f64 >= 0.98 * alone.hit as f64,
            "{paired:?} beside a neighbour, {alone:?} alone"
        );
    }
}
