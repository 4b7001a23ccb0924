//! Compact PSF storage in half floats (for GPU atlases and files).
//!
//! f16 cannot hold raw PSFs: its largest value is 65504 (a 1e5 headlight
//! overflows to Inf) and its smallest normal is 6.1e-5 (a unit-energy 2048²
//! PSF averages 2.4e-7 per sample), docs/PHYSICS.md §4. So values are
//! stored divided by the peak (all in [0, 1]) with the peak kept as an f32
//! scale; subnormals below 6.1e-5 × peak keep ~3 digits down to 6e-8.

use half::f16;
use half::slice::HalfFloatSliceExt;

/// A PSF in half floats: `value = scale · values[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct F16Psf {
    /// The peak, the factor every stored value is multiplied by.
    pub scale: f32,
    /// Peak-normalised samples in [0, 1].
    pub values: Vec<f16>,
}

impl F16Psf {
    /// Stores non-negative finite intensities (others are stored as 0).
    pub fn from_intensity(intensity: &[f32]) -> Self {
        let peak = intensity.iter().copied().filter(|v| v.is_finite()).fold(0.0f32, f32::max);
        let inv = if peak > 0.0 { 1.0 / peak as f64 } else { 0.0 };
        let values = intensity
            .iter()
            .map(|&v| if v.is_finite() && v > 0.0 { f16::from_f64((v as f64 * inv).min(1.0)) } else { f16::ZERO })
            .collect();
        Self { scale: peak, values }
    }

    /// The intensities back in f32.
    pub fn to_intensity(&self) -> Vec<f32> {
        self.values.iter().map(|v| v.to_f32() * self.scale).collect()
    }
}

/// Mip levels of an n×n texture (n a power of two): n, n/2 … 1.
pub fn mip_levels(n: usize) -> usize {
    n.max(1).trailing_zeros() as usize + 1
}

/// Linear RGB samples (`n`×`n`, row-major, n a power of two) as the bytes of
/// an Rgba16Float texture with its whole mip chain (level 0 first, alpha 1),
/// each level the 2×2 mean of the one above, so a PSF drawn small is sampled
/// from a level near its footprint and keeps the light of streaks thinner
/// than a pixel. Values are stored as given: divide by the peak first (see
/// the module docs); negative values are stored as 0.
pub fn rgba16f_mip_chain(rgb: &[[f32; 3]], n: usize) -> Vec<u8> {
    // Every level in f32 RGBA first (each mip from the f32 level above),
    // then one conversion of the whole chain to f16 (F16C where the CPU
    // has it; the same round-to-nearest-even as one sample at a time).
    let texels: usize = (0..mip_levels(n)).map(|k| (n >> k).max(1).pow(2)).sum();
    let mut rgba: Vec<f32> = Vec::with_capacity(4 * texels.max(rgb.len()));
    rgba.extend(rgb.iter().flat_map(|v| [v[0].max(0.0), v[1].max(0.0), v[2].max(0.0), 1.0]));
    let (mut start, mut side) = (0, n);
    while side > 1 && rgba.len() == start + 4 * side * side {
        let half_side = side / 2;
        for i in 0..half_side * half_side {
            let (y, x) = (2 * (i / half_side), 2 * (i % half_side));
            let at = |yy: usize, xx: usize, c: usize| rgba[start + 4 * (yy * side + xx) + c];
            let texel: [f32; 4] =
                std::array::from_fn(|c| 0.25 * (at(y, x, c) + at(y, x + 1, c) + at(y + 1, x, c) + at(y + 1, x + 1, c)));
            rgba.extend(texel);
        }
        start += 4 * side * side;
        side = half_side;
    }
    let mut halves = vec![f16::ZERO; rgba.len()];
    halves.convert_from_f32_slice(&rgba);
    halves.iter().flat_map(|h| h.to_le_bytes()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chain against the definition, texel by texel: level 0 the
    /// samples (negative ones 0, alpha 1), each level the 2×2 mean of the
    /// one above in f32, every value rounded once to f16.
    #[test]
    fn the_mip_chain_is_the_two_by_two_mean_rounded_once() {
        let n = 8;
        let rgb: Vec<[f32; 3]> = (0..n * n).map(|i| [i as f32 / 64.0, 1.0 - i as f32 / 80.0, -0.5]).collect();
        let bytes = rgba16f_mip_chain(&rgb, n);
        let mut want = Vec::new();
        let mut level: Vec<[f32; 4]> = rgb.iter().map(|v| [v[0].max(0.0), v[1].max(0.0), 0.0, 1.0]).collect();
        let mut side = n;
        loop {
            want.extend(level.iter().flatten().map(|c| f16::from_f32(*c)));
            if side == 1 {
                break;
            }
            let h = side / 2;
            level = (0..h * h)
                .map(|i| {
                    let (y, x) = (2 * (i / h), 2 * (i % h));
                    let q = [
                        level[y * side + x],
                        level[y * side + x + 1],
                        level[(y + 1) * side + x],
                        level[(y + 1) * side + x + 1],
                    ];
                    std::array::from_fn(|c| 0.25 * (q[0][c] + q[1][c] + q[2][c] + q[3][c]))
                })
                .collect();
            side = h;
        }
        let got: Vec<f16> = bytes.chunks_exact(2).map(|b| f16::from_le_bytes([b[0], b[1]])).collect();
        assert_eq!(got.len(), 4 * (64 + 16 + 4 + 1));
        assert_eq!(got, want);
    }
}
