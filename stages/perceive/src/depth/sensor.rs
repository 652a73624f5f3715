//! `depth.sensor`: depth frames as an RGB-D camera gives them (16-bit units), converted to
//! metres. 0 stays 0 (no reading).

use super::{DepthMap, OutputKind};
use crate::error::{input, Result};

pub const SENSOR_KIND: &str = "depth.sensor";

/// `metres = value / units_per_metre` (TUM and most Kinect-style datasets: 5000; RealSense
/// and ScanNet: 1000).
pub fn depth_from_u16(
    values: &[u16],
    width: u32,
    height: u32,
    units_per_metre: f32,
) -> Result<DepthMap> {
    if values.len() != width as usize * height as usize {
        return Err(input(format!(
            "depth has {} values, {width}x{height} needs {}",
            values.len(),
            width as usize * height as usize
        )));
    }
    if !(units_per_metre.is_finite() && units_per_metre > 0.0) {
        return Err(input(format!(
            "depth scale must be positive, got {units_per_metre}"
        )));
    }
    let values = values
        .iter()
        .map(|&v| {
            if v == 0 {
                0.0
            } else {
                f32::from(v) / units_per_metre
            }
        })
        .collect();
    Ok(DepthMap {
        width,
        height,
        values,
        kind: OutputKind::Metric,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_units_and_keeps_zero_invalid() {
        let d = depth_from_u16(&[0, 5000, 12500, 1], 2, 2, 5000.0).expect("ok");
        assert_eq!(d.values, vec![0.0, 1.0, 2.5, 0.0002]);
        assert!(depth_from_u16(&[1, 2, 3], 2, 2, 5000.0).is_err());
        assert!(depth_from_u16(&[1; 4], 2, 2, 0.0).is_err());
    }
}
