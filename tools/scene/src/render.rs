//! The ground-truth renderer: a room of oriented boxes, textured and Lambert-shaded.
//!
//! [`Renderer`] turns a [`SceneModel`] into faces and textures once; [`Renderer::render`]
//! draws one view (RGB, exact z-depth, instance ids, visible-pixel counts);
//! [`render_scene`] plans a walk and writes a complete scene directory.

use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sm_memory::Memory;

use crate::error::Result;
use crate::format::{Camera, FramePose, FrameVisibility, SceneInfo, VisibilityFile, VisibleObject};
use crate::layout::SceneModel;
use crate::math::{dot, normalize, sub, Rigid, V3};
use crate::raster::{rasterise, Face, Raster, NO_FACE};
use crate::sensor::{simulate, SensorModel};
use crate::texture::{
    ceiling_texture, floor_texture, object_texture, wall_texture, Photos, Texture,
};
use crate::trajectory::plan_walk;
use crate::writer::SceneWriter;

/// Options of [`render_scene`].
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Number of frames (150–300 for evaluation scenes).
    pub frames: usize,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    /// Directory holding the photographs used as textures (`data/images` of the repository;
    /// the caller resolves it against the repository root).
    pub images_dir: PathBuf,
    /// Texture resolution factor (1.0 = full detail; tests use less to stay fast).
    pub texture_detail: f64,
    pub sensor: SensorModel,
    /// Scene name written to `gt/scene.json` and into question ids.
    pub name: String,
    /// Where the layout came from (e.g. `vsibench:arkitscenes_meta_info_val.json#41069025`).
    pub source: String,
    /// Write `questions.jsonl` (VSI-Bench questions from the rendered ground truth).
    pub questions: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            frames: 200,
            seed: 0,
            width: 640,
            height: 480,
            images_dir: PathBuf::from("data/images"),
            texture_detail: 1.0,
            sensor: SensorModel::default(),
            name: "scene".into(),
            source: "layout".into(),
            questions: true,
        }
    }
}

/// What [`render_scene`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RenderSummary {
    pub frames: usize,
    pub objects: usize,
    /// Per object id (ascending), the number of frames in which it is visible.
    pub frames_per_object: Vec<(u32, usize)>,
    /// Frames in which no object is visible.
    pub frames_without_objects: usize,
    pub questions: usize,
    pub walk_length_m: f64,
    pub fps: f64,
    /// Seconds spent rasterising, shading and simulating depth.
    pub render_s: f64,
    /// Seconds for everything including PNG encoding and questions.
    pub total_s: f64,
}

/// One rendered view.
#[derive(Debug, Clone)]
pub struct View {
    pub rgb: RgbImage,
    /// z-depth along the optical axis, metres (0 = nothing).
    pub depth: Vec<f32>,
    /// Instance id per pixel (0 = room).
    pub instances: Vec<u16>,
    /// Objects with at least one pixel, ascending id.
    pub visible: Vec<VisibleObject>,
}

/// Faces, textures and lights of one scene.
pub struct Renderer {
    pub camera: Camera,
    pub faces: Vec<Face>,
    textures: Vec<Texture>,
    light: V3,
    sun: V3,
    max_instance: u16,
}

impl Renderer {
    pub fn new(
        model: &SceneModel,
        photos: &Photos,
        camera: Camera,
        texture_detail: f64,
        seed: u64,
    ) -> Renderer {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7e47_0000_0000_0001);
        let detail = texture_detail.clamp(0.05, 2.0);
        let px = |n: f64| ((n * detail).round() as usize).max(8);
        let (x0, y0, _) = (model.room_min[0], model.room_min[1], 0.0);
        let (x1, y1, h) = (model.room_max[0], model.room_max[1], model.room_max[2]);
        let span = (x1 - x0).max(y1 - y0).max(h * 2.0) + 0.5;
        let mut textures = vec![
            floor_texture(&mut rng, px(1024.0), span.max(8.0)),
            ceiling_texture(&mut rng, px(256.0), 4.0),
        ];
        for _ in 0..4 {
            textures.push(wall_texture(&mut rng, photos, px(1024.0), span.max(8.0)));
        }
        let mut faces = vec![
            Face::quad(
                [[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]],
                0,
                0,
                [0.0, 0.0],
            ),
            Face::quad(
                [[x0, y0, h], [x0, y1, h], [x1, y1, h], [x1, y0, h]],
                0,
                1,
                [0.0, 0.0],
            ),
        ];
        // Walls counter-clockwise seen from above; (a, b) = bottom-left, bottom-right seen
        // from inside, so the normal up x (b - a) points into the room.
        let corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
        for k in 0..4 {
            let a = corners[k];
            let b = corners[(k + 1) % 4];
            faces.push(Face::quad(
                [
                    [a[0], a[1], h],
                    [b[0], b[1], h],
                    [b[0], b[1], 0.0],
                    [a[0], a[1], 0.0],
                ],
                0,
                2 + k,
                [0.0, 0.0],
            ));
        }
        let mut max_instance = 0;
        for o in &model.objects {
            let material = textures.len();
            textures.push(object_texture(&mut rng, photos, px(256.0)));
            let b = o.oriented_box();
            let f = b.footprint();
            let (zl, zh) = b.z_range();
            let inst = o.id.min(u16::MAX as u32) as u16;
            max_instance = max_instance.max(inst);
            let top = |p: [f64; 2]| [p[0], p[1], zh];
            let bot = |p: [f64; 2]| [p[0], p[1], zl];
            faces.push(Face::quad(
                [top(f[0]), top(f[1]), top(f[2]), top(f[3])],
                inst,
                material,
                [0.1, 0.2],
            ));
            faces.push(Face::quad(
                [bot(f[0]), bot(f[3]), bot(f[2]), bot(f[1])],
                inst,
                material,
                [0.5, 0.1],
            ));
            for i in 0..4 {
                let (p, q) = (f[i], f[(i + 1) % 4]);
                faces.push(Face::quad(
                    [bot(p), bot(q), top(q), top(p)],
                    inst,
                    material,
                    [0.37 * i as f64, 0.21 * i as f64],
                ));
            }
        }
        Renderer {
            camera,
            faces,
            textures,
            light: [(x0 + x1) / 2.0, (y0 + y1) / 2.0, h - 0.05],
            sun: normalize([0.45, 0.3, 0.84]),
            max_instance,
        }
    }

    /// A raster buffer of the camera's size.
    pub fn raster(&self) -> Raster {
        Raster::new(self.camera.width as usize, self.camera.height as usize)
    }

    /// Draws the view from `world_from_camera`; `raster` is scratch space.
    pub fn render(&self, world_from_camera: &Rigid, raster: &mut Raster) -> View {
        rasterise(&self.camera, world_from_camera, &self.faces, raster);
        let (w, h) = (raster.width, raster.height);
        let c = &self.camera;
        let r = world_from_camera.rot;
        let eye = world_from_camera.trans;
        // World ray direction for pixel (u, v): d0 + u*du + v*dv (z-component 1 in camera).
        let col = |k: usize| [r[0][k], r[1][k], r[2][k]];
        let (cx_w, cy_w, cz_w) = (col(0), col(1), col(2));
        let du = [cx_w[0] / c.fx, cx_w[1] / c.fx, cx_w[2] / c.fx];
        let dv = [cy_w[0] / c.fy, cy_w[1] / c.fy, cy_w[2] / c.fy];
        let d0 = [
            cz_w[0] - c.cx * du[0] - c.cy * dv[0],
            cz_w[1] - c.cx * du[1] - c.cy * dv[1],
            cz_w[2] - c.cx * du[2] - c.cy * dv[2],
        ];
        // Per-face constants.
        let face_consts: Vec<(f64, f64, f64)> = self
            .faces
            .iter()
            .map(|f| {
                let sun = 0.22 * dot(f.normal, self.sun).max(0.0) + 0.05 * f.normal[2].abs();
                (dot(f.origin, f.u_axis), dot(f.origin, f.v_axis), sun)
            })
            .collect();
        let mut rgb = vec![0u8; w * h * 3];
        let mut depth = vec![0.0f32; w * h];
        let mut instances = vec![0u16; w * h];
        let mut counts = vec![0u64; self.max_instance as usize + 1];
        for v in 0..h {
            let vf = v as f64;
            let row_d = [d0[0] + vf * dv[0], d0[1] + vf * dv[1], d0[2] + vf * dv[2]];
            for u in 0..w {
                let i = v * w + u;
                let fi = raster.face[i];
                if fi == NO_FACE {
                    continue;
                }
                let face = &self.faces[fi as usize];
                let z = 1.0 / raster.inv_z[i] as f64;
                let uf = u as f64;
                let dir = [
                    row_d[0] + uf * du[0],
                    row_d[1] + uf * du[1],
                    row_d[2] + uf * du[2],
                ];
                let p = [
                    eye[0] + z * dir[0],
                    eye[1] + z * dir[1],
                    eye[2] + z * dir[2],
                ];
                let (ou, ov, sun) = face_consts[fi as usize];
                let s = dot(p, face.u_axis) - ou;
                let t = dot(p, face.v_axis) - ov;
                let tex = self.textures[face.material].sample(s, t);
                let l = sub(self.light, p);
                let d2 = dot(l, l);
                let ndl = (dot(face.normal, l) / d2.sqrt()).max(0.0);
                let shade = (0.3 + sun + 0.6 * ndl / (1.0 + 0.06 * d2)) as f32;
                let o = i * 3;
                rgb[o] = (tex[0] * shade * 255.0).clamp(0.0, 255.0) as u8;
                rgb[o + 1] = (tex[1] * shade * 255.0).clamp(0.0, 255.0) as u8;
                rgb[o + 2] = (tex[2] * shade * 255.0).clamp(0.0, 255.0) as u8;
                depth[i] = z as f32;
                instances[i] = face.instance;
                counts[face.instance as usize] += 1;
            }
        }
        let visible = counts
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(_, n)| **n > 0)
            .map(|(id, n)| VisibleObject {
                id: id as u32,
                pixels: *n,
            })
            .collect();
        View {
            rgb: RgbImage::from_raw(w as u32, h as u32, rgb).unwrap_or_default(),
            depth,
            instances,
            visible,
        }
    }
}

/// Renders a camera walk through `layout` into the scene directory `out` (see
/// docs/SCENE_FORMAT.md): frames, sensor depth, exact depth, instance masks, poses,
/// objects, visibility, the ground-truth memory and (optionally) questions.
pub fn render_scene(layout: &Memory, opts: &RenderOptions, out: &Path) -> Result<RenderSummary> {
    let started = Instant::now();
    if opts.frames == 0 || opts.width < 8 || opts.height < 8 {
        return Err(crate::SceneError::Layout(format!(
            "render options: need frames > 0 and at least 8x8 pixels, got {} frames of {}x{}",
            opts.frames, opts.width, opts.height
        )));
    }
    let model = SceneModel::from_layout(layout)?;
    let photos = Photos::load(&opts.images_dir)?;
    let camera = Camera::default_for(opts.width, opts.height);
    let renderer = Renderer::new(&model, &photos, camera, opts.texture_detail, opts.seed);
    let walk = plan_walk(&model, &renderer.faces, &camera, opts.frames, opts.seed);
    let fps = (1.0 / walk.step_m.max(1e-3)).clamp(5.0, 30.0);
    let writer = SceneWriter::create(out, camera)?;
    let mut raster = renderer.raster();
    let mut poses = Vec::with_capacity(opts.frames);
    let mut vis = Vec::with_capacity(opts.frames);
    let mut render_s = 0.0;
    for (i, pose) in walk.world_from_camera.iter().enumerate() {
        let t0 = Instant::now();
        let view = renderer.render(pose, &mut raster);
        let sensor = simulate(
            &view.depth,
            camera.width as usize,
            camera.fx,
            &opts.sensor,
            opts.seed.wrapping_mul(1_000_003).wrapping_add(i as u64),
        );
        render_s += t0.elapsed().as_secs_f64();
        writer.write_frame(i, &view.rgb)?;
        writer.write_depth(i, &sensor)?;
        writer.write_gt_depth(i, &view.depth)?;
        writer.write_instances(i, &view.instances)?;
        poses.push(FramePose {
            index: i as u64,
            timestamp_s: i as f64 / fps,
            world_from_camera: pose.to_matrix(),
        });
        vis.push(FrameVisibility {
            index: i as u64,
            visible: view.visible,
        });
    }
    let visibility = VisibilityFile { frames: vis };
    writer.write_poses(&poses)?;
    writer.write_objects(&model.objects)?;
    writer.write_visibility(&visibility)?;
    writer.write_info(&SceneInfo {
        name: opts.name.clone(),
        source: opts.source.clone(),
        seed: opts.seed,
        frames: opts.frames as u64,
        fps,
        world_from_layout: model.world_from_layout.to_matrix(),
        room_min: model.room_min,
        room_max: model.room_max,
        floor_area_m2: model.floor_area_m2(),
    })?;
    let min_pixels = crate::gt_memory::appearance_min_pixels(camera.width, camera.height);
    let memory = crate::gt_memory::memory_from_parts(
        &model.objects,
        &visibility,
        model.room_min,
        model.room_max,
        model.floor_area_m2(),
        min_pixels,
    );
    writer.write_memory(&memory)?;
    let mut n_questions = 0;
    if opts.questions {
        let qs = crate::questions::generate_questions(&memory, &opts.name, opts.seed);
        n_questions = qs.len();
        writer.write_questions(&qs)?;
    }
    let mut frames_per_object: Vec<(u32, usize)> =
        model.objects.iter().map(|o| (o.id, 0)).collect();
    let mut frames_without_objects = 0;
    for f in &visibility.frames {
        if f.visible.is_empty() {
            frames_without_objects += 1;
        }
        for v in &f.visible {
            if let Some(e) = frames_per_object.iter_mut().find(|e| e.0 == v.id) {
                e.1 += 1;
            }
        }
    }
    Ok(RenderSummary {
        frames: walk.world_from_camera.len(),
        objects: model.objects.len(),
        frames_per_object,
        frames_without_objects,
        questions: n_questions,
        walk_length_m: walk.length_m,
        fps,
        render_s,
        total_s: started.elapsed().as_secs_f64(),
    })
}
