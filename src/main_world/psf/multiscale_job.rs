//! One multi-scale PSF for a pool thread: the glass's glare at the
//! source's point out to the reach (`windshield_optics::multiscale`), in
//! colour by rescaling one far field per wavelength (exact in the far field
//! of a residue that only absorbs), the eye's own glare added, seen along
//! the source's ray, as a unit-sum [`GlarePsf`] whose centre sample is the
//! core.

use crate::maths::glare_psf::{GlarePsf, unit_sum};
use crate::settings::SourceSpectrumKind;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{GlareGrid, MultiScale, multiscale_psf};
use windshield_optics::spectral::cie::xyz_to_linear_rec709;
use windshield_optics::spectral::rescale::rescaled_xyz as rescaled_xyz_of;
use windshield_optics::spectral::{Band, xyz_weights};
use windshield_optics::straylight::Eye;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::{HELIUM_D_M, OpticsError};

/// What one multi-scale PSF depends on.
pub(crate) struct WideGlare<'a> {
    pub wipers: &'a WiperSystem,
    pub glass_uv_m: [f64; 2],
    /// The ray's incidence and plane of incidence (incidence 0: no
    /// foreshortening).
    pub view: ObliqueView,
    pub pupil_m: f64,
    /// Samples per side of the whole-pupil level.
    pub core_n: usize,
    /// Samples per side of the drawn grid.
    pub n: usize,
    pub reach_rad: f64,
    /// Eye to glass where each band of angles is taken from its glass (0:
    /// every angle from the footprint).
    pub observer_distance_m: f64,
    pub pupil_diffraction: bool,
    pub eye: Option<Eye>,
    /// Wavelengths over 380–780 nm (1: monochrome at the helium d-line).
    pub spectral_samples: u32,
    pub spectrum: SourceSpectrumKind,
}

/// The optics crate's settings of `w`'s PSF, and its band in colour.
pub(crate) fn settings(w: &WideGlare) -> Result<(MultiScale, Option<Band>), OpticsError> {
    let band =
        (w.spectral_samples > 1).then(|| Band::try_new(380e-9, 780e-9, w.spectral_samples as usize)).transpose()?;
    let ms = MultiScale {
        pupil_m: w.pupil_m,
        // The core needs a quarter of its Nyquist angle only; the rows hold
        // the rest (docs/ACCURACY.md: a 128² core for a 256² grid costs
        // 1.9× the 256² single window, and 256² changes nothing measured).
        core_n: w.core_n,
        reach_rad: w.reach_rad,
        out_n: w.n,
        pupil_diffraction: w.pupil_diffraction,
        observer_distance_m: w.observer_distance_m,
        // In colour, the far field at the shortest wavelength: every longer
        // one is the same pattern shrunk, inside the grid.
        wavelength_m: band.as_ref().map_or(HELIUM_D_M, |b| b.start_m()),
        ..MultiScale::DEFAULT
    };
    Ok((ms, band))
}

/// The PSF (see the module docs).
pub(crate) fn run(w: &WideGlare) -> Result<GlarePsf, OpticsError> {
    let n = w.n;
    let (ms, band) = settings(w)?;
    let grid = multiscale_psf(w.wipers, w.glass_uv_m, &ms)?;
    // Tristimulus density per channel: Y alone when monochrome.
    let (channels, source_xyz) = match &band {
        None => (vec![grid.psf_sr.clone()], [1.0, 1.0, 1.0]),
        Some(band) => rescaled_xyz(&grid, band, ms.wavelength_m, w.spectrum),
    };
    let mut views = Vec::with_capacity(channels.len());
    let mut pitch = grid.angular_pitch_rad;
    for c in &channels {
        let (v, p) = foreshorten_glare(c, n, grid.angular_pitch_rad, w.view)?;
        views.push(v);
        pitch = p;
    }
    let mut core = grid.core_fraction;
    if let Some(eye) = &w.eye {
        // The eye scatters the light that reaches it (the glass's
        // transmitted fraction) in the source's colour, from 0.1° (the
        // equation's range) out; what it scatters leaves the direct image.
        let c = (n / 2) as f64;
        let mut added = 0.0;
        for k in 0..n * n {
            // As in edge_over_peak: the sum of squares of integers is exact.
            let (dy, dx) = ((k / n) as f64 - c, (k % n) as f64 - c);
            let theta = (dy * dy + dx * dx).sqrt() * pitch;
            if theta.to_degrees() >= 0.1 && theta <= pitch * c {
                let v = eye.psf_sr(theta.to_degrees()).unwrap_or(0.0) * grid.transmitted_fraction;
                // Monochrome: one channel, source_xyz = 1.
                for (ch, view) in views.iter_mut().enumerate() {
                    view[k] += v * source_xyz[ch];
                }
                added += v * pitch * pitch;
            }
        }
        core = (core - added).max(0.0);
    }
    let y = if views.len() == 1 { 0 } else { 1 };
    let omega = pitch * pitch;
    let mut energy: Vec<f64> = views[y].iter().map(|d| d * omega).collect();
    let centre = (n / 2) * n + n / 2;
    energy[centre] = core;
    let total: f64 = energy.iter().sum();
    let intensity = unit_sum(&energy.iter().map(|v| *v as f32).collect::<Vec<_>>());
    let rgb = (views.len() == 3).then(|| {
        let scale = if total > 0.0 { omega / total } else { 0.0 };
        (0..n * n)
            .map(|k| {
                let xyz = if k == centre {
                    [core * source_xyz[0] / omega, core / omega, core * source_xyz[2] / omega]
                } else {
                    [views[0][k], views[1][k], views[2][k]]
                };
                xyz_to_linear_rec709(xyz).map(|c| (c * scale) as f32)
            })
            .collect()
    });
    let psf = GlarePsf::new(n, pitch, intensity, rgb, total as f32);
    Ok(GlarePsf {
        core_half_width: 0,
        edge_taper: false,
        edge_over_peak: edge_over_peak(&grid),
        ffts: grid.ffts,
        ..psf
    })
}

/// The brightest glare in the outer tenth of the reach over the brightest
/// glare (the centre, the core, is 0 already), on the glass's grid.
fn edge_over_peak(grid: &GlareGrid) -> f32 {
    let (n, c) = (grid.n, (grid.n / 2) as f64);
    let (mut edge, mut peak) = (0.0f64, 0.0f64);
    for (k, v) in grid.psf_sr.iter().enumerate() {
        // Integer offsets: the sum of squares is exact, so sqrt is the
        // distance correctly rounded. With f64::hypot, a C library call, the
        // loop took 0.60 ms at 256², against 0.21 ms so.
        let (dy, dx) = ((k / n) as f64 - c, (k % n) as f64 - c);
        let r = (dy * dy + dx * dx).sqrt() / c;
        peak = peak.max(*v);
        if (0.9..=1.0).contains(&r) {
            edge = edge.max(*v);
        }
    }
    if peak > 0.0 { (edge / peak) as f32 } else { 0.0 }
}

/// The XYZ densities of a far-field grid computed at `base_m`, and the
/// source's own XYZ (Y = 1): one rescaled copy of the grid per wavelength,
/// weighted by the source × colour-matching functions
/// (`windshield_optics::spectral::rescale`).
fn rescaled_xyz(grid: &GlareGrid, band: &Band, base_m: f64, spectrum: SourceSpectrumKind) -> (Vec<Vec<f64>>, [f64; 3]) {
    let (xyz, total) = rescaled_xyz_of(&grid.psf_sr, grid.n, base_m, &colour_weights(band, spectrum));
    (xyz.into(), total)
}

/// Each wavelength of `band` with its X, Y, Z weights for `spectrum`'s source.
pub(crate) fn colour_weights(band: &Band, spectrum: SourceSpectrumKind) -> Vec<(f64, [f64; 3])> {
    xyz_weights(band, &spectrum.spectrum())
}
