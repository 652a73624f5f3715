//! Distinct object colours, so that every object of a memory has its own identifier colour
//! in the BEV image (the paper's "unique color identifier").

/// `n` pairwise-distinct saturated colours, far from white, black and grey (the BEV's
/// background and grid colours). Deterministic: colour `i` depends only on `i`.
pub fn palette(n: usize) -> Vec<[u8; 3]> {
    let mut out: Vec<[u8; 3]> = Vec::with_capacity(n);
    let mut k = 0usize;
    while out.len() < n {
        let c = colour_at(k);
        k += 1;
        if !out.contains(&c) {
            out.push(c);
        }
    }
    out
}

/// Golden-angle hue steps with three saturation/value bands.
fn colour_at(i: usize) -> [u8; 3] {
    let hue = (i as f64 * 137.507_764) % 360.0;
    let band = (i / 7) % 3;
    let (s, v) = [(0.90, 0.95), (0.75, 0.70), (1.0, 0.55)][band];
    hsv_to_rgb(hue, s, v)
}

/// HSV (hue in degrees, s and v in 0..=1) to 8-bit RGB.
pub fn hsv_to_rgb(hue: f64, s: f64, v: f64) -> [u8; 3] {
    let c = v * s;
    let h = (hue.rem_euclid(360.0)) / 60.0;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to8 = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [to8(r), to8(g), to8(b)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distinct_and_not_grey() {
        let p = palette(200);
        for (i, a) in p.iter().enumerate() {
            for b in &p[i + 1..] {
                assert_ne!(a, b);
            }
            let max = *a.iter().max().unwrap_or(&0) as i32;
            let min = *a.iter().min().unwrap_or(&0) as i32;
            assert!(max - min >= 60, "colour {a:?} too grey");
        }
        assert_eq!(palette(5), palette(9)[..5].to_vec());
    }
}
