//! sha256 of model files, so a truncated, corrupted or swapped file is caught before ONNX
//! Runtime sees it.

use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::error::{OnnxError, Result};

/// Lower-case hex sha256 of a file's bytes.
pub fn sha256_file(path: &Path) -> Result<String> {
    let mut file = std::fs::File::open(path).map_err(|source| read_error(path, source))?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file
            .read(&mut buffer)
            .map_err(|source| read_error(path, source))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(sha256_hex(&hasher.finalize()))
}

/// Lower-case hex sha256 of bytes in memory.
pub fn sha256_bytes(bytes: &[u8]) -> String {
    sha256_hex(&Sha256::digest(bytes))
}

fn sha256_hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

fn read_error(path: &Path, source: std::io::Error) -> OnnxError {
    if source.kind() == std::io::ErrorKind::NotFound {
        OnnxError::ModelMissing {
            path: path.to_path_buf(),
        }
    } else {
        OnnxError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
}
