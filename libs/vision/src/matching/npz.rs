//! Just enough of `.npz` (a zip of `.npy` files) to read float32 ground truth: the zip
//! central directory, stored or deflated members, and the `.npy` v1-v3 header.

use std::path::Path;

use crate::error::{Result, VisionError};

/// A C-order float32 array.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Reads member `key` (e.g. `arr_0`, with or without `.npy`) of an `.npz` file.
pub fn read_npz_f32(path: &Path, key: &str) -> Result<NpyArray> {
    let fail = |message: String| VisionError::File {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let member =
        zip_member(&bytes, &format!("{}.npy", key.trim_end_matches(".npy"))).map_err(&fail)?;
    parse_npy(&member).map_err(fail)
}

fn u16_at(b: &[u8], at: usize) -> std::result::Result<usize, String> {
    b.get(at..at + 2)
        .map(|s| usize::from(u16::from_le_bytes([s[0], s[1]])))
        .ok_or_else(|| String::from("truncated zip"))
}

fn u32_at(b: &[u8], at: usize) -> std::result::Result<usize, String> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
        .ok_or_else(|| String::from("truncated zip"))
}

/// The uncompressed bytes of one zip member, found through the central directory.
fn zip_member(zip: &[u8], name: &str) -> std::result::Result<Vec<u8>, String> {
    const EOCD: [u8; 4] = [0x50, 0x4b, 0x05, 0x06];
    const CENTRAL: u32 = 0x0201_4b50;
    const LOCAL: u32 = 0x0403_4b50;
    let search_from = zip.len().saturating_sub(22 + 65_535);
    let eocd = (search_from..zip.len().saturating_sub(21))
        .rev()
        .find(|&i| zip[i..i + 4] == EOCD)
        .ok_or_else(|| String::from("not a zip file (no end of central directory)"))?;
    let entries = u16_at(zip, eocd + 10)?;
    let mut at = u32_at(zip, eocd + 16)?;
    let mut names = Vec::new();
    for _ in 0..entries {
        if u32_at(zip, at)? as u32 != CENTRAL {
            return Err(String::from("corrupt zip central directory"));
        }
        let method = u16_at(zip, at + 10)?;
        let compressed = u32_at(zip, at + 20)?;
        let size = u32_at(zip, at + 24)?;
        let (name_len, extra_len, comment_len) = (
            u16_at(zip, at + 28)?,
            u16_at(zip, at + 30)?,
            u16_at(zip, at + 32)?,
        );
        let local = u32_at(zip, at + 42)?;
        let member_name = zip
            .get(at + 46..at + 46 + name_len)
            .ok_or_else(|| String::from("truncated zip"))?;
        let member_name = String::from_utf8_lossy(member_name).to_string();
        at += 46 + name_len + extra_len + comment_len;
        if member_name != name {
            names.push(member_name);
            continue;
        }
        if compressed == 0xffff_ffff || size == 0xffff_ffff {
            return Err(String::from("zip64 members are not supported"));
        }
        if u32_at(zip, local)? as u32 != LOCAL {
            return Err(String::from("corrupt zip local header"));
        }
        let data_at = local + 30 + u16_at(zip, local + 26)? + u16_at(zip, local + 28)?;
        let data = zip
            .get(data_at..data_at + compressed)
            .ok_or_else(|| String::from("truncated zip member"))?;
        let out = match method {
            0 => data.to_vec(),
            8 => miniz_oxide::inflate::decompress_to_vec_with_limit(data, size)
                .map_err(|e| format!("corrupt deflate data in {name}: {e:?}"))?,
            other => return Err(format!("zip compression method {other} is not supported")),
        };
        if out.len() != size {
            return Err(format!(
                "{name}: {} bytes inflated, header says {size}",
                out.len()
            ));
        }
        return Ok(out);
    }
    Err(format!("no member {name} (members: {names:?})"))
}

fn parse_npy(bytes: &[u8]) -> std::result::Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(String::from("member is not a .npy array"));
    }
    let (header_len, header_at) = match bytes[6] {
        1 => (u16_at(bytes, 8)?, 10),
        2 | 3 => (u32_at(bytes, 8)?, 12),
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = bytes
        .get(header_at..header_at + header_len)
        .ok_or_else(|| String::from("truncated .npy header"))?;
    let header = String::from_utf8_lossy(header);
    if !header.contains("'descr': '<f4'") {
        return Err(format!(
            "only little-endian float32 arrays are supported, header: {header}"
        ));
    }
    if header.contains("'fortran_order': True") {
        return Err(String::from("Fortran-order arrays are not supported"));
    }
    let shape_text = header
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split('(').nth(1))
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| format!("no shape in .npy header: {header}"))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|e| format!("bad shape `{shape_text}`: {e}"))
        })
        .collect::<std::result::Result<_, _>>()?;
    let count: usize = shape.iter().product();
    let body = &bytes[header_at + header_len..];
    if body.len() != count * 4 {
        return Err(format!("{} data bytes for shape {shape:?}", body.len()));
    }
    let data = body
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(NpyArray { shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(shape: &str, values: &[f32]) -> Vec<u8> {
        let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        out
    }

    /// A one-member stored zip.
    fn stored_zip(name: &str, data: &[u8]) -> Vec<u8> {
        let mut z = Vec::new();
        let n = name.len() as u16;
        let size = data.len() as u32;
        z.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        z.extend_from_slice(&[20, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        z.extend_from_slice(&size.to_le_bytes());
        z.extend_from_slice(&size.to_le_bytes());
        z.extend_from_slice(&n.to_le_bytes());
        z.extend_from_slice(&0u16.to_le_bytes());
        z.extend_from_slice(name.as_bytes());
        z.extend_from_slice(data);
        let central = z.len() as u32;
        z.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        z.extend_from_slice(&[20, 0, 20, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        z.extend_from_slice(&size.to_le_bytes());
        z.extend_from_slice(&size.to_le_bytes());
        z.extend_from_slice(&n.to_le_bytes());
        z.extend_from_slice(&[0; 12]);
        z.extend_from_slice(&0u32.to_le_bytes());
        z.extend_from_slice(name.as_bytes());
        let central_len = z.len() as u32 - central;
        z.extend_from_slice(&[0x50, 0x4b, 0x05, 0x06, 0, 0, 0, 0, 1, 0, 1, 0]);
        z.extend_from_slice(&central_len.to_le_bytes());
        z.extend_from_slice(&central.to_le_bytes());
        z.extend_from_slice(&[0, 0]);
        z
    }

    #[test]
    fn stored_member_round_trips() {
        let zip = stored_zip(
            "arr_0.npy",
            &npy("(2, 3)", &[1.0, 2.0, 3.0, 4.0, 5.0, f32::INFINITY]),
        );
        let member = zip_member(&zip, "arr_0.npy").expect("member");
        let array = parse_npy(&member).expect("npy");
        assert_eq!(array.shape, vec![2, 3]);
        assert_eq!(array.data[4], 5.0);
        assert!(zip_member(&zip, "arr_1.npy").is_err());
        assert!(zip_member(&zip[..zip.len() - 30], "arr_0.npy").is_err());
    }
}
