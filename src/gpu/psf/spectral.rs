//! The spectral passes of [`GpuPsf`]: a colour PSF summed over a band on
//! the common grid (the shortest wavelength's), as the optics crate's
//! `spectral_psf` does on the CPU. In the far field one transform at the
//! band's centre, rescaled per wavelength (`SpectralMethod::Rescale`); with
//! the Fresnel phase one transform per wavelength (`PerWavelength`), as
//! many at once as the plan's batch holds, of the one mask in slot 0. Read
//! back in CIE XYZ, or left in linear Rec.709 for the glare bake.

use super::{GpuPsf, Lambdas, Masks, Output, SpectralBuffers};
use crate::gpu::param_stage::ParamStage;
use crate::gpu::params::SpectralWeight;
use crate::gpu::readback::f32s;
use crate::gpu::work::GpuWork;
use windshield_optics::spectral::cie::xyz_to_linear_rec709;
use windshield_optics::spectral::{Band, SourceSpectrum, xyz_weights};

/// Most wavelengths one spectral GPU PSF sums (the plugin's limit).
pub const MAX_WAVELENGTHS: usize = 64;

impl GpuPsf {
    /// The far-field spectral PSF of `mask` over `band` for `source`, CIE
    /// XYZ per sample on the common grid (the shortest wavelength's pitch),
    /// for a source of Y = 1: one transform at the band's centre, rescaled
    /// and summed per wavelength on the GPU — the optics crate's
    /// `spectral_psf(…, Method::Fraunhofer, SpectralMethod::Rescale)`.
    pub fn spectral_far_field_blocking(
        &self,
        queue: &wgpu::Queue,
        mask: &[[f32; 2]],
        pitch_m: f64,
        distance_m: f64,
        band: &Band,
        source: &SourceSpectrum,
    ) -> Result<Vec<[f32; 3]>, String> {
        let (rows, lc) = rescaled_rows(band, source, false)?;
        let raw = self.run(queue, Masks::Upload(&[mask]), pitch_m, lc, distance_m, false, Output::Spectral(&rows))?;
        Ok(f32s(&raw).chunks_exact(4).map(|c| [c[0], c[1], c[2]]).collect())
    }

    /// The spectral PSFs of the first `count` masks in
    /// [`GpuPsf::mask_buffer`] (written by earlier work in `encoder` or
    /// before) over `band` for `source`, in linear Rec.709 on the common
    /// grid, left in [`GpuPsf::spectral_rgb_buffer`] (three f32 a sample,
    /// PSF b from value 3·b·N²) for a bake recorded after it, nothing read
    /// back or waited for, every table and parameter staged in `stage`
    /// (ordered copies: the Fresnel batches rewrite them between their
    /// passes). The far field is [`GpuPsf::spectral_far_field_blocking`]'s
    /// sum with the matrix applied per wavelength, the masks transformed
    /// together; with `fresnel` each wavelength of non-zero weight is
    /// transformed on its own with its chirp (the optics crate's
    /// `SpectralMethod::PerWavelength`), the batch's slots holding the
    /// wavelengths of one mask: `count` must be 1. Returns the bus's share.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_spectral_resident(
        &self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        pitch_m: f64,
        distance_m: f64,
        band: &Band,
        source: &SourceSpectrum,
        fresnel: bool,
        count: usize,
    ) -> Result<GpuWork, String> {
        if fresnel && count != 1 {
            return Err(format!(
                "{count} masks given: a colour Fresnel PSF takes the batch for its wavelengths, one mask"
            ));
        }
        let mut write = |encoder: &mut wgpu::CommandEncoder, dst: &wgpu::Buffer, at: u64, bytes: &[u8]| {
            stage.write(encoder, dst, at, bytes).map(|_| ())
        };
        let per_run = 3 + self.fft.dispatches();
        let mut work = GpuWork::default();
        if !fresnel {
            let (rows, lc) = rescaled_rows(band, source, true)?;
            let masks = Masks::OnDevice(count);
            self.check(masks, pitch_m, lc, distance_m)?;
            let output = Output::SpectralRgb { rows: &rows, accumulate: false, count };
            let (_, bytes) =
                self.record(encoder, &mut write, masks, pitch_m, Lambdas::One(lc), distance_m, false, output)?;
            work += GpuWork { readbacks: 0, upload_bytes: bytes, dispatches: per_run };
        } else {
            let waves = own_rows(band, source, pitch_m, distance_m)?;
            if waves.is_empty() {
                return Err("the band sees no light: no wavelength has a weight".into());
            }
            for (k, chunk) in waves.chunks(self.batch()).enumerate() {
                let lambdas: Vec<f64> = chunk.iter().map(|(l, _)| *l).collect();
                let rows: Vec<SpectralWeight> =
                    chunk.iter().enumerate().map(|(b, (_, w))| SpectralWeight { slot: b as u32, ..*w }).collect();
                let masks = Masks::OnDevice(chunk.len());
                for l in &lambdas {
                    self.check(masks, pitch_m, *l, distance_m)?;
                }
                let output = Output::SpectralRgb { rows: &rows, accumulate: k > 0, count: 1 };
                let lambdas = Lambdas::PerSlot(&lambdas);
                let (_, bytes) = self.record(encoder, &mut write, masks, pitch_m, lambdas, distance_m, true, output)?;
                work += GpuWork { readbacks: 0, upload_bytes: bytes, dispatches: per_run };
            }
        }
        self.last_work.set(work);
        Ok(work)
    }

    /// Where [`GpuPsf::encode_spectral_resident`] leaves its linear
    /// Rec.709 samples (3·N² f32 a PSF of the batch).
    pub fn spectral_rgb_buffer(&self) -> &wgpu::Buffer {
        &self.spectral.get_or_init(|| SpectralBuffers::new(&self.kernels, self.n(), self.batch())).rgb
    }
}

/// The rescaled far field's weight per wavelength of `band` for `source`
/// (CIE XYZ, or with `rgb` linear Rec.709: the matrix applied to each
/// wavelength's weight in f64, so that the sum is the XYZ sum's image),
/// all read from slot 0, and the transform's wavelength, the band's centre
/// λc (m).
fn rescaled_rows(band: &Band, source: &SourceSpectrum, rgb: bool) -> Result<(Vec<SpectralWeight>, f64), String> {
    let (weights, l_min) = band_weights(band, source)?;
    let lc = 0.5 * (band.start_m() + band.end_m());
    // Per wavelength, in f64: target index step over source index step
    // (λ_min/λc)·(λc/λ) = λ_min/λ, and the gain (λc/λ)².
    let rows = weights
        .iter()
        .map(|&(l, w)| {
            let s = lc / l;
            let w = if rgb { xyz_to_linear_rec709(w) } else { w };
            SpectralWeight {
                ratio: (l_min / l) as f32,
                gain: (s * s) as f32,
                xyz: [w[0] as f32, w[1] as f32, w[2] as f32, 0.0],
                ..Default::default()
            }
        })
        .collect();
    Ok((rows, lc))
}

/// Each wavelength of `band` that `source` gives a weight, transformed on
/// its own (the Fresnel phase): its wavelength (m) and its weight in linear
/// Rec.709, the index ratio λ_min/λ of its own grid's pitch λd/(NΔx) to the
/// common grid's, and the gain (Δx²/(λd))² that the intensity pass leaves
/// to it (the optics crate's intensity for 1 W/m²). Slots are set by the
/// batch. Zero weights are skipped, as on the CPU.
fn own_rows(
    band: &Band,
    source: &SourceSpectrum,
    pitch_m: f64,
    distance_m: f64,
) -> Result<Vec<(f64, SpectralWeight)>, String> {
    let (weights, l_min) = band_weights(band, source)?;
    Ok(weights
        .iter()
        .filter(|(_, w)| *w != [0.0; 3])
        .map(|&(l, w)| {
            let rgb = xyz_to_linear_rec709(w);
            let row = SpectralWeight {
                ratio: (l_min / l) as f32,
                gain: (pitch_m * pitch_m / (l * distance_m)).powi(2) as f32,
                xyz: [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32, 0.0],
                ..Default::default()
            };
            (l, row)
        })
        .collect())
}

/// Each wavelength of `band` (m) with its XYZ weight for `source`, at most
/// [`MAX_WAVELENGTHS`] of them, and the shortest, whose pitch is the
/// common grid's.
fn band_weights(band: &Band, source: &SourceSpectrum) -> Result<(Vec<(f64, [f64; 3])>, f64), String> {
    let weights = xyz_weights(band, source);
    if weights.len() > MAX_WAVELENGTHS {
        return Err(format!("band has {} wavelengths, at most {MAX_WAVELENGTHS}", weights.len()));
    }
    let l_min = weights.iter().map(|w| w.0).fold(f64::INFINITY, f64::min);
    Ok((weights, l_min))
}
