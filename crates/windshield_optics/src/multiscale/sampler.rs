//! What a multi-scale PSF samples: any glass that can give its complex
//! transmittance on a patch, and the wiper system's own.

use crate::error::OpticsError;
use crate::wiper::WiperSystem;
use crate::wiper::patch::{PatchSampling, SampleGrid};
use rustfft::num_complex::Complex;

/// Anything that can sample its complex transmittance on a square patch.
pub trait PatchSampler: Sync {
    /// `n`×`n` samples of side `size_m` centred at `center_m` (glass metres,
    /// rows down the glass), row-major. A centre off the sampler's glass is
    /// moved onto it.
    fn sample(
        &self,
        center_m: [f64; 2],
        size_m: f64,
        n: usize,
        sampling: PatchSampling,
    ) -> Result<Vec<Complex<f64>>, OpticsError>;

    /// The directions (unit glass (u, v)) across which the transmittance
    /// at `center_m` is streaked; none if it is not (the default).
    fn streak_directions(&self, _center_m: [f64; 2]) -> Vec<[f64; 2]> {
        Vec::new()
    }

    /// Rows of samples along any direction (see [`SampleGrid`]), tent
    /// filtered along the rows; only asked of a sampler with streak directions.
    fn sample_rows(&self, grid: &SampleGrid) -> Result<Vec<Complex<f64>>, OpticsError>;
}

impl PatchSampler for WiperSystem {
    fn sample(
        &self,
        center_m: [f64; 2],
        size_m: f64,
        n: usize,
        sampling: PatchSampling,
    ) -> Result<Vec<Complex<f64>>, OpticsError> {
        let [w, h] = self.glass_size_m();
        let center = [center_m[0].clamp(0.0, w), center_m[1].clamp(0.0, h)];
        let mut field = self.micro_patch_sampled(center, size_m, n, None, crate::HELIUM_D_M, sampling)?;
        // The samples moved out, not copied: the field is dropped here.
        Ok(field.take_data())
    }

    fn streak_directions(&self, center_m: [f64; 2]) -> Vec<[f64; 2]> {
        WiperSystem::streak_directions(self, center_m)
    }

    fn sample_rows(&self, grid: &SampleGrid) -> Result<Vec<Complex<f64>>, OpticsError> {
        let [w, h] = self.glass_size_m();
        let grid = SampleGrid { center: [grid.center[0].clamp(0.0, w), grid.center[1].clamp(0.0, h)], ..*grid };
        Ok(self.sample_grid_amplitude(&grid, PatchSampling::Tent)?.into_iter().map(|a| Complex::new(a, 0.0)).collect())
    }
}
