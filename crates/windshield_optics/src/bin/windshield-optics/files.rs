//! Reading masks and writing PSFs and masks, with errors that name the file.

use crate::UserError;
use image::{ImageBuffer, Luma, Rgb};
use std::path::Path;
use windshield_optics::npy;
use windshield_optics::{Complex, OpticsError};

/// Complex transmittance samples of a square mask file, and its side.
pub fn read_mask(path: &Path) -> Result<(usize, Vec<Complex<f64>>), UserError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| UserError(format!("--mask {shown}: cannot read: {e}")))?;
    windshield_optics::io::read_mask(&bytes, &extension(path), &shown).map_err(|e| UserError(format!("--mask {e}")))
}

/// Lower-case extension of a path.
pub fn extension(path: &Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default()
}

/// Checks an output path's extension against `allowed` before any work.
pub fn check_out(path: &Path, allowed: &[&str]) -> Result<(), UserError> {
    let ext = extension(path);
    if allowed.contains(&ext.as_str()) {
        Ok(())
    } else {
        Err(UserError(format!("--out {}: extension must be one of .{}", path.display(), allowed.join(", ."))))
    }
}

/// Encodes an N×N (or H×W) image of non-negative values by extension:
/// `.npy` as `f64` or `f32`, `.exr` as float, `.png` as 16-bit grey
/// (`log_png`: log10 of value/peak over 6 decades, else linear 0..1).
pub fn write_scalar_image(
    path: &Path,
    w: usize,
    h: usize,
    values: &[f64],
    f64_npy: bool,
    log_png: bool,
) -> Result<(), UserError> {
    let bytes = match extension(path).as_str() {
        "npy" if f64_npy => npy::to_bytes(&[h, w], values),
        "npy" => npy::to_bytes(&[h, w], &values.iter().map(|&v| v as f32).collect::<Vec<_>>()),
        "exr" => {
            let img: ImageBuffer<Rgb<f32>, Vec<f32>> = ImageBuffer::from_fn(w as u32, h as u32, |x, y| {
                let v = values[y as usize * w + x as usize] as f32;
                Rgb([v, v, v])
            });
            encode(image::DynamicImage::ImageRgb32F(img), image::ImageFormat::OpenExr, path)?
        }
        "png" => {
            let peak = values.iter().cloned().fold(0.0f64, f64::max);
            let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(w as u32, h as u32, |x, y| {
                let v = values[y as usize * w + x as usize];
                let t = if log_png {
                    if peak > 0.0 && v > 0.0 { ((v / peak).log10() / 6.0 + 1.0).clamp(0.0, 1.0) } else { 0.0 }
                } else {
                    v.clamp(0.0, 1.0)
                };
                Luma([(t * 65535.0).round() as u16])
            });
            encode(image::DynamicImage::ImageLuma16(img), image::ImageFormat::Png, path)?
        }
        other => return Err(UserError(format!("--out {}: unknown extension .{other}", path.display()))),
    };
    npy::write_atomic(path, &bytes).map_err(|e: OpticsError| UserError(format!("--out {e}")))
}

/// Writes complex samples as `.npy` complex128.
pub fn write_complex_npy(path: &Path, n: usize, data: &[Complex<f64>]) -> Result<(), UserError> {
    npy::write_atomic(path, &npy::to_bytes(&[n, n], data)).map_err(|e| UserError(format!("--out {e}")))
}

fn encode(img: image::DynamicImage, format: image::ImageFormat, path: &Path) -> Result<Vec<u8>, UserError> {
    let mut cursor = std::io::Cursor::new(Vec::new());
    img.write_to(&mut cursor, format)
        .map_err(|e| UserError(format!("--out {}: cannot encode: {e}", path.display())))?;
    Ok(cursor.into_inner())
}

/// Writes an N×N linear RGB image: `.npy` (N×N×3 float64 or float32),
/// `.exr` (float), `.png` (8-bit, log10 of value/peak over 6 decades per
/// channel against the brightest channel, for looking at).
pub fn write_rgb_image(path: &Path, n: usize, rgb: &[[f64; 3]], f64_npy: bool) -> Result<(), UserError> {
    let bytes = match extension(path).as_str() {
        "npy" if f64_npy => npy::to_bytes(&[n, n, 3], &rgb.iter().flatten().copied().collect::<Vec<f64>>()),
        "npy" => npy::to_bytes(&[n, n, 3], &rgb.iter().flatten().map(|&v| v as f32).collect::<Vec<f32>>()),
        "exr" => {
            let img: ImageBuffer<Rgb<f32>, Vec<f32>> = ImageBuffer::from_fn(n as u32, n as u32, |x, y| {
                let v = rgb[y as usize * n + x as usize];
                Rgb([v[0] as f32, v[1] as f32, v[2] as f32])
            });
            encode(image::DynamicImage::ImageRgb32F(img), image::ImageFormat::OpenExr, path)?
        }
        "png" => {
            let peak = rgb.iter().flatten().cloned().fold(0.0f64, f64::max);
            let img: ImageBuffer<Rgb<u8>, Vec<u8>> = ImageBuffer::from_fn(n as u32, n as u32, |x, y| {
                let v = rgb[y as usize * n + x as usize];
                let t =
                    |c: f64| if peak > 0.0 && c > 0.0 { ((c / peak).log10() / 6.0 + 1.0).clamp(0.0, 1.0) } else { 0.0 };
                Rgb([(t(v[0]) * 255.0).round() as u8, (t(v[1]) * 255.0).round() as u8, (t(v[2]) * 255.0).round() as u8])
            });
            encode(image::DynamicImage::ImageRgb8(img), image::ImageFormat::Png, path)?
        }
        other => return Err(UserError(format!("--out {}: unknown extension .{other}", path.display()))),
    };
    npy::write_atomic(path, &bytes).map_err(|e| UserError(format!("--out {e}")))
}
