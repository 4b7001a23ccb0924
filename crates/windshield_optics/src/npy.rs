//! NumPy `.npy` files (format versions 1–3), the exchange format of the
//! command line: 2-D masks and PSFs, H×W×3 RGB PSFs.
//!
//! Format: <https://numpy.org/doc/stable/reference/generated/numpy.lib.format.html>.
//! Hand-written (≈150 lines) rather than a crate so that every way a file
//! can be wrong becomes an error naming the file and the field; only
//! little-endian `<f4 <f8 <c8 <c16`, C order, are read.

use crate::error::OpticsError;
use rustfft::num_complex::Complex;
use std::io::Write;

/// The samples of an array, by dtype.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// `<f4`
    F32(Vec<f32>),
    /// `<f8`
    F64(Vec<f64>),
    /// `<c8`
    C64(Vec<Complex<f32>>),
    /// `<c16`
    C128(Vec<Complex<f64>>),
}

/// An array read from a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Dimensions, C order.
    pub shape: Vec<usize>,
    /// The samples.
    pub data: NpyData,
}

const MAGIC: &[u8] = b"\x93NUMPY";

fn err(path: &str, reason: impl Into<String>) -> OpticsError {
    OpticsError::File { path: path.to_string(), reason: reason.into() }
}

/// Parses `.npy` bytes; `path` only names the file in errors.
pub fn parse(bytes: &[u8], path: &str) -> Result<NpyArray, OpticsError> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(err(path, "not a .npy file (bad magic)"));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(err(path, format!("unsupported .npy format version {v} (1, 2 or 3 are read)"))),
    };
    let header = bytes
        .get(start..start + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| err(path, "truncated or non-UTF-8 .npy header"))?;
    let descr = dict_value(header, "descr").ok_or_else(|| err(path, "header has no 'descr'"))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    let fortran = dict_value(header, "fortran_order").ok_or_else(|| err(path, "header has no 'fortran_order'"))?;
    if fortran != "False" {
        return Err(err(path, "fortran_order arrays are not supported: save with C order (np.ascontiguousarray)"));
    }
    let shape_text = dict_value(header, "shape").ok_or_else(|| err(path, "header has no 'shape'"))?;
    let shape = parse_shape(shape_text).ok_or_else(|| err(path, format!("bad shape {shape_text}")))?;
    let count = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(|| err(path, "shape overflows"))?;
    let body = &bytes[start + header_len..];
    let item = match descr {
        "<f4" => 4,
        "<f8" | "<c8" => 8,
        "<c16" => 16,
        other => {
            return Err(err(
                path,
                format!(
                    "dtype {other} is not supported: use float32, float64, complex64 or complex128 (little-endian)"
                ),
            ));
        }
    };
    if body.len() != count * item {
        return Err(err(
            path,
            format!("data has {} bytes, shape {shape:?} of {descr} needs {}", body.len(), count * item),
        ));
    }
    let f4 = |c: &[u8]| f32::from_le_bytes(c.try_into().expect("4 bytes"));
    let f8 = |c: &[u8]| f64::from_le_bytes(c.try_into().expect("8 bytes"));
    let data = match descr {
        "<f4" => NpyData::F32(body.chunks_exact(4).map(f4).collect()),
        "<f8" => NpyData::F64(body.chunks_exact(8).map(f8).collect()),
        "<c8" => NpyData::C64(body.chunks_exact(8).map(|c| Complex::new(f4(&c[..4]), f4(&c[4..]))).collect()),
        _ => NpyData::C128(body.chunks_exact(16).map(|c| Complex::new(f8(&c[..8]), f8(&c[8..]))).collect()),
    };
    Ok(NpyArray { shape, data })
}

/// The text of `key`'s value in a Python dict literal (scalar or tuple).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'")).or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = header[at + key.len() + 2..].trim_start().strip_prefix(':')?.trim_start();
    let end = if rest.starts_with('(') { rest.find(')')? + 1 } else { rest.find([',', '}'])? };
    Some(rest[..end].trim())
}

fn parse_shape(text: &str) -> Option<Vec<usize>> {
    let inner = text.strip_prefix('(')?.strip_suffix(')')?;
    inner.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.parse().ok()).collect()
}

/// Element types `.npy` files are written in.
pub trait NpyElement: Copy {
    /// The dtype string.
    const DESCR: &'static str;
    /// Appends the little-endian bytes.
    fn put(self, out: &mut Vec<u8>);
}

impl NpyElement for f32 {
    const DESCR: &'static str = "<f4";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl NpyElement for f64 {
    const DESCR: &'static str = "<f8";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl NpyElement for Complex<f32> {
    const DESCR: &'static str = "<c8";
    fn put(self, out: &mut Vec<u8>) {
        self.re.put(out);
        self.im.put(out);
    }
}

impl NpyElement for Complex<f64> {
    const DESCR: &'static str = "<c16";
    fn put(self, out: &mut Vec<u8>) {
        self.re.put(out);
        self.im.put(out);
    }
}

/// Serialises an array of `shape` (C order) as `.npy` version 1.0 bytes.
pub fn to_bytes<E: NpyElement>(shape: &[usize], data: &[E]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {shape_text}, }}", E::DESCR);
    // Pad with spaces so the data starts on a 64-byte boundary, ending in '\n'.
    let total = MAGIC.len() + 4 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(MAGIC.len() + 4 + header.len() + data.len() * 16);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for &v in data {
        v.put(&mut out);
    }
    out
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, then a
/// rename, so a failure never leaves a half-written output behind.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), OpticsError> {
    let shown = path.display().to_string();
    let file_name = path.file_name().ok_or_else(|| err(&shown, "output path has no file name"))?;
    let tmp = path.with_file_name(format!(".{}.tmp-{}", file_name.to_string_lossy(), std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_all()))
        .and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(&shown, format!("cannot write: {e}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_all_dtypes() {
        let a = [1.5f32, -2.0, 3.25, 0.0, 1e-30, 7.0];
        let back = parse(&to_bytes(&[2, 3], &a), "t").unwrap();
        assert_eq!(back, NpyArray { shape: vec![2, 3], data: NpyData::F32(a.to_vec()) });
        let c = [Complex::new(1.0f64, -1.0), Complex::new(0.5, 0.25)];
        let back = parse(&to_bytes(&[1, 2], &c), "t").unwrap();
        assert_eq!(back.data, NpyData::C128(c.to_vec()));
        let bytes = to_bytes(&[4], &[0.0f64; 4]);
        assert_eq!((bytes.len() - 32) % 64, 0, "data must start 64-aligned");
    }

    #[test]
    fn parses_numpy_written_header() {
        // The header numpy 1.26 writes for np.zeros((2, 2), np.complex64).
        let mut bytes = b"\x93NUMPY\x01\x00v\x00".to_vec();
        let mut h = "{'descr': '<c8', 'fortran_order': False, 'shape': (2, 2), }".to_string();
        h.push_str(&" ".repeat(118 - h.len() - 1));
        h.push('\n');
        bytes.extend_from_slice(h.as_bytes());
        bytes.extend_from_slice(&[0u8; 32]);
        let a = parse(&bytes, "t").unwrap();
        assert_eq!(a.shape, vec![2, 2]);
        assert!(matches!(a.data, NpyData::C64(ref v) if v.len() == 4));
    }

    #[test]
    fn bad_files_are_named_errors() {
        assert!(parse(b"hello world", "m.npy").unwrap_err().to_string().starts_with("m.npy: not a .npy"));
        let mut b = to_bytes(&[2, 2], &[1.0f32; 4]);
        b.pop();
        assert!(parse(&b, "m.npy").unwrap_err().to_string().contains("needs 16"));
        let mut b = to_bytes(&[2, 2], &[1.0f32; 4]);
        let at = b.windows(3).position(|w| w == b"<f4").unwrap();
        b[at + 1] = b'i';
        assert!(parse(&b, "m.npy").unwrap_err().to_string().contains("dtype <i4"));
    }
}
