//! Spectral glare: PSFs over a band of wavelengths, weighted by the
//! source's spectrum and the CIE 1931 observer, on one angular grid, as
//! CIE XYZ and linear Rec.709 (docs/PHYSICS.md §3).
//!
//! Each wavelength's PSF lives on its own grid, `Δx2(λ) = λd/(NΔx1)`. They
//! are resampled onto the grid of the *shortest* wavelength (the finest
//! pitch, so resampling only ever interpolates, never decimates) by
//! bilinear interpolation of the intensity (W/m²) at the common grid's
//! positions; what falls outside a wavelength's own window is 0. Longer
//! wavelengths reach beyond the common window (it is λ_min/λ of theirs);
//! that light is lost, so keep patterns inside λ_min·d/Δx1.
//!
//! Two strategies: [`SpectralMethod::PerWavelength`] runs a transform per
//! wavelength (exact for the model); [`SpectralMethod::Rescale`] runs one
//! at the band's centre wavelength and rescales it per wavelength, `I_λ(x)
//! = (λc/λ)²·I_c(x·λc/λ)` (Ritschel et al., "Temporal glare", Comput.
//! Graph. Forum 28(2), 2009): exact in the far field, an approximation
//! with the Fresnel phase (and for phase masks, whose phase is ∝ 1/λ).

pub mod cie;
pub mod rescale;
pub mod source;

use crate::error::{OpticsError, in_range};
use crate::grid::{Field, Grid};
use crate::propagate::{Method, Propagation, Propagator, Psf};
use crate::real::Real;
pub use source::SourceSpectrum;

/// Wavelengths sampled over a band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    start_m: f64,
    end_m: f64,
    count: usize,
}

impl Band {
    /// The visible band of the product, 380–780 nm.
    pub const VISIBLE: Band = Band { start_m: 380e-9, end_m: 780e-9, count: 41 };
    /// The paper's single helium d-line, 587.5618 nm.
    pub const HELIUM_D: Band = Band { start_m: crate::HELIUM_D_M, end_m: crate::HELIUM_D_M, count: 1 };

    /// `count` wavelengths from `start_m` to `end_m` inclusive (both in
    /// 200–2000 nm, start ≤ end, count 1–1024; one wavelength needs start =
    /// end or takes the midpoint).
    pub fn try_new(start_m: f64, end_m: f64, count: usize) -> Result<Self, OpticsError> {
        in_range("band_start_m", start_m, 200e-9, 2000e-9, "between 200 and 2000 nm")?;
        in_range("band_end_m", end_m, start_m, 2000e-9, "between the start and 2000 nm")?;
        if !(1..=1024).contains(&count) {
            return Err(OpticsError::BadSize { name: "band_count", value: count, valid: "between 1 and 1024" });
        }
        Ok(Self { start_m, end_m, count })
    }

    /// Shortest wavelength, metres.
    pub fn start_m(&self) -> f64 {
        self.start_m
    }

    /// Longest wavelength, metres.
    pub fn end_m(&self) -> f64 {
        self.end_m
    }

    /// Number of wavelengths.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The wavelengths (metres) and their quadrature weights (metres,
    /// trapezoid rule; a single wavelength weighs 1).
    pub fn samples(&self) -> Vec<(f64, f64)> {
        if self.count == 1 {
            return vec![(0.5 * (self.start_m + self.end_m), 1.0)];
        }
        let step = (self.end_m - self.start_m) / (self.count - 1) as f64;
        (0..self.count)
            .map(|i| {
                let w = if i == 0 || i == self.count - 1 { 0.5 * step } else { step };
                (self.start_m + step * i as f64, w)
            })
            .collect()
    }
}

/// How the per-wavelength patterns are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpectralMethod {
    /// One transform per wavelength.
    PerWavelength,
    /// One transform at the band centre, rescaled per wavelength.
    Rescale,
}

/// A spectral PSF: CIE XYZ per sample on the common grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectralPsf {
    /// The common grid (the shortest wavelength's).
    pub grid: Grid,
    /// Distance, metres.
    pub distance_m: f64,
    /// XYZ per sample, `[y][x]`; for a source normalised to Y = 1, the
    /// sum of Y·Δx² is the power through the mask for 1 W/m² of light.
    pub xyz: Vec<[f64; 3]>,
}

impl SpectralPsf {
    /// Linear Rec.709 RGB per sample.
    pub fn rgb(&self) -> Vec<[f64; 3]> {
        self.xyz.iter().map(|&v| cie::xyz_to_linear_rec709(v)).collect()
    }

    /// Total XYZ, `Σ XYZ·Δx²`.
    pub fn total_xyz(&self) -> [f64; 3] {
        let a = self.grid.pitch_m().powi(2);
        let mut t = [0.0; 3];
        for v in &self.xyz {
            for k in 0..3 {
                t[k] += v[k] * a;
            }
        }
        t
    }
}

/// Tristimulus weights of each wavelength, normalised so the source has
/// Y = 1 over the band (all-zero if the band sees no light).
///
/// Each wavelength carries its bin of the band (half-way to each
/// neighbour, clipped to the band): `∫ S(λ)·x̄ȳz̄(λ) dλ` over the bin, by the
/// midpoint rule at ≤ 1 nm steps (the CIE table's own spacing, CIE
/// 015:2004 §7.1 recommends 5 nm or finer). Point samples `S(λᵢ)·x̄ȳz̄(λᵢ)·Δλ`
/// lose spectra with narrow peaks: a white LED's 12 nm pump falls between
/// 8 samples 57 nm apart and the white turns yellow-green. With bins the
/// total colour is right for any count; only the diffraction pattern is
/// that of the bin's own wavelength. A single wavelength weighs 1.
pub fn xyz_weights(band: &Band, source: &SourceSpectrum) -> Vec<(f64, [f64; 3])> {
    let samples = band.samples();
    let step = if band.count > 1 { (band.end_m - band.start_m) / (band.count - 1) as f64 } else { 0.0 };
    let raw: Vec<(f64, [f64; 3])> = samples
        .into_iter()
        .map(|(l, w)| {
            if band.count == 1 {
                let c = cie::cmf(l);
                let p = source.power(l) * w;
                return (l, [p * c[0], p * c[1], p * c[2]]);
            }
            let lo = (l - 0.5 * step).max(band.start_m);
            let hi = (l + 0.5 * step).min(band.end_m);
            let parts = ((hi - lo) / 1e-9).ceil().max(1.0) as usize;
            let dl = (hi - lo) / parts as f64;
            let mut sum = [0.0; 3];
            for k in 0..parts {
                let x = lo + (k as f64 + 0.5) * dl;
                let c = cie::cmf(x);
                let p = source.power(x) * dl;
                for j in 0..3 {
                    sum[j] += p * c[j];
                }
            }
            (l, sum)
        })
        .collect();
    let y: f64 = raw.iter().map(|r| r.1[1]).sum();
    let norm = if y > 0.0 { 1.0 / y } else { 0.0 };
    raw.into_iter().map(|(l, c)| (l, [c[0] * norm, c[1] * norm, c[2] * norm])).collect()
}

/// Resamples `psf` (intensity on its own grid) at the sample positions of
/// `target` by bilinear interpolation, scaled by `gain`, into `out`
/// (length `target.len()`); positions are first scaled by
/// `position_scale` (1 for plain resampling; λc/λ for [`SpectralMethod::Rescale`]).
/// Samples outside the source grid are 0.
pub fn resample<T: Real>(psf: &Psf<T>, target: Grid, position_scale: f64, gain: f64, out: &mut [f64]) {
    let n = target.n();
    let src_n = psf.grid.n();
    let c = target.center() as f64;
    let sc = psf.grid.center() as f64;
    // Target sample k sits at (k − c)·Δt; in source index units that is
    // sc + (k − c)·Δt·position_scale/Δs.
    let ratio = target.pitch_m() * position_scale / psf.grid.pitch_m();
    let axis: Vec<Option<(usize, f64)>> = (0..n)
        .map(|k| {
            let s = sc + (k as f64 - c) * ratio;
            if s < 0.0 || s > (src_n - 1) as f64 {
                None
            } else {
                let i = (s.floor() as usize).min(src_n - 2);
                Some((i, s - i as f64))
            }
        })
        .collect();
    let at = |y: usize, x: usize| psf.intensity[y * src_n + x].as_f64();
    for (ky, ay) in axis.iter().enumerate() {
        let row = &mut out[ky * n..(ky + 1) * n];
        let Some((iy, fy)) = *ay else {
            row.fill(0.0);
            continue;
        };
        for (o, ax) in row.iter_mut().zip(&axis) {
            *o = match *ax {
                Some((ix, fx)) => {
                    gain * ((1.0 - fy) * ((1.0 - fx) * at(iy, ix) + fx * at(iy, ix + 1))
                        + fy * ((1.0 - fx) * at(iy + 1, ix) + fx * at(iy + 1, ix + 1)))
                }
                None => 0.0,
            };
        }
    }
}

fn accumulate(acc: &mut [[f64; 3]], values: &[f64], weights: [f64; 3]) {
    for (a, v) in acc.iter_mut().zip(values) {
        for k in 0..3 {
            a[k] += weights[k] * v;
        }
    }
}

/// The common grid of a spectral PSF: N samples at the shortest
/// wavelength's pitch `λ_min·d/(NΔx1)`.
pub fn common_grid(input: Grid, band: &Band, distance_m: f64) -> Result<Grid, OpticsError> {
    let l_min = band.samples().iter().map(|w| w.0).fold(f64::INFINITY, f64::min);
    Grid::try_new(input.n(), Propagation::try_new(l_min, distance_m)?.fft_pitch_m(input))
}

/// The spectral PSF of `mask` at `distance_m` with `method` (Fresnel or
/// far field) for every wavelength of `band`, weighted by `source`.
pub fn spectral_psf<T: Real>(
    mask: &Field<T>,
    distance_m: f64,
    band: &Band,
    source: &SourceSpectrum,
    method: Method,
    strategy: SpectralMethod,
) -> Result<SpectralPsf, OpticsError> {
    if !matches!(method, Method::Fresnel | Method::Fraunhofer) {
        return Err(OpticsError::OutOfRange {
            name: "method",
            value: f64::NAN,
            valid: "fresnel or fraunhofer for spectral PSFs (one output grid per wavelength)",
        });
    }
    let weights = xyz_weights(band, source);
    let n = mask.grid().n();
    let target = common_grid(mask.grid(), band, distance_m)?;
    let mut acc = vec![[0.0f64; 3]; n * n];
    let mut values = vec![0.0f64; n * n];
    let mut propagator = Propagator::<T>::new(n)?;
    let mut psf = Psf::empty(n);
    // A mask with no phase is read as real samples, half the bytes a PSF;
    // taking them out costs a pass over the mask, which one PSF (Rescale)
    // would not win back.
    let amplitude = match strategy {
        SpectralMethod::PerWavelength => crate::AmplitudeMask::from_real_field(mask),
        SpectralMethod::Rescale => None,
    };
    let mut psf_at = |l: f64, psf: &mut Psf<T>| -> Result<(), OpticsError> {
        let prop = Propagation::try_new(l, distance_m)?;
        match &amplitude {
            Some(real) => propagator.amplitude_psf_into(real, prop, method, psf)?,
            None => propagator.psf_into(mask, prop, method, psf)?,
        };
        Ok(())
    };
    match strategy {
        SpectralMethod::PerWavelength => {
            for &(l, w) in &weights {
                if w == [0.0; 3] {
                    continue;
                }
                psf_at(l, &mut psf)?;
                resample(&psf, target, 1.0, 1.0, &mut values);
                accumulate(&mut acc, &values, w);
            }
        }
        SpectralMethod::Rescale => {
            let lc = 0.5 * (band.start_m + band.end_m);
            psf_at(lc, &mut psf)?;
            for &(l, w) in &weights {
                if w == [0.0; 3] {
                    continue;
                }
                // I_λ(x) = (λc/λ)²·I_c(x·λc/λ).
                let s = lc / l;
                resample(&psf, target, s, s * s, &mut values);
                accumulate(&mut acc, &values, w);
            }
        }
    }
    Ok(SpectralPsf { grid: target, distance_m, xyz: acc })
}
