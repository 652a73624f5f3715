//! The BEV image: top-down view of the memory (x to the right, y up), metric grid, object
//! footprints in their unique colours, legend, root camera.

use image::{Rgb, RgbImage};
use sm_memory::geometry::P2;
use sm_memory::Memory;

use crate::font::{draw_text, put, text_width, GLYPH_H};
use crate::RasterError;

/// Smallest image side accepted.
pub const MIN_SIDE: u32 = 64;

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const MAP_BG: Rgb<u8> = Rgb([246, 246, 246]);
const GRID: Rgb<u8> = Rgb([205, 205, 205]);
const AXIS: Rgb<u8> = Rgb([150, 150, 150]);
const LABEL: Rgb<u8> = Rgb([90, 90, 90]);
const ROOM: Rgb<u8> = Rgb([120, 120, 120]);

/// Rendering parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct BevOptions {
    pub width: u32,
    pub height: u32,
    /// Empty space around the content, metres.
    pub margin_m: f64,
    /// Draw the legend panel on the right.
    pub legend: bool,
    /// Half-size of a drawn point in the `points` format, pixels.
    pub point_radius_px: u32,
}

impl Default for BevOptions {
    fn default() -> Self {
        BevOptions {
            width: 640,
            height: 640,
            margin_m: 0.5,
            legend: true,
            point_radius_px: 1,
        }
    }
}

/// Dense points of one object (memory coordinates), for the `points` format.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPoints {
    pub object_id: u32,
    pub points: Vec<[f64; 3]>,
}

/// Where world floor coordinates land in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevTransform {
    /// Pixels per metre.
    pub scale: f64,
    /// World (x, y) of the map area's top-left pixel corner.
    pub world_top_left: P2,
    /// Pixel offset of the map area's top-left corner.
    pub origin_px: [f64; 2],
    /// Map area size in pixels.
    pub map_px: [u32; 2],
}

impl BevTransform {
    /// Continuous pixel coordinates (x right, y down) of a world floor point.
    pub fn world_to_pixel(&self, p: P2) -> [f64; 2] {
        [
            self.origin_px[0] + (p[0] - self.world_top_left[0]) * self.scale,
            self.origin_px[1] + (self.world_top_left[1] - p[1]) * self.scale,
        ]
    }

    /// World floor point at continuous pixel coordinates.
    pub fn pixel_to_world(&self, px: [f64; 2]) -> P2 {
        [
            self.world_top_left[0] + (px[0] - self.origin_px[0]) / self.scale,
            self.world_top_left[1] - (px[1] - self.origin_px[1]) / self.scale,
        ]
    }
}

/// Layout of the image: text scale, margins, legend panel, transform.
struct Layout {
    text_scale: u32,
    legend_x: u32,
    transform: BevTransform,
}

fn layout(memory: &Memory, options: &BevOptions, points: Option<&[ObjectPoints]>) -> Layout {
    let (w, h) = (options.width, options.height);
    let s = (w.min(h) / 320).max(1);
    let legend_w = if options.legend && !memory.objects.is_empty() {
        let longest = memory
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| text_width(&legend_entry(i, &o.label), s))
            .max()
            .unwrap_or(0);
        (longest + GLYPH_H * s + 10 * s).min(w * 2 / 5)
    } else {
        0
    };
    let legend_x = w - legend_w;
    let left = text_width("-00", s) + 4 * s;
    let bottom = GLYPH_H * s + 4 * s;
    let top = 2 * s;
    let map_w = legend_x.saturating_sub(left + 2 * s).max(8);
    let map_h = h.saturating_sub(bottom + top).max(8);

    let (lo, hi) = content_bounds(memory, points);
    let m = options.margin_m.max(0.0);
    let (lo, hi) = ([lo[0] - m, lo[1] - m], [hi[0] + m, hi[1] + m]);
    let ext = [(hi[0] - lo[0]).max(1e-3), (hi[1] - lo[1]).max(1e-3)];
    let scale = (f64::from(map_w) / ext[0]).min(f64::from(map_h) / ext[1]);
    // Centre the content in the map area.
    let pad_x = (f64::from(map_w) / scale - ext[0]) / 2.0;
    let pad_y = (f64::from(map_h) / scale - ext[1]) / 2.0;
    Layout {
        text_scale: s,
        legend_x,
        transform: BevTransform {
            scale,
            world_top_left: [lo[0] - pad_x, hi[1] + pad_y],
            origin_px: [f64::from(left), f64::from(top)],
            map_px: [map_w, map_h],
        },
    }
}

/// Floor-plane bounds of everything drawn: room, boxes, points, camera.
fn content_bounds(memory: &Memory, points: Option<&[ObjectPoints]>) -> (P2, P2) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut add = |p: P2| {
        if p[0].is_finite() && p[1].is_finite() {
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
            hi = [hi[0].max(p[0]), hi[1].max(p[1])];
        }
    };
    if let Some(r) = &memory.room {
        add([r.min[0], r.min[1]]);
        add([r.max[0], r.max[1]]);
    }
    for o in &memory.objects {
        for c in o.bbox.footprint() {
            add(c);
        }
    }
    for op in points.unwrap_or(&[]) {
        for p in &op.points {
            add([p[0], p[1]]);
        }
    }
    if let Some((p, _)) = camera_pose_xy(memory) {
        add(p);
    }
    if lo[0] > hi[0] {
        ([-1.0, -1.0], [1.0, 1.0])
    } else {
        (lo, hi)
    }
}

/// The root camera's floor position and unit heading (its optical axis projected on the
/// floor; the image's up direction when it looks straight down).
pub fn camera_pose_xy(memory: &Memory) -> Option<(P2, P2)> {
    let m = memory.world_from_root_camera?;
    let pos = [m[0][3], m[1][3]];
    let candidates = [[m[0][2], m[1][2]], [-m[0][1], -m[1][1]]];
    let heading = candidates.into_iter().find_map(|h| {
        let n = (h[0] * h[0] + h[1] * h[1]).sqrt();
        (n > 1e-6).then_some([h[0] / n, h[1] / n])
    })?;
    Some((pos, heading))
}

/// The transform `render_bev` uses for these inputs (for tests and overlays).
pub fn bev_transform(
    memory: &Memory,
    options: &BevOptions,
    points: Option<&[ObjectPoints]>,
) -> BevTransform {
    layout(memory, options, points).transform
}

fn legend_entry(index: usize, label: &str) -> String {
    format!("{} {}", index + 1, label)
}

/// Draw the BEV image. With `points`, objects that have points are drawn as their points
/// (the `points` format) and the rest as box outlines; without, as filled boxes.
pub fn render_bev(
    memory: &Memory,
    options: &BevOptions,
    points: Option<&[ObjectPoints]>,
) -> Result<RgbImage, RasterError> {
    if options.width < MIN_SIDE || options.height < MIN_SIDE {
        return Err(RasterError::TooSmall {
            width: options.width,
            height: options.height,
            min: MIN_SIDE,
        });
    }
    let lay = layout(memory, options, points);
    let t = lay.transform;
    let s = lay.text_scale;
    let mut img = RgbImage::from_pixel(options.width, options.height, WHITE);

    let [ox, oy] = t.origin_px;
    let (x0, y0) = (ox as i64, oy as i64);
    let (x1, y1) = (x0 + i64::from(t.map_px[0]), y0 + i64::from(t.map_px[1]));
    fill_rect(&mut img, x0, y0, x1, y1, MAP_BG);
    draw_grid(&mut img, &t, s, (x0, y0, x1, y1));

    if let Some(r) = &memory.room {
        let corners = [
            [r.min[0], r.min[1]],
            [r.max[0], r.min[1]],
            [r.max[0], r.max[1]],
            [r.min[0], r.max[1]],
        ];
        outline(&mut img, &corners.map(|c| t.world_to_pixel(c)), ROOM, 1);
    }

    // Large footprints first so that small objects on top of them stay visible.
    let mut order: Vec<usize> = (0..memory.objects.len()).collect();
    order.sort_by(|&a, &b| {
        memory.objects[b]
            .bbox
            .footprint_area()
            .total_cmp(&memory.objects[a].bbox.footprint_area())
    });
    for &i in &order {
        let o = &memory.objects[i];
        let colour = Rgb(o.colour);
        let poly = o.bbox.footprint().map(|c| t.world_to_pixel(c));
        let pts = points.and_then(|ps| ps.iter().find(|p| p.object_id == o.id));
        match (points, pts) {
            (Some(_), Some(op)) if !op.points.is_empty() => {
                let r = i64::from(options.point_radius_px);
                for p in &op.points {
                    let [px, py] = t.world_to_pixel([p[0], p[1]]);
                    fill_rect(
                        &mut img,
                        px as i64 - r,
                        py as i64 - r,
                        px as i64 + r + 1,
                        py as i64 + r + 1,
                        colour,
                    );
                }
            }
            (Some(_), _) => outline(&mut img, &poly, colour, s),
            (None, _) => {
                fill_convex(&mut img, &poly, colour);
                outline(&mut img, &poly, BLACK, 1);
            }
        }
    }
    // Index numbers where they fit inside the footprint, after all fills.
    if points.is_none() {
        for (i, o) in memory.objects.iter().enumerate() {
            let label = (i + 1).to_string();
            let tw = f64::from(text_width(&label, s));
            let th = f64::from(GLYPH_H * s);
            let fw = o.bbox.size[0].min(o.bbox.size[1]) * t.scale;
            if fw < tw.max(th) + 4.0 {
                continue;
            }
            let [cx, cy] = t.world_to_pixel(o.bbox.centre_xy());
            let ink = if luminance(o.colour) > 140.0 {
                BLACK
            } else {
                WHITE
            };
            draw_text(
                &mut img,
                (cx - tw / 2.0) as i64,
                (cy - th / 2.0) as i64,
                &label,
                s,
                ink,
            );
        }
    }

    if let Some((p, h)) = camera_pose_xy(memory) {
        draw_camera(&mut img, &t, p, h, s);
    }
    if options.legend && !memory.objects.is_empty() {
        draw_legend(&mut img, memory, lay.legend_x, s);
    }
    Ok(img)
}

fn luminance(c: [u8; 3]) -> f64 {
    0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2])
}

/// 1 m grid lines, the x = 0 and y = 0 axes darker, labels in metres along the bottom and
/// left edges (every line, or every n-th when lines are too close for their labels).
fn draw_grid(img: &mut RgbImage, t: &BevTransform, s: u32, (x0, y0, x1, y1): (i64, i64, i64, i64)) {
    let tl = t.pixel_to_world([x0 as f64, y0 as f64]);
    let br = t.pixel_to_world([x1 as f64, y1 as f64]);
    let label_gap = f64::from(text_width("-00", s) + 3 * s);
    let every = (label_gap / t.scale).ceil().max(1.0) as i64;
    for k in (tl[0].ceil() as i64)..=(br[0].floor() as i64) {
        let px = t.world_to_pixel([k as f64, 0.0])[0].round() as i64;
        vline(img, px, y0, y1, if k == 0 { AXIS } else { GRID });
        if k % every == 0 {
            let text = k.to_string();
            let w = i64::from(text_width(&text, s));
            draw_text(img, px - w / 2, y1 + i64::from(2 * s), &text, s, LABEL);
        }
    }
    let every_y = (f64::from((GLYPH_H + 3) * s) / t.scale).ceil().max(1.0) as i64;
    for k in (br[1].ceil() as i64)..=(tl[1].floor() as i64) {
        let py = t.world_to_pixel([0.0, k as f64])[1].round() as i64;
        hline(img, x0, x1, py, if k == 0 { AXIS } else { GRID });
        if k % every_y == 0 {
            let text = k.to_string();
            let w = i64::from(text_width(&text, s));
            draw_text(
                img,
                x0 - w - i64::from(2 * s),
                py - i64::from(GLYPH_H * s / 2),
                &text,
                s,
                LABEL,
            );
        }
    }
}

/// A filled circle at the camera and a triangle pointing along its heading.
fn draw_camera(img: &mut RgbImage, t: &BevTransform, p: P2, h: P2, s: u32) {
    let [cx, cy] = t.world_to_pixel(p);
    let r = f64::from(3 * s);
    let len = f64::from(16 * s);
    // Image y points down: flip the heading's y.
    let (dx, dy) = (h[0], -h[1]);
    let tip = [cx + dx * len, cy + dy * len];
    let base = [cx + dx * r, cy + dy * r];
    let half = f64::from(5 * s);
    let tri = [
        tip,
        [base[0] - dy * half, base[1] + dx * half],
        [base[0] + dy * half, base[1] - dx * half],
    ];
    fill_convex(img, &tri, BLACK);
    let ri = r.ceil() as i64;
    for yy in -ri..=ri {
        for xx in -ri..=ri {
            if ((xx * xx + yy * yy) as f64) <= r * r {
                put(img, cx as i64 + xx, cy as i64 + yy, BLACK);
            }
        }
    }
}

/// Legend panel: per object a colour swatch, its index and label.
fn draw_legend(img: &mut RgbImage, memory: &Memory, x: u32, s: u32) {
    let h = img.height();
    let x = i64::from(x);
    vline(img, x, 0, i64::from(h), AXIS);
    let line_h = i64::from((GLYPH_H + 4) * s);
    let sw = i64::from(GLYPH_H * s);
    let max_rows = ((i64::from(h) - i64::from(4 * s)) / line_h).max(1);
    let n = memory.objects.len() as i64;
    let shown = if n > max_rows { max_rows - 1 } else { n };
    for (i, o) in memory
        .objects
        .iter()
        .enumerate()
        .take(shown.max(0) as usize)
    {
        let y = i64::from(4 * s) + i as i64 * line_h;
        let sx = x + i64::from(4 * s);
        fill_rect(img, sx, y, sx + sw, y + sw, Rgb(o.colour));
        draw_text(
            img,
            sx + sw + i64::from(3 * s),
            y,
            &legend_entry(i, &o.label),
            s,
            BLACK,
        );
    }
    if n > shown {
        let y = i64::from(4 * s) + shown * line_h;
        draw_text(
            img,
            x + i64::from(4 * s),
            y,
            &format!("+{} more", n - shown),
            s,
            LABEL,
        );
    }
}

fn fill_rect(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    for y in y0.max(0)..y1.min(h) {
        for x in x0.max(0)..x1.min(w) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

fn vline(img: &mut RgbImage, x: i64, y0: i64, y1: i64, c: Rgb<u8>) {
    for y in y0..y1 {
        put(img, x, y, c);
    }
}

fn hline(img: &mut RgbImage, x0: i64, x1: i64, y: i64, c: Rgb<u8>) {
    for x in x0..x1 {
        put(img, x, y, c);
    }
}

/// Fill the pixels whose centres lie inside a convex polygon (either winding).
fn fill_convex(img: &mut RgbImage, poly: &[[f64; 2]], c: Rgb<u8>) {
    if poly.len() < 3 {
        return;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in poly {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let (xa, xb) = (lo[0].floor().max(0.0) as i64, hi[0].ceil().min(w) as i64);
    let (ya, yb) = (lo[1].floor().max(0.0) as i64, hi[1].ceil().min(h) as i64);
    let n = poly.len();
    for y in ya..yb {
        for x in xa..xb {
            let q = [x as f64 + 0.5, y as f64 + 0.5];
            let mut pos = false;
            let mut neg = false;
            for i in 0..n {
                let a = poly[i];
                let b = poly[(i + 1) % n];
                let cr = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
                pos |= cr > 0.0;
                neg |= cr < 0.0;
            }
            if !(pos && neg) {
                put(img, x, y, c);
            }
        }
    }
}

/// Closed polyline of `thickness` pixels.
fn outline(img: &mut RgbImage, poly: &[[f64; 2]], c: Rgb<u8>, thickness: u32) {
    for i in 0..poly.len() {
        line(img, poly[i], poly[(i + 1) % poly.len()], c, thickness);
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: Rgb<u8>, thickness: u32) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = (len.ceil() as i64).clamp(1, 100_000);
    let r = i64::from(thickness.max(1)) / 2;
    for k in 0..=steps {
        let f = k as f64 / steps as f64;
        let x = (a[0] + f * (b[0] - a[0])).floor() as i64;
        let y = (a[1] + f * (b[1] - a[1])).floor() as i64;
        for dy in -r..=r {
            for dx in -r..=r {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}
