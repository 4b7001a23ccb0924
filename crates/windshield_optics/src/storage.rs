//! Compact PSF storage in half floats (for GPU atlases and files).
//!
//! f16 cannot hold raw PSFs: its largest value is 65504 (a 1e5 headlight
//! overflows to Inf) and its smallest normal is 6.1e-5 (a unit-energy 2048²
//! PSF averages 2.4e-7 per sample), docs/PHYSICS.md §4. So values are
//! stored divided by the peak (all in [0, 1]) with the peak kept as an f32
//! scale; subnormals below 6.1e-5 × peak keep ~3 digits down to 6e-8.

use half::f16;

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
