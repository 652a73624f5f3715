//! Pinhole projection and depth lookup.
//!
//! Pixel convention: integer pixel coordinates are pixel centres, so pixel `(x, y)` of a
//! row-major image is at `u = x, v = y`; intrinsics must use the same convention.

use nalgebra::Point3;
use sm_messages::CameraIntrinsics;

use crate::error::AlignError;

/// A borrowed row-major depth map in metres (`0`, negative or non-finite = invalid), so that
/// stages can read depth in place from shared memory.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    width: usize,
    height: usize,
    data: &'a [f32],
}

impl<'a> DepthView<'a> {
    /// Checks that `data` holds exactly `width * height` values.
    pub fn new(width: u32, height: u32, data: &'a [f32]) -> Result<Self, AlignError> {
        let (w, h) = (width as usize, height as usize);
        if w == 0 || h == 0 || data.len() != w * h {
            return Err(AlignError::InvalidInput(format!(
                "depth is {}x{} but holds {} values",
                width,
                height,
                data.len()
            )));
        }
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn data(&self) -> &'a [f32] {
        self.data
    }

    /// Valid depth at an integer pixel.
    pub fn at(&self, x: usize, y: usize) -> Option<f64> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let d = self.data[y * self.width + x];
        (d.is_finite() && d > 0.0).then_some(f64::from(d))
    }

    /// Depth at a sub-pixel position. Bilinear when the four neighbours are valid and agree
    /// (within `max(2 cm, 3 %)`), so that a lookup never blends a foreground edge with the
    /// background behind it; otherwise the nearest valid-looking pixel, or `None`.
    pub fn sample(&self, u: f64, v: f64) -> Option<f64> {
        if !(u.is_finite() && v.is_finite()) {
            return None;
        }
        let max_u = (self.width - 1) as f64;
        let max_v = (self.height - 1) as f64;
        if u < -0.5 || v < -0.5 || u > max_u + 0.5 || v > max_v + 0.5 {
            return None;
        }
        let uc = u.clamp(0.0, max_u);
        let vc = v.clamp(0.0, max_v);
        let x0 = uc.floor() as usize;
        let y0 = vc.floor() as usize;
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let fx = uc - x0 as f64;
        let fy = vc - y0 as f64;
        let quad = [
            self.at(x0, y0),
            self.at(x1, y0),
            self.at(x0, y1),
            self.at(x1, y1),
        ];
        if let [Some(a), Some(b), Some(c), Some(d)] = quad {
            let lo = a.min(b).min(c).min(d);
            let hi = a.max(b).max(c).max(d);
            if hi - lo <= (0.03 * lo).max(0.02) {
                let top = a * (1.0 - fx) + b * fx;
                let bottom = c * (1.0 - fx) + d * fx;
                return Some(top * (1.0 - fy) + bottom * fy);
            }
        }
        self.at(uc.round() as usize, vc.round() as usize)
    }
}

/// Depth of one surface fitted over a window of pixels, how many pixels it rests on, and
/// how steeply the surface's depth changes across the image (metres per pixel; 0 for a
/// plain lookup, which measures no slope).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FittedDepth {
    pub z: f64,
    pub pixels: usize,
    pub gradient_m_per_px: f64,
}

impl DepthView<'_> {
    /// Depth at `(u, v)` from a plane fitted over the `(2·radius+1)²` window around it.
    ///
    /// A structured-light pixel is noisy by several centimetres at 2 m, independently of
    /// its neighbours, so one pixel under a keypoint tilts a pair's fit by degrees; the
    /// window averages that noise away. Only pixels on the keypoint's own surface take part:
    /// those within `gate(z)` metres of the lookup at the keypoint, then within `gate` of
    /// the first plane, so that a window across a silhouette keeps to one side. The plane
    /// (not a mean) keeps slanted floors and walls unbiased. `None` where [`Self::sample`]
    /// has none; the plain lookup (with `pixels: 1`) where too few pixels remain.
    pub fn sample_fitted(
        &self,
        u: f64,
        v: f64,
        radius: usize,
        gate: impl Fn(f64) -> f64,
    ) -> Option<FittedDepth> {
        let z0 = self.sample(u, v)?;
        let plain = FittedDepth {
            z: z0,
            pixels: 1,
            gradient_m_per_px: 0.0,
        };
        if radius == 0 {
            return Some(plain);
        }
        let (xc, yc) = (u.round() as i64, v.round() as i64);
        let r = radius as i64;
        let mut pts: Vec<(f64, f64, f64)> =
            Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
        let g0 = gate(z0);
        for y in (yc - r)..=(yc + r) {
            for x in (xc - r)..=(xc + r) {
                if x < 0 || y < 0 {
                    continue;
                }
                if let Some(z) = self.at(x as usize, y as usize) {
                    if (z - z0).abs() <= g0 {
                        pts.push((x as f64 - u, y as f64 - v, z));
                    }
                }
            }
        }
        let Some(first) = fit_plane(&pts) else {
            return Some(plain);
        };
        let g1 = gate(first[0]);
        pts.retain(|&(dx, dy, z)| (z - (first[0] + first[1] * dx + first[2] * dy)).abs() <= g1);
        if pts.len() < MIN_FIT_PIXELS {
            return Some(plain);
        }
        let plane = fit_plane(&pts).unwrap_or(first);
        Some(if plane[0].is_finite() && plane[0] > 0.0 {
            FittedDepth {
                z: plane[0],
                pixels: pts.len(),
                gradient_m_per_px: plane[1].hypot(plane[2]),
            }
        } else {
            plain
        })
    }
}

/// Fewest pixels a window's plane is fitted to (twice the plane's three unknowns).
const MIN_FIT_PIXELS: usize = 6;

/// Least-squares `z = a + b·dx + c·dy`; `None` when fewer than [`MIN_FIT_PIXELS`] points
/// or degenerate.
fn fit_plane(pts: &[(f64, f64, f64)]) -> Option<[f64; 3]> {
    if pts.len() < MIN_FIT_PIXELS {
        return None;
    }
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(dx, dy, z) in pts {
        let row = nalgebra::Vector3::new(1.0, dx, dy);
        ata += row * row.transpose();
        atb += row * z;
    }
    let x = ata.try_inverse()? * atb;
    Some([x[0], x[1], x[2]])
}

/// Camera-frame point (x right, y down, z forward) seen at pixel `(u, v)` with depth `z`.
pub fn unproject(k: &CameraIntrinsics, u: f64, v: f64, z: f64) -> Point3<f64> {
    Point3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z)
}

/// Pixel of a camera-frame point, or `None` behind (or too close to) the camera.
pub fn project(k: &CameraIntrinsics, p: &Point3<f64>) -> Option<[f64; 2]> {
    if p.z.is_nan() || p.z <= 1e-6 {
        return None;
    }
    Some([k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy])
}

/// Whether a pixel lies inside the image (pixel-centre convention, half-pixel border).
pub fn in_image(k: &CameraIntrinsics, uv: [f64; 2]) -> bool {
    uv[0] >= -0.5
        && uv[1] >= -0.5
        && uv[0] < f64::from(k.width) - 0.5
        && uv[1] < f64::from(k.height) - 0.5
}

/// Rejects intrinsics that would produce NaN or infinite points.
pub fn check_intrinsics(k: &CameraIntrinsics) -> Result<(), AlignError> {
    let ok = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite())
        && k.fx > 0.0
        && k.fy > 0.0
        && k.width > 0
        && k.height > 0;
    if ok {
        Ok(())
    } else {
        Err(AlignError::InvalidInput(format!("bad intrinsics {k:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> CameraIntrinsics {
        CameraIntrinsics {
            fx: 100.0,
            fy: 110.0,
            cx: 31.5,
            cy: 23.5,
            width: 64,
            height: 48,
        }
    }

    #[test]
    fn project_inverts_unproject() {
        let p = unproject(&k(), 10.25, 40.5, 2.5);
        let uv = project(&k(), &p).expect("in front");
        assert!((uv[0] - 10.25).abs() < 1e-12 && (uv[1] - 40.5).abs() < 1e-12);
        assert!(project(&k(), &Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn sampling_interpolates_smooth_depth_but_not_across_edges() {
        let (w, h) = (4usize, 3usize);
        let mut d = vec![2.0f32; w * h];
        d[1] = 2.02; // smooth
        d[2] = 5.0; // an edge to the background
        d[w + 3] = 0.0; // invalid
        let v = DepthView::new(w as u32, h as u32, &d).expect("view");
        let s = v.sample(0.5, 0.0).expect("valid");
        assert!((s - 2.01).abs() < 1e-6, "{s}");
        // Across the edge: nearest pixel, never a blend like 3.5.
        let e = v.sample(1.4, 0.0).expect("valid");
        assert!((e - 2.02).abs() < 1e-6, "{e}");
        assert!(v.at(3, 1).is_none());
        assert!(v.sample(10.0, 0.0).is_none());
        assert!(DepthView::new(5, 3, &d).is_err());
    }
}
