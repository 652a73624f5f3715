//! Planar-polygon rasteriser with exact per-pixel depth.
//!
//! Every surface of a room of boxes is a planar convex quad, so instead of interpolating
//! depth we evaluate the plane: for pixel centre (u, v) the camera ray is
//! r = ((u - cx)/fx, (v - cy)/fy, 1) and the face plane n·X = h meets it at z = h / (n·r).
//! 1/z is therefore affine in (u, v) and the z-buffer holds it exactly (to f32 rounding).
//! Pixel centres are at integer coordinates (cx = (W-1)/2 puts the principal point at the
//! image centre).

use crate::format::Camera;
use crate::math::{cross, dot, normalize, sub, Rigid, V3};

/// Near clipping distance, metres.
pub const NEAR: f64 = 0.05;

/// No face at this pixel.
pub const NO_FACE: u32 = u32::MAX;

/// One planar convex quad with its surface parameterisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    pub verts: [V3; 4],
    /// Unit normal pointing to the side from which the face is visible.
    pub normal: V3,
    /// Instance id (0 = room).
    pub instance: u16,
    /// Index into the texture list.
    pub material: usize,
    /// Texture coordinates in metres: s = (p - origin)·u_axis, t = (p - origin)·v_axis.
    pub origin: V3,
    pub u_axis: V3,
    pub v_axis: V3,
}

impl Face {
    /// A quad from its corners in order; the normal is (v1 - v0) x (v3 - v0), normalised.
    pub fn quad(verts: [V3; 4], instance: u16, material: usize, uv_offset: [f64; 2]) -> Face {
        let e1 = sub(verts[1], verts[0]);
        let e3 = sub(verts[3], verts[0]);
        let normal = normalize(cross(e1, e3));
        let u_axis = normalize(e1);
        let v_axis = normalize(cross(normal, u_axis));
        let origin = [
            verts[0][0] - uv_offset[0] * u_axis[0] - uv_offset[1] * v_axis[0],
            verts[0][1] - uv_offset[0] * u_axis[1] - uv_offset[1] * v_axis[1],
            verts[0][2] - uv_offset[0] * u_axis[2] - uv_offset[1] * v_axis[2],
        ];
        Face {
            verts,
            normal,
            instance,
            material,
            origin,
            u_axis,
            v_axis,
        }
    }
}

/// The z-buffer and face-index buffer of one view.
#[derive(Debug, Clone)]
pub struct Raster {
    pub width: usize,
    pub height: usize,
    /// 1/z per pixel (0 = nothing).
    pub inv_z: Vec<f32>,
    pub face: Vec<u32>,
}

impl Raster {
    pub fn new(width: usize, height: usize) -> Raster {
        Raster {
            width,
            height,
            inv_z: vec![0.0; width * height],
            face: vec![NO_FACE; width * height],
        }
    }

    fn clear(&mut self) {
        self.inv_z.fill(0.0);
        self.face.fill(NO_FACE);
    }

    /// z-depth along the optical axis at pixel `i`, 0 where nothing was drawn.
    pub fn depth(&self, i: usize) -> f32 {
        let iz = self.inv_z[i];
        if iz > 0.0 {
            1.0 / iz
        } else {
            0.0
        }
    }
}

/// Draws all faces seen from `world_from_camera` into `out` (cleared first).
pub fn rasterise(camera: &Camera, world_from_camera: &Rigid, faces: &[Face], out: &mut Raster) {
    out.clear();
    let camera_from_world = world_from_camera.inverse();
    let eye = world_from_camera.trans;
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    let mut poly: Vec<V3> = Vec::with_capacity(8);
    let mut clipped: Vec<V3> = Vec::with_capacity(8);
    let mut proj: Vec<[f64; 2]> = Vec::with_capacity(8);
    for (fi, face) in faces.iter().enumerate() {
        // Back-face cull: the eye must be on the visible side.
        let facing = dot(face.normal, sub(eye, face.verts[0]));
        if facing.is_nan() || facing <= 1e-9 {
            continue;
        }
        poly.clear();
        poly.extend(face.verts.iter().map(|v| camera_from_world.apply(*v)));
        clip_near(&poly, &mut clipped);
        if clipped.len() < 3 {
            continue;
        }
        let n = camera_from_world.rotate(face.normal);
        let h = dot(n, poly[0]);
        if h.is_nan() || h >= 0.0 {
            continue;
        }
        // inv_z = a*u + b*v + c
        let a = n[0] / (fx * h);
        let b = n[1] / (fy * h);
        let c = (n[2] - n[0] * cx / fx - n[1] * cy / fy) / h;
        proj.clear();
        proj.extend(
            clipped
                .iter()
                .map(|p| [fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy]),
        );
        fill_convex(&proj, fi as u32, [a, b, c], out);
    }
}

/// Sutherland–Hodgman against z >= NEAR.
fn clip_near(poly: &[V3], out: &mut Vec<V3>) {
    out.clear();
    let n = poly.len();
    for i in 0..n {
        let p = poly[i];
        let q = poly[(i + 1) % n];
        let pin = p[2] >= NEAR;
        let qin = q[2] >= NEAR;
        if pin {
            out.push(p);
        }
        if pin != qin {
            let t = (NEAR - p[2]) / (q[2] - p[2]);
            out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), NEAR]);
        }
    }
}

/// Scan-converts a convex polygon: pixel (x, y) is covered when its centre lies in
/// [left, right) of the row's span, so faces sharing an edge neither overlap nor crack.
fn fill_convex(pts: &[[f64; 2]], face: u32, plane: [f64; 3], out: &mut Raster) {
    let (w, h) = (out.width as i64, out.height as i64);
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut xmin, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
    }
    if xmax < 0.0 || ymax < 0.0 || xmin >= w as f64 || ymin >= h as f64 {
        return;
    }
    let y0 = (ymin.ceil() as i64).max(0);
    let y1 = ((ymax.ceil() as i64) - 1).min(h - 1);
    let n = pts.len();
    for y in y0..=y1 {
        let yf = y as f64;
        let (mut left, mut right) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..n {
            // Canonical endpoint order so shared edges give bit-identical crossings.
            let (mut p, mut q) = (pts[i], pts[(i + 1) % n]);
            if (q[1], q[0]) < (p[1], p[0]) {
                std::mem::swap(&mut p, &mut q);
            }
            if p[1] == q[1] || yf < p[1] || yf >= q[1] {
                continue;
            }
            let x = p[0] + (yf - p[1]) * (q[0] - p[0]) / (q[1] - p[1]);
            left = left.min(x);
            right = right.max(x);
        }
        if left > right {
            continue;
        }
        let xs = (left.ceil() as i64).max(0);
        let xe = ((right.ceil() as i64) - 1).min(w - 1);
        if xs > xe {
            continue;
        }
        let row = (y * w) as usize;
        let mut iz = plane[0] * xs as f64 + plane[1] * yf + plane[2];
        for x in xs..=xe {
            let idx = row + x as usize;
            let v = iz as f32;
            if v > out.inv_z[idx] {
                out.inv_z[idx] = v;
                out.face[idx] = face;
            }
            iz += plane[0];
        }
    }
}
