//! The multi-scale PSF's uniform (`MsParams`) from the optics crate's
//! settings, computed in f64 as the CPU's streak rows
//! (`multiscale::streak_rows::line_level`) and the plugin's eye term do, and
//! rounded once.

use super::params::{MAX_ROW_SETS, MsParams};
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::{BLEND_START, CORE_HALF_WIDTH, MultiScale};
use windshield_optics::straylight::Eye;

/// The eye's glare in `params` (see `MsParams`): the view's pitch, the
/// squared radius where 0.1° starts as the CPU's test of each sample finds
/// it, and the source's colour.
pub(super) fn add_eye(
    params: &mut MsParams,
    ms: &MultiScale,
    view: ObliqueView,
    eye: Eye,
    colour: Option<&[(f64, [f64; 3])]>,
) {
    let glass_pitch = 2.0 * ms.reach_rad / ms.out_n as f64;
    let pitch = if view.incidence_rad == 0.0 { glass_pitch } else { glass_pitch / view.incidence_rad.cos() };
    let c2 = (ms.out_n / 2).pow(2);
    let min_r2 = (0..=c2 + 1).find(|&r2| ((r2 as f64).sqrt() * pitch).to_degrees() >= 0.1).unwrap_or(c2 + 1);
    let xyz = colour.map_or([1.0; 3], |c| c.iter().fold([0.0; 3], |s, (_, w)| [s[0] + w[0], s[1] + w[1], s[2] + w[2]]));
    params.eye = 1;
    params.eye_age = (1.0 + (eye.age_years / 62.5).powi(4)) as f32;
    params.eye_pigment = eye.pigmentation as f32;
    params.view_pitch_deg = pitch.to_degrees() as f32;
    params.eye_min_r2 = min_r2 as u32;
    params.source_xyz = xyz.map(|v| v as f32);
}

/// One set of streak rows: its direction on the glass (u, v) and the side
/// of the source whose angles it holds along that direction (+1, −1; 0:
/// both, the rows from the pupil's footprint).
pub(super) type RowSet = ([f64; 2], f64);

/// A group of sets of streak rows sampled alike: `(dx, m, dy)` as
/// `MultiScale::streak_row_sampling` gives them, used over the band of
/// angles `band_rad` (inner, outer edge), `last` where the outer edge is
/// the reach.
pub(super) struct RowBand<'a> {
    pub sets: &'a [RowSet],
    pub sampling: (f64, usize, f64),
    pub band_rad: [f64; 2],
    pub last: bool,
}

/// The passes' uniform for level 0, the drawn grid and the view, computed
/// in f64 as the CPU's `multiscale_psf` does and rounded once; its rows'
/// fields are [`row_params`]'.
pub(super) fn ms_params(ms: &MultiScale, edges: &[f64], view: ObliqueView) -> MsParams {
    use std::f64::consts::PI;
    let lambda = ms.wavelength_m;
    let out_pitch = 2.0 * ms.reach_rad / ms.out_n as f64;
    let omega = out_pitch * out_pitch;
    let n0 = ms.core_n as f64;
    let airy_peak_sr = PI * ms.pupil_m * ms.pupil_m / (4.0 * lambda * lambda);
    let x_at_one = PI * ms.pupil_m * out_pitch / lambda;
    // Straight through the glass the foreshortening's map is the identity,
    // exactly, with the azimuth taken as 0.
    let (sa, ca) = if view.incidence_rad == 0.0 { (0.0, 1.0) } else { view.azimuth_rad.sin_cos() };
    MsParams {
        n0: ms.core_n as u32,
        out_n: ms.out_n as u32,
        remove_mean: u32::from(!ms.pupil_diffraction),
        // Beyond level 0 only: where it holds the reach, its own transform
        // holds the pupil's diffraction.
        airy_tail: u32::from(ms.pupil_diffraction && edges.len() > 1),
        level0_alone: u32::from(edges.len() == 1),
        core_half_width: CORE_HALF_WIDTH as u32,
        g0: (lambda / ms.pupil_m / out_pitch) as f32,
        c0: (1.0 / (n0 * n0 * omega)) as f32,
        e0: (edges[0] / out_pitch) as f32,
        blend_start: BLEND_START as f32,
        pi_over_n0: (PI / n0) as f32,
        airy_at_one: (airy_peak_sr * 4.0 / (PI * x_at_one.powi(3))) as f32,
        omega: omega as f32,
        cos_az: ca as f32,
        sin_az: sa as f32,
        squash: view.incidence_rad.cos() as f32,
        wavelengths: 0,
        source_xyz: [1.0; 3],
        ..MsParams::default()
    }
}

/// `params` with the rows of `band` (none where it holds no set), and each
/// row's half chord (whole samples and the fraction), computed in f64 as
/// the CPU's `line_level` does and rounded once.
pub(super) fn row_params(params: &MsParams, ms: &MultiScale, band: &RowBand) -> (MsParams, Vec<[f32; 2]>) {
    use std::f64::consts::PI;
    let lambda = ms.wavelength_m;
    let out_pitch = 2.0 * ms.reach_rad / ms.out_n as f64;
    let omega = out_pitch * out_pitch;
    let (dx, m, dy) = band.sampling;
    let k = if band.sets.is_empty() { 0 } else { ms.line_rows };
    // A row's chord of the pupil: weights h − |J| + ½ clamped to [0, 1],
    // h the half chord in samples, which sum to 2h for h ≥ ½ (and h + ½
    // below: the centre sample alone).
    let radius = 0.5 * ms.pupil_m;
    let mut row_half = Vec::with_capacity(k);
    let mut area_samples = 0.0;
    for i in 0..k {
        let y = ((k / 2) as f64 - i as f64) * dy;
        let h = (radius * radius - y * y).max(0.0).sqrt() / dx;
        area_samples += if h >= 0.5 { 2.0 * h } else { h + 0.5 };
        let whole = h.floor();
        row_half.push([whole as f32, (h - whole) as f32]);
    }
    let (pitch_r, pitch_t) = if k == 0 { (1.0, 1.0) } else { (lambda / (m as f64 * dx), lambda / (k as f64 * dy)) };
    let area = area_samples * dx * dy;
    let c_rows = if k == 0 { 0.0 } else { (dx * dy).powi(2) / (lambda * lambda * area) * pitch_r * pitch_t / omega };
    let mut dir = [[0.0f32; 4]; MAX_ROW_SETS];
    for (d, (a, side)) in dir.iter_mut().zip(band.sets) {
        *d = [a[0] as f32, a[1] as f32, *side as f32, 0.0];
    }
    let params = MsParams {
        m: if k == 0 { 0 } else { m as u32 },
        k: k as u32,
        dirs: band.sets.len() as u32,
        rho: (pitch_r / out_pitch) as f32,
        tau: (pitch_t / out_pitch) as f32,
        c_rows: c_rows as f32,
        // The CPU's margin: no column its weight keeps is skipped.
        edge_column: (band.band_rad[1] * (1.0 + 1e-12) / pitch_r) as f32,
        pi_over_m: if m == 0 || k == 0 { 0.0 } else { (PI / m as f64) as f32 },
        set_mean: u32::from(band.sets.iter().any(|(_, side)| *side != 0.0)),
        row_e_lo: (band.band_rad[0] / out_pitch) as f32,
        // The last band ends at the reach, half the drawn grid exactly.
        row_e_hi: if band.last { (ms.out_n / 2) as f32 } else { (band.band_rad[1] / out_pitch) as f32 },
        row_last: u32::from(band.last),
        dir,
        ..*params
    };
    (params, row_half)
}
