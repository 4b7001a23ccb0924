//! A single window's colour PSF: its spectral pattern as shares of the
//! light the mask transmits, on the CPU or the GPU.
//!
//! Each sample outside the core holds its share of the power through the
//! mask: the optics crate's `SpectralPsf` is in power per m² for a source
//! of Y = 1, the far field of the mask's Σ|t|²·Δx² (its `Field::energy`), so
//! Y·Δx_c²/energy is the share, Δx_c the common grid's pitch. The grid's
//! sum is not used: each wavelength is resampled bilinearly onto the
//! common grid (the shortest wavelength's) from its own, and a peak on a
//! sample of both, the Airy core of an undersampled pupil, gains light in
//! the sum (a clear 6 mm pupil over 380–780 nm at 256²: the grid sums to
//! 1.18 of the transmitted light), while speckle
//! and streaks, at random phases to both grids, keep theirs on average;
//! the longer wavelengths' outer light falls outside the window and is
//! lost to it. A unit sum would dim all of the glare by the core's gain.
//! The core, the direct image the scene draws itself, holds the rest of the
//! source's light: the source's XYZ less the glare's, in the core's own
//! shape, as the multi-scale PSFs keep what they do not draw. The grid then sums
//! to 1 as every `GlarePsf` does, and the GPU bakes the same glare from the
//! same closed form without summing its samples
//! (`gpu_mask::spectral_resident`).

use super::gpu_mask::{DeviceMask, spectral_resident};
use super::gpu_support::GpuContext;
use crate::gpu::{GpuWork, PassTimes};
use crate::maths::glare_psf::{AtlasHandle, GlarePsf};
use crate::settings::SourceSpectrumKind;
use std::sync::Arc;
use windshield_optics::Field;
use windshield_optics::OpticsError;
use windshield_optics::spectral::cie::xyz_to_linear_rec709;
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralPsf, common_grid, xyz_weights};

/// The band a colour PSF spans, metres (the visible, CIE 015:2004's
/// colour-matching functions' 380–780 nm).
pub(crate) const SPECTRAL_START_M: f64 = 380e-9;
const SPECTRAL_END_M: f64 = 780e-9;

/// The band of a colour PSF in `samples` wavelengths, and the spectrum of
/// a source of kind `spectrum`.
pub(crate) fn band_and_source(
    samples: u32,
    spectrum: SourceSpectrumKind,
) -> Result<(Band, SourceSpectrum), OpticsError> {
    Ok((Band::try_new(SPECTRAL_START_M, SPECTRAL_END_M, samples as usize)?, spectrum.spectrum()))
}

/// The colour single windows of `masks` (one windshield's: each `grid` =
/// (side, pitch m, distance m), over `samples` wavelengths, far field or
/// with the Fresnel phase), each with its source's spectrum, made, summed
/// per wavelength and baked into slots of `atlas` on the GPU, one
/// submission for the sources of each spectrum
/// ([`spectral_resident`]). In the order given.
pub(crate) fn colour_on_device(
    gpu: &GpuContext,
    masks: Vec<(DeviceMask, SourceSpectrumKind)>,
    (n, pitch_m, distance_m): (usize, f64, f64),
    samples: u32,
    fresnel: bool,
    atlas: &AtlasHandle,
) -> Result<Vec<GlarePsf>, String> {
    // As the CPU counts them: one rescaled transform, or one a wavelength.
    let ffts = if fresnel { samples as usize } else { 1 };
    let mut out: Vec<Option<GlarePsf>> = (0..masks.len()).map(|_| None).collect();
    let kinds: Vec<SourceSpectrumKind> = masks.iter().map(|(_, k)| *k).collect();
    let mut masks: Vec<Option<DeviceMask>> = masks.into_iter().map(|(m, _)| Some(m)).collect();
    for (first, kind) in kinds.iter().enumerate() {
        if out[first].is_some() {
            continue;
        }
        let members: Vec<usize> = (first..kinds.len()).filter(|&i| kinds[i] == *kind).collect();
        let group: Vec<DeviceMask> = members.iter().filter_map(|&i| masks[i].take()).collect();
        let (band, source) = band_and_source(samples, *kind).map_err(|e| e.to_string())?;
        let (slots, angular_pitch, work) =
            spectral_resident(gpu, &group, n, pitch_m, distance_m, (&band, &source), fresnel, atlas)?;
        // The group's work on its first PSF: sums stay right.
        let works = std::iter::once(work).chain(std::iter::repeat(GpuWork::default()));
        for ((&i, slot), w) in members.iter().zip(slots).zip(works) {
            let psf = GlarePsf::new(n, angular_pitch, Vec::new(), None, 0.0);
            out[i] = Some(GlarePsf { ffts, on_gpu: true, gpu_work: w, resident: Some(Arc::new(slot)), ..psf });
        }
    }
    out.into_iter().map(|p| p.ok_or_else(|| "a colour PSF was not computed".to_string())).collect()
}

/// `s`'s Y and linear Rec.709 per sample as shares of the light through
/// a mask of energy `energy_m2` (Σ|t|²·Δx², m²), the rest of the light of
/// `source` over `band` in the core (the central (2·`core_half_width` + 1)²
/// samples, the direct image), each channel of it scaled by one factor.
pub(crate) fn spectral_glare(
    s: &SpectralPsf,
    energy_m2: f64,
    band: &Band,
    source: &SourceSpectrum,
    core_half_width: usize,
) -> (Vec<f32>, Vec<[f32; 3]>) {
    let n = s.grid.n();
    let scale = if energy_m2 > 0.0 { s.grid.pitch_m().powi(2) / energy_m2 } else { 0.0 };
    let c = n / 2;
    let in_core = |k: usize| (k / n).abs_diff(c) <= core_half_width && (k % n).abs_diff(c) <= core_half_width;
    let mut shares: Vec<[f64; 3]> = s.xyz.iter().map(|v| v.map(|x| x * scale)).collect();
    // The core keeps its shape and holds the source's XYZ (Y = 1) less what
    // the glare holds, one factor a channel: its samples are then as well
    // conditioned as the glare's (a difference in one sample would carry
    // the rounding of the whole sum).
    let mut rest = if scale > 0.0 { source_xyz(band, source) } else { [0.0; 3] };
    let mut core = [0.0f64; 3];
    for (k, v) in shares.iter().enumerate() {
        for ch in 0..3 {
            if in_core(k) {
                core[ch] += v[ch];
            } else {
                rest[ch] -= v[ch];
            }
        }
    }
    let factor: [f64; 3] = std::array::from_fn(|ch| if core[ch] > 0.0 { rest[ch].max(0.0) / core[ch] } else { 0.0 });
    for (k, v) in shares.iter_mut().enumerate() {
        if in_core(k) {
            (0..3).for_each(|ch| v[ch] *= factor[ch]);
        }
    }
    let intensity = shares.iter().map(|v| v[1] as f32).collect();
    let rgb = shares.iter().map(|v| xyz_to_linear_rec709(*v).map(|x| x as f32)).collect();
    (intensity, rgb)
}

/// The XYZ of `source` over `band` for Y = 1: the sum of its weights.
fn source_xyz(band: &Band, source: &SourceSpectrum) -> [f64; 3] {
    xyz_weights(band, source).iter().fold([0.0; 3], |a, (_, w)| [a[0] + w[0], a[1] + w[1], a[2] + w[2]])
}

/// The far-field spectral PSF on the GPU (one transform, rescaled and
/// summed per wavelength there), read back as the optics crate's
/// `SpectralPsf`.
pub(crate) fn spectral_on_gpu(
    gpu: &GpuContext,
    mask: &Field<f32>,
    distance_m: f64,
    band: &Band,
    source: &SourceSpectrum,
) -> Result<(SpectralPsf, (Option<PassTimes>, GpuWork)), String> {
    let n = mask.grid().n();
    let (xyz, passes) = gpu.with_plan(n, |plan, queue| {
        let data: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re, z.im]).collect();
        let xyz = plan.spectral_far_field_blocking(queue, &data, mask.grid().pitch_m(), distance_m, band, source)?;
        Ok((xyz, (plan.last_pass_times(), plan.last_work())))
    })?;
    let grid = common_grid(mask.grid(), band, distance_m).map_err(|e| e.to_string())?;
    let xyz = xyz.iter().map(|v| [v[0] as f64, v[1] as f64, v[2] as f64]).collect();
    Ok((SpectralPsf { grid, distance_m, xyz }, passes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use windshield_optics::spectral::{SpectralMethod, spectral_psf};
    use windshield_optics::{Grid, Method, masks};

    /// A clear 6 mm pupil at 256², far field over 380–780 nm: outside the
    /// core each sample is Y·Δx²/energy (Parseval, not the grid's sum,
    /// which the resampled core inflates); the grid sums to 1 in Y and to
    /// the source's XYZ in X and Z, the core holding the rest in its shape.
    #[test]
    fn shares_of_the_transmitted_light_sum_to_the_source_with_the_rest_in_the_core() {
        let n = 256;
        let pitch = 6e-3 / n as f64;
        let disc = masks::disc(n, n as f64, 2);
        let data = disc.iter().map(|p| windshield_optics::Complex::new(*p, 0.0)).collect();
        let mask = Field::try_transmittance(Grid::try_new(n, pitch).unwrap(), data).unwrap();
        let energy = mask.energy();
        let clear: f64 = disc.iter().map(|p| p * p).sum::<f64>() * pitch * pitch;
        assert!((energy / clear - 1.0).abs() < 1e-12);
        let band = Band::try_new(380e-9, 780e-9, 8).unwrap();
        let source = SourceSpectrum::IlluminantA;
        let s = spectral_psf(&mask.cast::<f32>(), 0.7, &band, &source, Method::Fraunhofer, SpectralMethod::Rescale)
            .unwrap();
        let (intensity, rgb) = spectral_glare(&s, energy, &band, &source, 2);
        let omega = s.grid.pitch_m().powi(2);
        let grid_sum: f64 = s.xyz.iter().map(|v| v[1]).sum::<f64>() * omega / energy;
        eprintln!("the grid sums to {grid_sum} of the transmitted light");
        assert!(grid_sum > 1.05, "the resampled core inflates the sum: {grid_sum}");
        let total: f64 = intensity.iter().map(|v| *v as f64).sum();
        assert!((total - 1.0).abs() < 1e-5, "sums to {total}");
        let want_rgb = xyz_to_linear_rec709(source_xyz(&band, &source));
        for ch in 0..3 {
            let got: f64 = rgb.iter().map(|v| v[ch] as f64).sum();
            assert!((got - want_rgb[ch]).abs() < 1e-5, "channel {ch}: {got} vs {}", want_rgb[ch]);
        }
        let centre = (n / 2) * n + n / 2;
        for k in [0, 1, centre - 3, centre + 3 * n, n * n - 1] {
            let want = s.xyz[k][1] * omega / energy;
            assert!((intensity[k] as f64 - want).abs() <= 1e-6 * want.max(1e-12), "sample {k}");
            let want_rgb = xyz_to_linear_rec709(s.xyz[k]).map(|c| c * omega / energy);
            for ch in 0..3 {
                assert!((rgb[k][ch] as f64 - want_rgb[ch]).abs() <= 1e-6 * want_rgb[ch].abs().max(1e-12));
            }
        }
        // The direct image (the 5×5 core, not drawn) holds most of a clear
        // pupil's light, scaled down from the resampled sum by one factor.
        let c = n / 2;
        let core_samples: Vec<usize> = (c - 2..=c + 2).flat_map(|y| (c - 2..=c + 2).map(move |x| y * n + x)).collect();
        let core: f64 = core_samples.iter().map(|&k| intensity[k] as f64).sum();
        let factor = intensity[centre] as f64 / (s.xyz[centre][1] * omega / energy);
        assert!(core > 0.9 && factor > 0.5 && factor < 1.0, "the core holds {core}, its factor {factor}");
        for &k in &core_samples {
            let want = s.xyz[k][1] * omega / energy * factor;
            assert!((intensity[k] as f64 - want).abs() <= 1e-6 * want.max(1e-12), "core sample {k}");
        }
        // Opaque glass: zeros, no NaN.
        let (zeros, _) = spectral_glare(&s, 0.0, &band, &source, 2);
        assert!(zeros.iter().all(|v| *v == 0.0));
    }
}
