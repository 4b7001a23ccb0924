//! Streak rows: where the residue is streaked across known directions
//! (wiper arcs), rows of the pupil's chord along each direction at the
//! reach's pitch, D/rows apart, transformed in 2-D and splatted onto the
//! output grid (see the parent module's docs).

use super::angular_grid::{level_weight, signed, splat};
use super::sampler::PatchSampler;
use crate::error::OpticsError;
use crate::wiper::patch::{SampleGrid, tent_transfer};
use rustfft::num_complex::Complex;

/// How a streak level samples its rows: `rows` rows `dy_m` apart across
/// the pupil (diameter `pupil_m`), each `m` samples `dx_m` apart along the
/// streak's normal, at `wavelength_m`.
#[derive(Debug, Clone, Copy)]
pub(super) struct RowSampling {
    pub(super) wavelength_m: f64,
    pub(super) pupil_m: f64,
    pub(super) dx_m: f64,
    pub(super) m: usize,
    pub(super) dy_m: f64,
    pub(super) rows: usize,
}

/// Where a streak level sits and what it fills.
pub(super) struct LineGeometry {
    /// The rows' centre on the glass, metres.
    pub(super) center_m: [f64; 2],
    /// The unit direction (glass u, v) the rows run along.
    pub(super) along: [f64; 2],
    /// Samples per side of the output grid, and their pitch in radians.
    pub(super) out_n: usize,
    pub(super) out_pitch: f64,
    /// The level edges it is weighted by, and its level among them.
    pub(super) edges: Vec<f64>,
    pub(super) level: usize,
    /// Only the half-plane of angles on this side along the streak (+1:
    /// towards `along`), for rows taken off the footprint.
    pub(super) side: Option<f64>,
}

/// A streak level along `g.along`: `sampling.rows` chords of a pupil-sized
/// disc sampled at half the Nyquist pitch of the level's outer angle, the
/// mean field removed (the pupil's `mean_field`, whose Airy tail is added
/// analytically, or the disc's own where it lies off the footprint),
/// transformed in 2-D (rows D/rows apart hold the light within
/// ±rows·λ/(2D) of the streak's line), the tent undone, splatted into
/// `out` with the level's weight. Returns the samples taken.
pub(super) fn line_level<S: PatchSampler + ?Sized>(
    glass: &S,
    sampling: &RowSampling,
    mean_field: Option<Complex<f64>>,
    g: &LineGeometry,
    out: &mut [f64],
) -> Result<usize, OpticsError> {
    let RowSampling { wavelength_m: lambda, pupil_m, dx_m: dx, m, dy_m: dy, rows: k } = *sampling;
    let grid =
        SampleGrid { center: g.center_m, along: g.along, pitch_along_m: dx, n_along: m, pitch_across_m: dy, rows: k };
    let t = glass.sample_rows(&grid)?;
    // The pupil's chord on each row, its ends weighted by the part of the
    // sample inside.
    let radius = 0.5 * pupil_m;
    let mut weights = Vec::with_capacity(t.len());
    for i in 0..k {
        let y = ((k / 2) as f64 - i as f64) * dy;
        let half = (radius * radius - y * y).max(0.0).sqrt();
        weights.extend((0..m).map(|j| {
            let x = (j as f64 - (m / 2) as f64) * dx;
            ((half - (x.abs() - 0.5 * dx)) / dx).clamp(0.0, 1.0)
        }));
    }
    let area_samples: f64 = weights.iter().sum();
    let area = area_samples * dx * dy;
    let mean = mean_field.unwrap_or_else(|| {
        t.iter().zip(&weights).map(|(z, w)| z * *w).sum::<Complex<f64>>() / area_samples.max(f64::MIN_POSITIVE)
    });
    let mut buf: Vec<Complex<f64>> = t.iter().zip(&weights).map(|(z, w)| (z - mean) * *w).collect();
    let (along, across) = with_planner(|p| (p.plan_fft_forward(m), p.plan_fft_forward(k)));
    let zero = Complex::new(0.0, 0.0);
    let mut scratch = vec![zero; along.get_inplace_scratch_len().max(across.get_inplace_scratch_len())];
    along.process_with_scratch(&mut buf, &mut scratch);
    let (pitch_r, pitch_t) = (lambda / (m as f64 * dx), lambda / (k as f64 * dy));
    // The level's weight is 0 from its outer edge on, and |θ| ≥ |θ_r|: the
    // columns beyond the edge (half of them: the rows are sampled at half
    // the Nyquist pitch of the edge) are dropped before they are
    // transformed across (with a margin far above the rounding of |θ|, so
    // that no column the weight keeps is dropped).
    let edge = g.edges[g.level] * (1.0 + 1e-12);
    let kept: Vec<usize> = (0..m)
        .filter(|&j| {
            let theta_r = signed(j, m) * pitch_r;
            theta_r.abs() <= edge && !g.side.is_some_and(|s| s * theta_r <= 0.0)
        })
        .collect();
    // The kept columns side by side, each transformed across the rows in
    // one call.
    let mut columns = Vec::with_capacity(kept.len() * k);
    for &j in &kept {
        columns.extend((0..k).map(|i| buf[i * m + j]));
    }
    across.process_with_scratch(&mut columns, &mut scratch);
    let rows = StreakRows {
        columns: &columns,
        kept: &kept,
        // The tent's transfer, a function of the column alone, tabulated.
        tent: kept.iter().map(|&j| tent_transfer(signed(j, m) * pitch_r / lambda, dx)).collect(),
        m,
        k,
        pitch_r,
        pitch_t,
    };
    splat_streak_rows(&rows, g, (dx * dy).powi(2) / (lambda * lambda * area), out);
    Ok(m * k)
}

/// A streak level's transform: the kept columns, each its `k` rows in
/// natural order.
struct StreakRows<'a> {
    columns: &'a [Complex<f64>],
    /// Column index (natural order, of `m`) of each kept column.
    kept: &'a [usize],
    /// The tent's transfer at each kept column.
    tent: Vec<f64>,
    m: usize,
    k: usize,
    /// Angular pitch along and across the rows, radians.
    pitch_r: f64,
    pitch_t: f64,
}

/// Splats a streak level's density into `out` (`norm` its periodogram's
/// scale), row by row: the order in which the samples are added fixes the
/// result's bits, and it is the order of the rows. The loop is compiled
/// for AVX2 too, and that copy chosen where the CPU has it: built for the
/// baseline target, each `floor` of a splat was a call into the C library.
/// No multiply-add is fused in either (Rust never contracts), so both give
/// the same bits.
fn splat_streak_rows(rows: &StreakRows, g: &LineGeometry, norm: f64, out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { splat_streak_rows_avx2(rows, g, norm, out) };
        return;
    }
    splat_streak_rows_body(rows, g, norm, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn splat_streak_rows_avx2(rows: &StreakRows, g: &LineGeometry, norm: f64, out: &mut [f64]) {
    splat_streak_rows_body(rows, g, norm, out);
}

#[inline(always)]
fn splat_streak_rows_body(rows: &StreakRows, g: &LineGeometry, norm: f64, out: &mut [f64]) {
    let scale = rows.pitch_r * rows.pitch_t / (g.out_pitch * g.out_pitch);
    let oc = (g.out_n / 2) as f64;
    let [a, b] = g.along;
    for i in 0..rows.k {
        let theta_t = signed(i, rows.k) * rows.pitch_t;
        for (c, &j) in rows.kept.iter().enumerate() {
            let theta_r = signed(j, rows.m) * rows.pitch_r;
            // Rows run towards −a⊥: a frequency along them points that way.
            let (u, v) = (theta_r * a + theta_t * b, theta_r * b - theta_t * a);
            let theta = (u * u + v * v).sqrt();
            let w = level_weight(&g.edges, g.level, theta);
            if w == 0.0 {
                continue;
            }
            let density = rows.columns[c * rows.k + i].norm_sqr() * norm / rows.tent[c];
            splat(out, g.out_n, (-v / g.out_pitch + oc, u / g.out_pitch + oc), w * density * scale);
        }
    }
}

/// Runs `f` with this thread's FFT planner: rustfft's planner keeps each
/// length's plan, so a thread plans a streak level's lengths once, not once
/// a PSF (a fresh planner took 0.11 ms to plan the default's 4608 and 16).
fn with_planner<R>(f: impl FnOnce(&mut rustfft::FftPlanner<f64>) -> R) -> R {
    use std::cell::RefCell;
    thread_local! {
        static PLANNER: RefCell<rustfft::FftPlanner<f64>> = RefCell::new(rustfft::FftPlanner::new());
    }
    PLANNER.with(|p| f(&mut p.borrow_mut()))
}

/// The least even length ≥ `n` whose only prime factors are 2, 3 and 5:
/// rustfft transforms those with its fast radices, where a length with a
/// large prime factor (3566 = 2·1783) falls back to Rader's algorithm and
/// its planning cost.
pub(super) fn smooth_length(n: usize) -> usize {
    (n.max(2)..)
        .find(|&m| {
            let mut r = m;
            for p in [2, 3, 5] {
                while r % p == 0 {
                    r /= p;
                }
            }
            r == 1 && m % 2 == 0
        })
        .unwrap_or(n)
}
