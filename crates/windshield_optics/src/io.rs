//! Reading user files: masks (`.npy`, `.png`) and spectrum tables (CSV).
//! Shared by the command line and the fuzz target (`fuzz/`), so whatever a
//! user can feed the product is fuzzed.

use crate::error::OpticsError;
use crate::npy::{self, NpyData};
use crate::spectral::SourceSpectrum;
use rustfft::num_complex::Complex;

fn err(name: &str, reason: impl Into<String>) -> OpticsError {
    OpticsError::File { path: name.to_string(), reason: reason.into() }
}

/// A square mask from the bytes of a `.npy` (2-D float32/float64 or
/// complex64/complex128) or `.png` (8/16-bit grey, value/max) file:
/// `(N, samples)`, not yet range-checked (see `Field::try_transmittance`).
/// `extension` is `"npy"` or `"png"`; `name` names the file in errors.
pub fn read_mask(bytes: &[u8], extension: &str, name: &str) -> Result<(usize, Vec<Complex<f64>>), OpticsError> {
    let (shape, data): (Vec<usize>, Vec<Complex<f64>>) = match extension {
        "npy" => {
            let a = npy::parse(bytes, name)?;
            let data = match a.data {
                NpyData::F32(v) => v.into_iter().map(|x| Complex::new(x as f64, 0.0)).collect(),
                NpyData::F64(v) => v.into_iter().map(|x| Complex::new(x, 0.0)).collect(),
                NpyData::C64(v) => v.into_iter().map(|z| Complex::new(z.re as f64, z.im as f64)).collect(),
                NpyData::C128(v) => v,
            };
            (a.shape, data)
        }
        "png" => {
            let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
            // A hostile header must not make us allocate gigabytes.
            let mut limits = image::Limits::default();
            limits.max_image_width = Some(16384);
            limits.max_image_height = Some(16384);
            limits.max_alloc = Some(1 << 30);
            reader.limits(limits);
            let img = reader.decode().map_err(|e| err(name, format!("not a readable PNG: {e}")))?;
            let (w, h) = (img.width() as usize, img.height() as usize);
            let data = match img {
                image::DynamicImage::ImageLuma8(b) => {
                    b.pixels().map(|p| Complex::new(p.0[0] as f64 / 255.0, 0.0)).collect()
                }
                image::DynamicImage::ImageLuma16(b) => {
                    b.pixels().map(|p| Complex::new(p.0[0] as f64 / 65535.0, 0.0)).collect()
                }
                _ => return Err(err(name, "PNG must be 8- or 16-bit greyscale")),
            };
            (vec![h, w], data)
        }
        _ => return Err(err(name, "unknown extension: use .npy or .png")),
    };
    if shape.len() != 2 || shape[0] != shape[1] {
        return Err(err(name, format!("shape {shape:?} must be square N x N (2-D)")));
    }
    Ok((shape[0], data))
}

/// A spectrum table from CSV text: rows `nm,power` (also `;`, tab or space
/// separated); blank lines, `#` comments and a header starting with a
/// letter are skipped. Validated by [`SourceSpectrum::try_table`].
pub fn parse_spectrum_csv(text: &str, name: &str) -> Result<SourceSpectrum, OpticsError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.chars().next().is_some_and(|c| c.is_alphabetic()) {
            continue;
        }
        let bad = || err(name, format!("line {} is not 'nm,power': {line}", i + 1));
        let (l, v) = line.split_once([',', ';', '\t', ' ']).ok_or_else(bad)?;
        let l: f64 = l.trim().parse().map_err(|_| bad())?;
        let v: f64 = v.trim().parse().map_err(|_| bad())?;
        rows.push((l * 1e-9, v));
    }
    SourceSpectrum::try_table(rows).map_err(|e| err(name, e.to_string()))
}
