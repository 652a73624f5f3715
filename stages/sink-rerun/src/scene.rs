//! `SceneSink`: the message-level API a stage binary drives, one call per received message.
//!
//! It keeps the little state needed to put the pieces together: intrinsics for the
//! frustums, the latest poses for camera centres and for moving per-frame points into the
//! root frame, the tree until poses exist, and every detection cloud until a memory says
//! which fused object (and colour) it belongs to. Revisions (new poses, a new memory) are
//! re-logged; entities a revision no longer contains are cleared, not left stale.

use std::collections::{BTreeMap, BTreeSet};

use sm_memory::Memory;
use sm_messages::{
    Answer, CameraIntrinsics, Depth, Detections, Frame, Mat4, MemoryImage, ObjectPoints, Poses,
    Query, Tree,
};

use crate::assign::{assign_clouds, Cloud};
use crate::error::SinkError;
use crate::geometry::{transform_point, translation, xyz_from_le_bytes};
use crate::items::UNASSIGNED_COLOUR;
use crate::logger::{LogStats, LoggerOptions, RerunLogger};
use crate::mode::SinkMode;
use crate::paths;

/// Per-frame detection points still in camera coordinates (no pose yet).
#[derive(Debug, Clone)]
struct CameraCloud {
    detection: u32,
    label: String,
    points_in_camera: Vec<[f32; 3]>,
}

/// Points of one entity: colour, observing frame, points in the root frame.
type GroupedCloud = ([u8; 3], u64, Vec<[f32; 3]>);

/// Stateful sink over a [`RerunLogger`]; see the module docs.
pub struct SceneSink {
    logger: RerunLogger,
    intrinsics: Option<CameraIntrinsics>,
    latest_frame: u64,
    poses: Option<Poses>,
    tree: Option<Tree>,
    memory: Option<Memory>,
    /// Clouds by observing frame, camera coordinates.
    clouds: BTreeMap<u64, Vec<CameraCloud>>,
    logged_cameras: BTreeSet<u64>,
    logged_clouds: BTreeSet<String>,
    /// Cloud entities that a revision cleared at some time.
    cleared: BTreeSet<String>,
    /// Fused objects' points (root frame) by object id: label and points.
    fused: BTreeMap<u32, (String, Vec<[f32; 3]>)>,
}

impl SceneSink {
    /// Opens the recording (see [`RerunLogger::open`]).
    pub fn open(mode: SinkMode, options: LoggerOptions) -> Result<Self, SinkError> {
        Ok(Self::new(RerunLogger::open(mode, options)?))
    }

    /// Wraps an open logger and logs what every recording starts with (the z-up world and
    /// the provisional root transform).
    pub fn new(mut logger: RerunLogger) -> Self {
        crate::items::log_static_setup(&mut logger);
        Self {
            logger,
            intrinsics: None,
            latest_frame: 0,
            poses: None,
            tree: None,
            memory: None,
            clouds: BTreeMap::new(),
            logged_cameras: BTreeSet::new(),
            logged_clouds: BTreeSet::new(),
            cleared: BTreeSet::new(),
            fused: BTreeMap::new(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> &LogStats {
        self.logger.stats()
    }

    /// The wrapped logger, for direct calls.
    pub fn logger(&mut self) -> &mut RerunLogger {
        &mut self.logger
    }

    /// Highest frame index seen so far; results that concern the whole run (tree, memory,
    /// answer) are logged at this time.
    pub fn latest_frame(&self) -> u64 {
        self.latest_frame
    }

    fn saw_frame(&mut self, index: u64) {
        self.latest_frame = self.latest_frame.max(index);
    }

    /// `Frame` message (header + pixels).
    pub fn on_frame(&mut self, frame: &Frame, pixels: &[u8]) -> Result<(), SinkError> {
        self.saw_frame(frame.index);
        self.logger.log_frame(frame, pixels)
    }

    /// `Depth` message (header + f32 pixels as bytes).
    pub fn on_depth(&mut self, depth: &Depth, pixels: &[u8]) -> Result<(), SinkError> {
        self.saw_frame(depth.index);
        self.logger.log_depth(depth, pixels)
    }

    /// `Detections` message.
    pub fn on_detections(&mut self, detections: &Detections) -> Result<(), SinkError> {
        self.saw_frame(detections.index);
        self.logger.log_detections(detections)
    }

    /// `Camera` message: intrinsics for every frustum (cameras already logged are redrawn).
    pub fn on_camera(&mut self, intrinsics: &CameraIntrinsics) -> Result<(), SinkError> {
        let changed = self.intrinsics.as_ref() != Some(intrinsics);
        self.intrinsics = Some(*intrinsics);
        if changed && self.poses.is_some() {
            self.log_cameras()?;
        }
        Ok(())
    }

    /// `ObjectPoints` message (header + xyz f32 bytes, camera coordinates). Kept until the
    /// poses and the memory arrive; logged at once when both are already there.
    pub fn on_object_points(&mut self, points: &ObjectPoints, xyz: &[u8]) -> Result<(), SinkError> {
        self.saw_frame(points.index);
        let Some(all) = xyz_from_le_bytes(xyz) else {
            return Err(self.logger.fail(SinkError::BadPayload {
                entity: format!("object points of frame {}", points.index),
                reason: format!(
                    "{} bytes is not a whole number of xyz f32 triples",
                    xyz.len()
                ),
            }));
        };
        let mut clouds = Vec::with_capacity(points.objects.len());
        for entry in &points.objects {
            let start = usize::try_from(entry.offset).unwrap_or(usize::MAX);
            let end = start.saturating_add(usize::try_from(entry.count).unwrap_or(usize::MAX));
            match all.get(start..end) {
                Some(slice) => clouds.push(CameraCloud {
                    detection: entry.detection,
                    label: entry.label.clone(),
                    points_in_camera: slice.to_vec(),
                }),
                None => {
                    let _ = self.logger.fail(SinkError::BadPayload {
                        entity: paths::unassigned(points.index, entry.detection),
                        reason: format!("points {start}..{end} outside the {} sent", all.len()),
                    });
                }
            }
        }
        // A frame's points replace any earlier message for the same frame (re-perception).
        self.clouds.insert(points.index, clouds);
        if self.poses.is_some() && self.memory.is_some() {
            self.log_clouds()?;
        }
        Ok(())
    }

    /// Fused objects' `ObjectPoints` (the refinement's `objects` output): points already in
    /// the root frame, one entry per memory object with `detection` = the object id. Logged
    /// at `world/root/objects/<id>_<label>/fused` in the memory colour once a memory is
    /// known (grey at [`Self::finish`] otherwise). A new message replaces the previous one.
    pub fn on_fused_objects(&mut self, points: &ObjectPoints, xyz: &[u8]) -> Result<(), SinkError> {
        let Some(all) = xyz_from_le_bytes(xyz) else {
            return Err(self.logger.fail(SinkError::BadPayload {
                entity: "fused object points".into(),
                reason: format!(
                    "{} bytes is not a whole number of xyz f32 triples",
                    xyz.len()
                ),
            }));
        };
        let mut fused = BTreeMap::new();
        let mut first_error = None;
        for entry in &points.objects {
            let start = usize::try_from(entry.offset).unwrap_or(usize::MAX);
            let end = start.saturating_add(usize::try_from(entry.count).unwrap_or(usize::MAX));
            match all.get(start..end) {
                Some(slice) => {
                    fused.insert(entry.detection, (entry.label.clone(), slice.to_vec()));
                }
                None => {
                    let err = self.logger.fail(SinkError::BadPayload {
                        entity: paths::object_fused(entry.detection, &entry.label),
                        reason: format!("points {start}..{end} outside the {} sent", all.len()),
                    });
                    first_error.get_or_insert(err);
                }
            }
        }
        let stale: Vec<String> = self
            .fused
            .iter()
            .filter(|(id, _)| !fused.contains_key(id))
            .map(|(id, (label, _))| paths::object_fused(*id, label))
            .collect();
        for entity in stale {
            let _ = self.logger.clear(&entity, self.latest_frame);
        }
        self.fused = fused;
        if self.memory.is_some() {
            self.log_fused()?;
        }
        first_error.map_or(Ok(()), Err)
    }

    /// `Poses` message: cameras (and chain, and the tree if it came first).
    pub fn on_poses(&mut self, poses: &Poses) -> Result<(), SinkError> {
        self.poses = Some(poses.clone());
        self.log_cameras()?;
        let centres = self.centres();
        self.logger.log_chain(&centres, self.latest_frame)?;
        if let Some(tree) = self.tree.clone() {
            self.logger.log_tree(&tree, &centres, self.latest_frame)?;
        }
        if self.memory.is_some() {
            self.log_clouds()?;
        }
        Ok(())
    }

    /// `Tree` message: drawn once poses are known.
    pub fn on_tree(&mut self, tree: &Tree) -> Result<(), SinkError> {
        self.tree = Some(tree.clone());
        if self.poses.is_some() {
            let centres = self.centres();
            self.logger.log_tree(tree, &centres, self.latest_frame)?;
        }
        Ok(())
    }

    /// `Memory` message: levelling, fused boxes, and the clouds in their objects' colours.
    pub fn on_memory(&mut self, memory: &Memory) -> Result<(), SinkError> {
        self.memory = Some(memory.clone());
        self.logger.log_memory_boxes(memory, self.latest_frame)?;
        if !self.fused.is_empty() {
            self.log_fused()?;
        }
        if self.poses.is_some() {
            self.log_clouds()?;
        }
        Ok(())
    }

    /// `MemoryImage` message (header + RGB8 pixels).
    pub fn on_memory_image(&mut self, image: &MemoryImage, pixels: &[u8]) -> Result<(), SinkError> {
        self.logger
            .log_memory_image(image, pixels, self.latest_frame)
    }

    /// `Query` message.
    pub fn on_query(&mut self, query: &Query) -> Result<(), SinkError> {
        self.logger.log_question(query, self.latest_frame)
    }

    /// `Answer` message.
    pub fn on_answer(&mut self, answer: &Answer) -> Result<(), SinkError> {
        self.logger.log_answer(answer, self.latest_frame)
    }

    /// Logs what is still pending and closes the recording. Clouds whose frame never got a
    /// pose are counted as skipped; without any memory, placed clouds are logged grey
    /// under `world/root/unassigned` (and counted as unassigned).
    pub fn finish(mut self) -> Result<LogStats, SinkError> {
        let missing: Vec<u64> = self
            .clouds
            .keys()
            .copied()
            .filter(|f| self.pose_of(*f).is_none())
            .collect();
        for frame in missing {
            let n = self.clouds.get(&frame).map_or(0, Vec::len);
            self.logger.skip(format!(
                "{n} detection clouds of frame {frame}: frame has no pose"
            ));
        }
        if self.memory.is_none() && !self.fused.is_empty() {
            let _ = self.log_fused();
        }
        if self.memory.is_none() && self.poses.is_some() {
            for cloud in self.root_clouds() {
                let entity = paths::unassigned(cloud.frame, cloud.detection);
                self.logger.count_unassigned();
                let _ = self.logger.log_cloud(
                    &entity,
                    &cloud.points_in_root,
                    UNASSIGNED_COLOUR,
                    cloud.frame,
                );
            }
        }
        self.logger.finish()
    }

    /// (Re-)logs the fused objects' points, each in its memory object's colour (grey when
    /// the memory has no object with that id, or no memory came).
    fn log_fused(&mut self) -> Result<(), SinkError> {
        let colours: BTreeMap<u32, [u8; 3]> = self
            .memory
            .iter()
            .flat_map(|m| m.objects.iter())
            .map(|o| (o.id, o.colour))
            .collect();
        let fused = std::mem::take(&mut self.fused);
        let mut first_error = None;
        for (id, (label, points)) in &fused {
            let rgb = colours.get(id).copied().unwrap_or(UNASSIGNED_COLOUR);
            let entity = paths::object_fused(*id, label);
            if let Err(e) = self
                .logger
                .log_cloud(&entity, points, rgb, self.latest_frame)
            {
                first_error.get_or_insert(e);
            }
        }
        self.fused = fused;
        first_error.map_or(Ok(()), Err)
    }

    fn pose_of(&self, frame: u64) -> Option<Mat4> {
        self.poses
            .as_ref()
            .and_then(|p| p.poses.iter().find(|(f, _)| *f == frame).map(|(_, m)| *m))
    }

    /// Camera centres (`root_from_camera` translations) by frame, in frame order.
    fn centres(&self) -> BTreeMap<u64, [f64; 3]> {
        self.poses
            .iter()
            .flat_map(|p| p.poses.iter())
            .map(|(f, m)| (*f, translation(m)))
            .collect()
    }

    fn log_cameras(&mut self) -> Result<(), SinkError> {
        let Some(poses) = self.poses.clone() else {
            return Ok(());
        };
        let mut first_error = None;
        let mut now = BTreeSet::new();
        for (frame, root_from_camera) in &poses.poses {
            now.insert(*frame);
            let result = self.logger.log_camera(
                *frame,
                root_from_camera,
                self.intrinsics.as_ref(),
                *frame == poses.root,
            );
            if let Err(e) = result {
                first_error.get_or_insert(e);
            }
        }
        for stale in self
            .logged_cameras
            .difference(&now)
            .copied()
            .collect::<Vec<_>>()
        {
            let _ = self.logger.clear(&paths::camera(stale), self.latest_frame);
        }
        self.logged_cameras = now;
        first_error.map_or(Ok(()), Err)
    }

    /// Clouds of posed frames, moved into the root frame.
    fn root_clouds(&self) -> Vec<Cloud> {
        let mut out = Vec::new();
        for (frame, clouds) in &self.clouds {
            let Some(root_from_camera) = self.pose_of(*frame) else {
                continue;
            };
            for c in clouds {
                let points_in_root = c
                    .points_in_camera
                    .iter()
                    .map(|p| {
                        let q = transform_point(
                            &root_from_camera,
                            [p[0] as f64, p[1] as f64, p[2] as f64],
                        );
                        [q[0] as f32, q[1] as f32, q[2] as f32]
                    })
                    .collect();
                out.push(Cloud {
                    frame: *frame,
                    detection: c.detection,
                    label: c.label.clone(),
                    points_in_root,
                });
            }
        }
        out
    }

    /// (Re-)logs every placed cloud under its memory object, or grey when none matches.
    /// Detections of one frame that fall into the same object are merged into one entity.
    fn log_clouds(&mut self) -> Result<(), SinkError> {
        let Some(memory) = self.memory.clone() else {
            return Ok(());
        };
        let clouds = self.root_clouds();
        let owners = assign_clouds(&clouds, &memory);
        let by_id: BTreeMap<u32, &sm_memory::MemoryObject> =
            memory.objects.iter().map(|o| (o.id, o)).collect();
        let mut grouped: BTreeMap<String, GroupedCloud> = BTreeMap::new();
        let mut unassigned = 0;
        for (cloud, owner) in clouds.into_iter().zip(owners) {
            let (entity, rgb) = match owner.and_then(|id| by_id.get(&id)) {
                Some(object) => (
                    paths::object_points(object.id, &object.label, cloud.frame),
                    object.colour,
                ),
                None => {
                    unassigned += 1;
                    (
                        paths::unassigned(cloud.frame, cloud.detection),
                        UNASSIGNED_COLOUR,
                    )
                }
            };
            grouped
                .entry(entity)
                .or_insert_with(|| (rgb, cloud.frame, Vec::new()))
                .2
                .extend(cloud.points_in_root);
        }
        let mut first_error = None;
        for (entity, (rgb, frame, points)) in &grouped {
            // An entity cleared by an earlier pass must be re-logged after that clear.
            let at = if self.cleared.contains(entity) {
                (*frame).max(self.latest_frame)
            } else {
                *frame
            };
            if let Err(e) = self.logger.log_cloud(entity, points, *rgb, at) {
                first_error.get_or_insert(e);
            }
        }
        let now: BTreeSet<String> = grouped.into_keys().collect();
        for stale in self
            .logged_clouds
            .difference(&now)
            .cloned()
            .collect::<Vec<_>>()
        {
            let _ = self.logger.clear(&stale, self.latest_frame);
            self.cleared.insert(stale);
        }
        self.logged_clouds = now;
        // Only the latest assignment pass describes the recording's final state.
        self.logger.set_unassigned(unassigned);
        first_error.map_or(Ok(()), Err)
    }
}
