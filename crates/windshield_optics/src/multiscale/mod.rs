//! Glare as wide as the residue scatters, at a cost that does not grow
//! with the reach: a multi-scale far-field PSF.
//!
//! A PSF from an N² patch of side D reaches only ±λ/(2Δx), Δx = D/N, and
//! widening it by refining Δx over the whole pupil costs (D/Δx)² samples.
//! The light far from the source, though, is smooth at the scale of a
//! screen pixel once the speckle of a coherent point is averaged away (a
//! headlight is extended and incoherent), so it needs only a coarse
//! angular resolution. The PSF is therefore built from levels:
//!
//! - **Level 0**: the whole pupil at `core_n`² samples, its intensity
//!   |FFT|² (J. W. Goodman, *Introduction to Fourier Optics*, 3rd ed.,
//!   §4.3: the far field, which an eye or camera focused at infinity
//!   images), for the direct image (the core) and the fine streaks near it,
//!   used out to half its Nyquist angle.
//! - **Levels 1…L**: sub-patches of `sub_n`² samples at ever finer pitch,
//!   each used over one band of angles out to half its own Nyquist angle;
//!   their mean-removed, Hann-windowed periodograms are averaged (the
//!   estimator of P. D. Welch, IEEE Trans. Audio Electroacoust. 15:70,
//!   1967).
//! - **Streak rows** replace levels 1…L where the sampler names the
//!   directions its residue is streaked across (wiper arcs): rows of the
//!   pupil's chord along each direction at the reach's pitch, D/rows apart,
//!   transformed in 2-D. The residue's wide-angle light lies within a
//!   fraction of a degree of the streak's line (1.5 % of it beyond 0.05° on
//!   the built-in patch), which the rows hold without aliasing, and they
//!   cover the whole pupil's width at every angle, as one patch does.
//!
//! The mean field (the clean pupil) is removed: the glare is the light
//! the residue scatters. With [`MultiScale::pupil_diffraction`] the clean
//! pupil's Airy pattern is kept, and beyond level 0 its ring-averaged tail
//! `4/(πx³)·A/λ²` (x = πDθ/λ; Born & Wolf, *Principles of Optics*, 7th ed.,
//! §8.5.2) is added analytically: the windowed sub-patches and rows do not
//! see the pupil's edge.
//!
//! The levels are joined by weights that sum to one at every angle (a
//! smoothstep over the outer 30 % of each level's band; a level's weight
//! is the rise of its inner blend less that of its outer one, so that they
//! telescope to one even where a band is narrower than its blends), so the
//! energy is kept and no seam shows. Each patch is sampled with the tent
//! filter of [`crate::wiper::patch`], whose known damping sinc⁴(θΔx/λ) is
//! divided out inside the band used.
//!
//! **The focused observer.** A plane-wave component leaving the glass at
//! angle θ travels d·θ sideways on its way to the eye d behind it, so the
//! light seen at θ from the source left the glass d·θ from the pupil's
//! footprint, in the direction of θ (the eye, looking that way, looks
//! through that point). With `observer_distance_m` = d > 0 each level's
//! sub-patches sit on the ring of glass its band of angles comes from,
//! each weighted towards the directions that look through it; with 0 they
//! all lie inside the pupil's footprint (the PSF of that one patch).
//!
//! Conventions: the output grid is `out_n`² samples, index ⌊n/2⌋ the
//! source's direction, rows running down the patch (−v) and columns along
//! +u, as the patch itself ([`crate::grid`]); angles small (a sample covers
//! Δθ² sr). [`GlareGrid::psf_sr`] is the glare in sr⁻¹ with the core left
//! out; with [`GlareGrid::core_fraction`] it integrates to the fraction of
//! the light the pupil passes (less what scatters beyond the reach).

mod angular_grid;
mod sampler;
mod streak_rows;

pub use angular_grid::BLEND_START;
pub use sampler::PatchSampler;

use crate::error::{OpticsError, in_range};
use crate::fft2::Fft2;
use crate::masks::disc;
use crate::wiper::patch::{PatchSampling, tent_transfer};
use angular_grid::{clear_beyond_reach, level_weight, signed, splat};
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use streak_rows::{LineGeometry, RowSampling, line_level, smooth_length};

/// The knobs of a multi-scale PSF. Every one is measured in the accuracy
/// sweep (`windshield-optics accuracy`): error on the glare as drawn
/// against time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiScale {
    /// Entrance-pupil diameter, metres (0.5–10 mm).
    pub pupil_m: f64,
    /// Samples per side of level 0, the whole pupil (power of two, 32–2048).
    pub core_n: usize,
    /// Half-width of the glare computed, radians (0.05°–20°): nothing is
    /// drawn beyond it.
    pub reach_rad: f64,
    /// Samples per side of the output grid (power of two, 32–2048).
    pub out_n: usize,
    /// Samples per side of a sub-patch (power of two, 16–512).
    pub sub_n: usize,
    /// Sub-patches averaged per level (1–256).
    pub sub_patches: usize,
    /// Largest ratio of one level's outer angle to the previous one's
    /// (1.5–8); the levels are spaced evenly in log θ.
    pub level_ratio: f64,
    /// Rows of the streak sampling (0: never; 2–256): across the pupil,
    /// D/rows apart, each the pupil's chord along the arcs' normal at the
    /// pitch of the reach. Where the sampler names streak directions, these
    /// replace the sub-patch levels (see the module docs).
    pub line_rows: usize,
    /// Whether the clean pupil's own diffraction (its Airy pattern, from
    /// its hard edge) is part of the glare. Off, the glare is the light the
    /// residue scatters, which is what the glass adds; an eye's pupil is
    /// part of the eye's own straylight ([`crate::straylight::Eye`]), a
    /// camera's aperture of the camera's PSF (on for one).
    pub pupil_diffraction: bool,
    /// Eye (or camera) to glass, metres: where each band of angles is
    /// taken from (see the module docs); 0 takes every band from the
    /// pupil's own footprint. 0–3.
    pub observer_distance_m: f64,
    /// Wavelength, metres (200 nm–2 µm).
    pub wavelength_m: f64,
}

/// Fraction of a level's Nyquist angle it is used to: the tent's damping
/// there is sinc⁴(¼) = 0.66, divided out, and light aliased from beyond
/// 1.5× the Nyquist angle is damped by sinc⁴(¾) = 0.008 before it folds in.
const BAND_FRACTION: f64 = 0.5;

/// Fraction of the streak rows' Nyquist angle the reach is set at: the
/// residue holds next to no light beyond the reach (0.1 % beyond 3.3° on
/// the built-in patch), so little folds back from beyond it, and the tent's
/// sinc⁴(0.35) = 0.45 there is divided out.
const LINE_BAND_FRACTION: f64 = 0.5;

/// Fraction of level 0's Nyquist angle it is used to: less than the other
/// levels', because its pupil's area-weighted edge damps the pupil's own
/// diffraction by a box (sinc²) while the residue's tent damps by sinc⁴,
/// and one division cannot undo both (measured on the built-in patch: used
/// to 0.5 its glare was 9 % high at 0.2–0.28°, to 0.25 4 %).
const CORE_BAND_FRACTION: f64 = 0.25;

/// Half-width of the core at level 0, samples (±2.5 λ/D: the Airy disc and
/// its first ring, the direct image the scene draws itself).
pub const CORE_HALF_WIDTH: usize = 2;

impl MultiScale {
    /// The plugin's default: a 6 mm pupil at 128² (its core, to 0.09°), 6.4°
    /// of reach on a 256² grid (the built-in patch scatters 99.5 % of its light beyond 0.1°
    /// within 2.2°, 99.9 % within 3.3°; there its glare has fallen to
    /// about 10⁻⁶ of its level at 0.2°), 16 streak rows, for unstreaked
    /// samplers 16 sub-patches of 64² per level, every angle from the
    /// pupil's footprint, the pupil's own diffraction not drawn.
    pub const DEFAULT: Self = Self {
        pupil_m: 6e-3,
        core_n: 128,
        reach_rad: 0.111_701_07,
        out_n: 256,
        sub_n: 64,
        sub_patches: 16,
        level_ratio: 2.0,
        line_rows: 16,
        pupil_diffraction: false,
        observer_distance_m: 0.0,
        wavelength_m: crate::HELIUM_D_M,
    };

    /// Checks every field; the error names it and its range.
    pub fn validate(&self) -> Result<Self, OpticsError> {
        let pow2 = |name: &'static str, v: usize, lo: usize, hi: usize, valid: &'static str| {
            if v.is_power_of_two() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(OpticsError::BadSize { name, value: v, valid })
            }
        };
        in_range("pupil_m", self.pupil_m, 0.5e-3, 10e-3, "between 0.5 and 10 mm")?;
        pow2("core_n", self.core_n, 32, 2048, "a power of two between 32 and 2048")?;
        in_range("reach_rad", self.reach_rad, 0.05f64.to_radians(), 20f64.to_radians(), "between 0.05 and 20 degrees")?;
        pow2("out_n", self.out_n, 32, 2048, "a power of two between 32 and 2048")?;
        pow2("sub_n", self.sub_n, 16, 512, "a power of two between 16 and 512")?;
        if !(1..=256).contains(&self.sub_patches) {
            return Err(OpticsError::BadSize {
                name: "sub_patches",
                value: self.sub_patches,
                valid: "between 1 and 256",
            });
        }
        if self.line_rows == 1 || self.line_rows > 256 {
            return Err(OpticsError::BadSize {
                name: "line_rows",
                value: self.line_rows,
                valid: "0 or between 2 and 256",
            });
        }
        in_range("level_ratio", self.level_ratio, 1.5, 8.0, "between 1.5 and 8")?;
        in_range("observer_distance_m", self.observer_distance_m, 0.0, 3.0, "between 0 and 3 m")?;
        in_range("wavelength_m", self.wavelength_m, 200e-9, 2e-6, "between 200 nm and 2 µm")?;
        Ok(*self)
    }

    /// The outer angle of each level, radians: level 0's is half its
    /// Nyquist angle, the last one's the reach (none past level 0 when
    /// level 0 already holds the reach).
    pub fn level_edges_rad(&self) -> Vec<f64> {
        let u0 = CORE_BAND_FRACTION * self.wavelength_m * self.core_n as f64 / (2.0 * self.pupil_m);
        if u0 >= self.reach_rad {
            return vec![self.reach_rad];
        }
        let levels = ((self.reach_rad / u0).ln() / self.level_ratio.ln()).ceil().max(1.0) as usize;
        let ratio = (self.reach_rad / u0).powf(1.0 / levels as f64);
        // The last edge is the reach itself, not u0·ratio^L rounded: the
        // last level's weight ends there, as the grid's clearing does.
        (0..=levels).map(|l| if l == levels { self.reach_rad } else { u0 * ratio.powi(l as i32) }).collect()
    }

    /// How the streak rows of a level whose outer angle is `outer_rad` are
    /// sampled: (pitch along a row, metres; samples per row, even and with
    /// no prime factor but 2, 3 and 5; distance between rows, metres). A
    /// row spans the pupil with a sample to spare at each end.
    pub fn streak_row_sampling(&self, outer_rad: f64) -> (f64, usize, f64) {
        let dx = LINE_BAND_FRACTION * self.wavelength_m / (2.0 * outer_rad);
        let m = smooth_length((self.pupil_m / dx).ceil() as usize + 2);
        (dx, m, self.pupil_m / self.line_rows.max(1) as f64)
    }

    /// How the streak level `g` samples its rows: at the pitch of its
    /// outer edge, as [`Self::streak_row_sampling`].
    fn rows_for(&self, g: &LineGeometry) -> RowSampling {
        let (dx_m, m, dy_m) = self.streak_row_sampling(g.edges[g.level]);
        RowSampling { wavelength_m: self.wavelength_m, pupil_m: self.pupil_m, dx_m, m, dy_m, rows: self.line_rows }
    }

    /// The squares of glass [`multiscale_psf`] averages where no blade
    /// streaked it (levels 1…L of the module docs; none when level 0 holds
    /// the reach): each one's centre, glass metres (a sampler moves one off
    /// its glass onto it), and side, metres, of `sub_n`² samples each.
    pub fn sub_patch_squares(&self, center_m: [f64; 2]) -> Vec<([f64; 2], f64)> {
        self.sub_patch_levels(center_m)
            .into_iter()
            .flat_map(|level| level.patches.into_iter().map(move |(c, _)| (c, level.size_m)))
            .collect()
    }

    /// Levels 1…L of the sub-patches [`multiscale_psf`] averages where no
    /// blade streaked the glass around `center_m` (none when level 0 holds
    /// the reach), in order: what the GPU's passes take to compute the same
    /// PSF.
    pub fn sub_patch_levels(&self, center_m: [f64; 2]) -> Vec<SubPatchLevel> {
        let edges = self.level_edges_rad();
        (1..edges.len())
            .map(|l| {
                let (pitch_m, size_m, patches) = level_sub_patches(self, &edges, center_m, l);
                SubPatchLevel { pitch_m, size_m, patches }
            })
            .collect()
    }

    /// The von Mises concentration κ by which the focused observer weights
    /// the sub-patches towards the directions that look through them, the
    /// weight `exp(κ(cos(φ − a) − 1))` for a sub-patch looking along `a`
    /// and an angle towards φ (see the module docs); None without an
    /// observer distance (a plain mean).
    pub fn sub_patch_concentration(&self) -> Option<f64> {
        (self.observer_distance_m > 0.0).then(|| azimuth_concentration(self.sub_patches))
    }

    /// Samples the PSF takes from the glass (its cost, with the FFTs).
    pub fn samples(&self) -> usize {
        self.core_n * self.core_n + (self.level_edges_rad().len() - 1) * self.sub_patches * self.sub_n * self.sub_n
    }
}

/// A glare PSF on a uniform angular grid (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct GlareGrid {
    /// Samples per side.
    pub n: usize,
    /// Angular pitch, radians; the grid spans ±reach.
    pub angular_pitch_rad: f64,
    /// Glare per steradian of the light reaching the pupil, core excluded
    /// (0 at the centre sample and beyond the reach).
    pub psf_sr: Vec<f64>,
    /// Fraction of the incident light not in the glare: the direct image
    /// (the core), with the pupil's own diffraction when that is not drawn
    /// and the little beyond the reach (transmitted − glare).
    pub core_fraction: f64,
    /// Fraction of the incident light the pupil's patch passes (Σ|t|²
    /// over the pupil's area).
    pub transmitted_fraction: f64,
    /// 2-D FFTs taken.
    pub ffts: usize,
    /// Glass samples taken.
    pub samples: usize,
}

impl GlareGrid {
    /// Glare energy in the grid (fraction of the incident light).
    pub fn glare_fraction(&self) -> f64 {
        self.psf_sr.iter().sum::<f64>() * self.angular_pitch_rad.powi(2)
    }
}

/// One level of the averaged sub-patches ([`MultiScale::sub_patch_levels`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SubPatchLevel {
    /// Sample pitch, metres: a quarter of the wavelength over the level's
    /// outer angle, so that its band ends at half its Nyquist angle.
    pub pitch_m: f64,
    /// Side of each sub-patch, metres (`sub_n` samples).
    pub size_m: f64,
    /// Each sub-patch's centre (glass metres, before the sampler moves it
    /// onto its glass) and the azimuth (radians, on the glass from +u
    /// towards +v) it looks towards.
    pub patches: Vec<([f64; 2], f64)>,
}

/// One level's density on its own DFT grid (natural order), sr⁻¹.
struct Level {
    n: usize,
    pitch_rad: f64,
    density: Vec<f64>,
}

impl Level {
    /// Density at angle (row, col) radians, bilinear, 0 outside.
    fn at(&self, ty: f64, tx: f64) -> f64 {
        let n = self.n as isize;
        let (fy, fx) = (ty / self.pitch_rad, tx / self.pitch_rad);
        let (y0, x0) = (fy.floor(), fx.floor());
        let (wy, wx) = (fy - y0, fx - x0);
        let half = n / 2;
        let get = |y: isize, x: isize| {
            if y < -half || y >= half || x < -half || x >= half {
                0.0
            } else {
                self.density[(y.rem_euclid(n) * n + x.rem_euclid(n)) as usize]
            }
        };
        let (y0, x0) = (y0 as isize, x0 as isize);
        (get(y0, x0) * (1.0 - wx) + get(y0, x0 + 1) * wx) * (1.0 - wy)
            + (get(y0 + 1, x0) * (1.0 - wx) + get(y0 + 1, x0 + 1) * wx) * wy
    }
}

/// The multi-scale PSF of the glass around `center_m` (see the module docs).
pub fn multiscale_psf<S: PatchSampler + ?Sized>(
    glass: &S,
    center_m: [f64; 2],
    ms: &MultiScale,
) -> Result<GlareGrid, OpticsError> {
    let ms = ms.validate()?;
    let lambda = ms.wavelength_m;
    let edges = ms.level_edges_rad();
    let out_n = ms.out_n;
    let out_pitch = 2.0 * ms.reach_rad / out_n as f64;
    let out_omega = out_pitch * out_pitch;
    let oc = (out_n / 2) as f64;
    let mut out = vec![0.0f64; out_n * out_n];

    // Level 0: the whole pupil.
    let n0 = ms.core_n;
    let dx0 = ms.pupil_m / n0 as f64;
    let t = glass.sample(center_m, ms.pupil_m, n0, PatchSampling::Tent)?;
    let pupil = pupil_disc(n0);
    let pupil_area: f64 = pupil.iter().map(|p| p * p).sum();
    let mut buf: Vec<Complex<f64>> = t.iter().zip(pupil.iter()).map(|(t, p)| t * *p).collect();
    let passed: f64 = buf.iter().map(|z| z.norm_sqr()).sum();
    let transmitted_fraction = passed / pupil_area;
    let mean_field = buf.iter().zip(pupil.iter()).map(|(z, p)| z * *p).sum::<Complex<f64>>() / pupil_area;
    if !ms.pupil_diffraction {
        // The residue's light alone: the mean field (the clean pupil's own
        // diffraction) removed.
        buf.iter_mut().zip(pupil.iter()).for_each(|(z, p)| *z -= mean_field * *p);
    }
    Fft2::<f64>::new(n0).forward(&mut buf);
    let pitch0 = lambda / ms.pupil_m;
    let norm0 = 1.0 / ((n0 * n0) as f64 * pupil_area * pitch0 * pitch0);
    for (k, z) in buf.iter().enumerate() {
        let (my, mx) = (signed(k / n0, n0), signed(k % n0, n0));
        let density = z.norm_sqr() * norm0;
        if my.abs() <= CORE_HALF_WIDTH as f64 && mx.abs() <= CORE_HALF_WIDTH as f64 {
            continue;
        }
        let (ty, tx) = (my * pitch0, mx * pitch0);
        let theta = (ty * ty + tx * tx).sqrt();
        let w = level_weight(&edges, 0, theta);
        if w == 0.0 {
            continue;
        }
        let energy = w * density / tent_transfer(theta / lambda, dx0) * pitch0 * pitch0;
        splat(&mut out, out_n, (ty / out_pitch + oc, tx / out_pitch + oc), energy / out_omega);
    }

    let mut ffts = 1;
    let mut samples = n0 * n0;
    let airy_peak_sr = std::f64::consts::PI * ms.pupil_m * ms.pupil_m / (4.0 * lambda * lambda);
    let coherent = if ms.pupil_diffraction { mean_field.norm_sqr() } else { 0.0 };
    let airy_tail = |theta: f64| {
        let x = std::f64::consts::PI * ms.pupil_m * theta / lambda;
        coherent * airy_peak_sr * 4.0 / (std::f64::consts::PI * x * x * x)
    };

    // Streaked glass: the rows along each streak direction hold every angle
    // from level 0's edge to the reach.
    let directions = if ms.line_rows > 0 && edges.len() > 1 { glass.streak_directions(center_m) } else { Vec::new() };
    if !directions.is_empty() {
        let band = [edges[0], ms.reach_rad];
        for along in &directions {
            if ms.observer_distance_m == 0.0 {
                // Every angle from the pupil's footprint: one set of rows.
                let geometry = LineGeometry {
                    center_m,
                    along: *along,
                    out_n,
                    out_pitch,
                    edges: band.to_vec(),
                    level: 1,
                    side: None,
                };
                samples += line_level(glass, &ms.rows_for(&geometry), Some(mean_field), &geometry, &mut out)?;
                ffts += 1;
                continue;
            }
            // The focused observer: each band of `edges` on each side of the
            // source from the glass d·θ_mid away along the streak, at that
            // band's own pitch.
            for l in 1..edges.len() {
                let theta_mid = (BLEND_START * edges[l - 1] * edges[l]).sqrt();
                for side in [1.0, -1.0] {
                    let offset = side * ms.observer_distance_m * theta_mid;
                    let c = [center_m[0] + offset * along[0], center_m[1] + offset * along[1]];
                    let geometry = LineGeometry {
                        center_m: c,
                        along: *along,
                        out_n,
                        out_pitch,
                        edges: edges.clone(),
                        level: l,
                        side: Some(side),
                    };
                    samples += line_level(glass, &ms.rows_for(&geometry), None, &geometry, &mut out)?;
                    ffts += 1;
                }
            }
        }
        // The clean pupil's Airy tail, where it is drawn.
        if coherent > 0.0 {
            out.par_chunks_mut(out_n).enumerate().for_each(|(i, row)| {
                for (j, o) in row.iter_mut().enumerate() {
                    let (ty, tx) = ((i as f64 - oc) * out_pitch, (j as f64 - oc) * out_pitch);
                    let theta = (ty * ty + tx * tx).sqrt();
                    let w = level_weight(&band, 1, theta);
                    if w > 0.0 {
                        *o += w * airy_tail(theta);
                    }
                }
            });
        }
    }

    // Levels 1…L elsewhere: averaged sub-patches, each band from where its
    // light leaves.
    let sub_levels = if directions.is_empty() { ms.sub_patch_levels(center_m) } else { Vec::new() };
    let spread = ms.sub_patch_concentration();
    for (l, level) in (1..).zip(&sub_levels) {
        let m = ms.sub_n;
        let (dx, size, centres) = (level.pitch_m, level.size_m, &level.patches);
        let levels: Vec<Result<(Level, f64), OpticsError>> =
            centres.par_iter().map(|&(c, _)| sub_patch_level(glass, c, size, m, dx, lambda)).collect();
        let mut parts = Vec::with_capacity(levels.len());
        for r in levels {
            parts.push(r?);
        }
        ffts += parts.len();
        samples += parts.len() * m * m;
        let azimuths: Vec<f64> = centres.iter().map(|c| c.1).collect();
        out.par_chunks_mut(out_n).enumerate().for_each(|(i, row)| {
            for (j, o) in row.iter_mut().enumerate() {
                let (ty, tx) = ((i as f64 - oc) * out_pitch, (j as f64 - oc) * out_pitch);
                let theta = (ty * ty + tx * tx).sqrt();
                let w = level_weight(&edges, l, theta);
                if w == 0.0 || theta == 0.0 {
                    continue;
                }
                let diffuse = match spread {
                    None => parts.iter().map(|(p, _)| p.at(ty, tx)).sum::<f64>() / parts.len() as f64,
                    Some(kappa) => {
                        // Direction on the glass of this angle: (u, v) = (col, −row).
                        let phi = (-ty).atan2(tx);
                        let (mut sum, mut wsum) = (0.0, 0.0);
                        for ((p, _), a) in parts.iter().zip(&azimuths) {
                            let wk = (kappa * ((phi - a).cos() - 1.0)).exp();
                            sum += wk * p.at(ty, tx);
                            wsum += wk;
                        }
                        sum / wsum
                    }
                };
                *o += w * (diffuse + airy_tail(theta));
            }
        });
    }
    // Nothing beyond the reach, and the centre sample is the core's.
    clear_beyond_reach(&mut out, out_n, out_pitch, ms.reach_rad);
    let c = out_n / 2;
    out[c * out_n + c] = 0.0;
    // The core is all the light not drawn: the direct image, with the
    // clean pupil's diffraction unless that is drawn, and what lies beyond
    // the reach.
    let glare: f64 = out.iter().sum::<f64>() * out_omega;
    let core_fraction = (transmitted_fraction - glare).max(0.0);
    Ok(GlareGrid {
        n: out_n,
        angular_pitch_rad: out_pitch,
        psf_sr: out,
        core_fraction,
        transmitted_fraction,
        ffts,
        samples,
    })
}

/// Level `l`'s sub-patches (see the module docs): their pitch and side,
/// metres, and each one's centre (glass metres, before the sampler moves it
/// onto its glass) with the azimuth it looks towards.
fn level_sub_patches(ms: &MultiScale, edges: &[f64], center_m: [f64; 2], l: usize) -> (f64, f64, Vec<([f64; 2], f64)>) {
    let dx = BAND_FRACTION * ms.wavelength_m / (2.0 * edges[l]);
    let size = ms.sub_n as f64 * dx;
    let theta_mid = (edges[l - 1] * BLEND_START * edges[l]).sqrt();
    (dx, size, sub_patch_centres(ms, center_m, size, theta_mid, l))
}

/// The von Mises concentration that spreads `count` sub-patches' azimuths
/// so that about three share each direction.
fn azimuth_concentration(count: usize) -> f64 {
    let spacing = std::f64::consts::TAU / count as f64;
    1.0 / (1.5 * spacing).powi(2)
}

/// Where level `level`'s sub-patches sit on the glass, with the azimuth
/// (on the glass, from +u towards +v) each looks towards. Without an
/// observer distance: a sunflower spiral (H. Vogel, Math. Biosci. 44:179,
/// 1979) filling the pupil's footprint, so that the average is that of the
/// one patch. With it: evenly around the ring `d·θ_mid` the level's light
/// leaves from, the first turned by the golden angle per level.
fn sub_patch_centres(
    ms: &MultiScale,
    center: [f64; 2],
    size: f64,
    theta_mid: f64,
    level: usize,
) -> Vec<([f64; 2], f64)> {
    let k = ms.sub_patches;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    if ms.observer_distance_m == 0.0 {
        let r_max = (0.5 * ms.pupil_m - 0.5 * size).max(0.0);
        return (0..k)
            .map(|i| {
                let r = r_max * ((i as f64 + 0.5) / k as f64).sqrt();
                let a = i as f64 * golden + level as f64;
                ([center[0] + r * a.cos(), center[1] + r * a.sin()], a)
            })
            .collect();
    }
    let r = ms.observer_distance_m * theta_mid;
    (0..k)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / k as f64 + level as f64 * golden;
            ([center[0] + r * a.cos(), center[1] + r * a.sin()], a)
        })
        .collect()
}

/// One sub-patch's diffuse density (mean removed, Hann window, the tent
/// undone), sr⁻¹ per unit incident light, on its DFT grid.
fn sub_patch_level<S: PatchSampler + ?Sized>(
    glass: &S,
    center: [f64; 2],
    size: f64,
    m: usize,
    dx: f64,
    lambda: f64,
) -> Result<(Level, f64), OpticsError> {
    let t = glass.sample(center, size, m, PatchSampling::Tent)?;
    let hann: Vec<f64> = (0..m).map(|j| (std::f64::consts::PI * (j as f64 + 0.5) / m as f64).sin().powi(2)).collect();
    let w = |k: usize| hann[k / m] * hann[k % m];
    let (mut wsum, mut w2sum, mut mean) = (0.0, 0.0, Complex::new(0.0, 0.0));
    for (k, z) in t.iter().enumerate() {
        let wk = w(k);
        wsum += wk;
        w2sum += wk * wk;
        mean += z * wk;
    }
    mean /= wsum;
    let mut buf: Vec<Complex<f64>> = t.iter().enumerate().map(|(k, z)| (z - mean) * w(k)).collect();
    Fft2::<f64>::new(m).forward(&mut buf);
    let pitch = lambda / size;
    let norm = 1.0 / ((m * m) as f64 * w2sum * pitch * pitch);
    let density = buf
        .iter()
        .enumerate()
        .map(|(k, z)| {
            let (my, mx) = (signed(k / m, m), signed(k % m, m));
            let theta = pitch * (my * my + mx * mx).sqrt();
            z.norm_sqr() * norm / tent_transfer(theta / lambda, dx)
        })
        .collect();
    Ok((Level { n: m, pitch_rad: pitch, density }, mean.norm_sqr()))
}

/// The area-weighted pupil disc of level 0, computed once per size (it is
/// the same for every PSF of that size).
fn pupil_disc(n: usize) -> std::sync::Arc<Vec<f64>> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    static DISCS: OnceLock<Mutex<HashMap<usize, Arc<Vec<f64>>>>> = OnceLock::new();
    let discs = DISCS.get_or_init(|| Mutex::new(HashMap::new()));
    let mut map = match discs.lock() {
        Ok(m) => m,
        Err(poisoned) => poisoned.into_inner(),
    };
    map.entry(n).or_insert_with(|| Arc::new(disc(n, n as f64, 2))).clone()
}
