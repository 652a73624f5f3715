//! The text block that accompanies the BEV image: strict box coordinates in metres, one
//! line per object, so that the VLM never has to read numbers off pixels (Figure 9).

use std::fmt::Write;

use sm_memory::Memory;

/// Hex form of a colour, as the legend and the text block name it.
pub fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// One line per object:
/// `1. chair #e6194b: centre (1.20, 3.40, 0.45), size 0.50 x 0.50 x 0.90, yaw 30°, x 0.85..1.55, y 3.05..3.75`,
/// numbered as in the legend, then the room and the camera when known.
pub fn text_block(memory: &Memory) -> String {
    let mut s = String::new();
    for (i, o) in memory.objects.iter().enumerate() {
        let b = &o.bbox;
        let (lo, hi) = b.aabb();
        let _ = writeln!(
            s,
            "{}. {} {}: centre ({:.2}, {:.2}, {:.2}), size {:.2} x {:.2} x {:.2}, yaw {:.0}°, x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2}",
            i + 1,
            o.label,
            hex(o.colour),
            b.centre[0],
            b.centre[1],
            b.centre[2],
            b.size[0],
            b.size[1],
            b.size[2],
            b.yaw.to_degrees(),
            lo[0],
            hi[0],
            lo[1],
            hi[1],
            lo[2],
            hi[2],
        );
    }
    if memory.objects.is_empty() {
        s.push_str("(no objects)\n");
    }
    if let Some(r) = &memory.room {
        let _ = write!(
            s,
            "room: x {:.2}..{:.2}, y {:.2}..{:.2}",
            r.min[0], r.max[0], r.min[1], r.max[1]
        );
        if let Some(a) = r.floor_area_m2 {
            let _ = write!(s, ", floor area {a:.1} m²");
        }
        s.push('\n');
    }
    match memory.up_source.as_deref() {
        Some("lowest_points") => {
            s.push_str("floor: not found; z = 0 is the lowest surface seen, heights are rough\n")
        }
        Some("camera_mean") => s.push_str("floor: not found; z = 0 is the camera's height\n"),
        _ => {}
    }
    if !memory.unplaced_frames.is_empty() {
        let frames: Vec<String> = memory.unplaced_frames.iter().map(u64::to_string).collect();
        let _ = writeln!(
            s,
            "not placed: {} key frame(s) of the video (frames {}); what only they show is missing",
            frames.len(),
            frames.join(", ")
        );
    }
    if let Some((p, h)) = crate::bev::camera_pose_xy(memory) {
        let _ = writeln!(
            s,
            "camera: at ({:.2}, {:.2}), heading {:.0}° (counter-clockwise from +x)",
            p[0],
            p[1],
            h[1].atan2(h[0]).to_degrees()
        );
    }
    s
}

/// The legend only (index, label, colour), for formats without box coordinates.
pub fn legend_block(memory: &Memory) -> String {
    let mut s = String::new();
    for (i, o) in memory.objects.iter().enumerate() {
        let _ = writeln!(s, "{}. {} {}", i + 1, o.label, hex(o.colour));
    }
    if memory.objects.is_empty() {
        s.push_str("(no objects)\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_memory_levelled_without_a_floor_says_so() {
        let mut m = Memory::new("pipeline");
        m.up_source = Some("floor_plane".into());
        assert!(!text_block(&m).contains("floor:"));
        m.up_source = Some("lowest_points".into());
        assert!(text_block(&m)
            .contains("floor: not found; z = 0 is the lowest surface seen, heights are rough\n"));
        m.up_source = None;
        assert!(!text_block(&m).contains("floor:"));
    }

    #[test]
    fn key_frames_left_out_of_the_memory_are_named() {
        let mut m = Memory::new("pipeline");
        assert!(!text_block(&m).contains("not placed"));
        m.unplaced_frames = vec![50, 54, 60];
        assert!(text_block(&m).contains(
            "not placed: 3 key frame(s) of the video (frames 50, 54, 60); what only they show is missing\n"
        ));
    }
}
