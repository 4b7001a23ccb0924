//! The direct Huygens–Fresnel integral (docs/PHYSICS.md §2, eq. 1–3): the slow,
//! accurate reference every fast path is checked against.
//!
//! `u2(X2) = 1/(jλ) Σ u1(X1)·exp(jkr)/r·cosθ·Δx1²`, `r = √(|X2−X1|² + d²)`,
//! `cosθ = d/r` (Goodman, *Introduction to Fourier Optics*, 3rd ed.,
//! eq. 4-9, the Rayleigh–Sommerfeld form with the obliquity factor), as a
//! midpoint sum over the input samples, in f64 whatever the storage type.
//! `k(r − d)` is evaluated as `k·s/(r + d)`, `s = |X2−X1|²`, so the large
//! common phase `kd` never enters the sum. Cost: N² outputs × (non-zero
//! inputs): opaque samples are skipped. Runs on rayon's current pool.

use crate::grid::{Field, Grid};
use crate::propagate::Propagation;
use crate::real::Real;
use rayon::prelude::*;
use rustfft::num_complex::Complex;

/// The field `u2` on `out_grid`, in √(W/m²) for a unit plane wave.
pub fn field<T: Real>(mask: &Field<T>, prop: Propagation, out_grid: Grid) -> Vec<Complex<f64>> {
    let mut out = vec![Complex::new(0.0, 0.0); out_grid.len()];
    accumulate(mask, prop, out_grid, |i, u| out[i] = u);
    out
}

/// Intensity `|u2|²` on `out_grid` into `out` (length `out_grid.len()`).
pub fn intensity_into<T: Real>(mask: &Field<T>, prop: Propagation, out_grid: Grid, out: &mut [T]) {
    let n2 = out_grid.n();
    let rows = rows_of(mask, prop, out_grid);
    out.par_chunks_mut(n2).enumerate().for_each(|(ky, row)| {
        let mut sums = vec![Complex::new(0.0f64, 0.0); n2];
        rows(ky, &mut sums);
        for (o, s) in row.iter_mut().zip(&sums) {
            *o = T::of_f64(s.norm_sqr());
        }
    });
}

fn accumulate<T: Real>(mask: &Field<T>, prop: Propagation, out_grid: Grid, mut put: impl FnMut(usize, Complex<f64>)) {
    let n2 = out_grid.n();
    let rows = rows_of(mask, prop, out_grid);
    let all: Vec<Vec<Complex<f64>>> = (0..n2)
        .into_par_iter()
        .map(|ky| {
            let mut sums = vec![Complex::new(0.0f64, 0.0); n2];
            rows(ky, &mut sums);
            sums
        })
        .collect();
    for (ky, row) in all.into_iter().enumerate() {
        for (kx, u) in row.into_iter().enumerate() {
            put(ky * n2 + kx, u);
        }
    }
}

/// Returns a function that fills output row `ky` with the field values.
fn rows_of<T: Real>(mask: &Field<T>, prop: Propagation, out_grid: Grid) -> impl Fn(usize, &mut [Complex<f64>]) + Sync {
    let input = mask.grid();
    let n1 = input.n();
    let n2 = out_grid.n();
    let (lambda, d) = (prop.wavelength_m(), prop.distance_m());
    // Non-zero samples only, grouped by input row.
    let sources: Vec<(usize, Vec<(usize, Complex<f64>)>)> = mask
        .data()
        .chunks_exact(n1)
        .enumerate()
        .filter_map(|(y, row)| {
            let v: Vec<_> = row
                .iter()
                .enumerate()
                .filter(|(_, z)| z.re != T::zero() || z.im != T::zero())
                .map(|(x, z)| (x, Complex::new(z.re.as_f64(), z.im.as_f64())))
                .collect();
            (!v.is_empty()).then_some((y, v))
        })
        .collect();
    // (x2 − x1)² per axis: N2 × N1 entries, shared by both axes (square grids).
    let diff2: Vec<f64> =
        (0..n2).flat_map(|k| (0..n1).map(move |i| (out_grid.coord_m(k) - input.coord_m(i)).powi(2))).collect();
    // 1/(jλ)·e^{jkd}·Δx1²: the constant in front of the sum.
    let kd_turns = (d / lambda).rem_euclid(1.0);
    let (s, c) = (2.0 * std::f64::consts::PI * kd_turns).sin_cos();
    let front = Complex::new(c, s) * Complex::new(0.0, -1.0 / lambda) * input.pitch_m().powi(2);
    move |ky: usize, sums: &mut [Complex<f64>]| {
        let dy2 = &diff2[ky * n1..(ky + 1) * n1];
        for (kx, out) in sums.iter_mut().enumerate() {
            let dx2 = &diff2[kx * n1..(kx + 1) * n1];
            let mut acc = Complex::new(0.0, 0.0);
            for (y, row) in &sources {
                let sy = dy2[*y] + d * d;
                for &(x, u) in row {
                    let r2 = sy + dx2[x];
                    let r = r2.sqrt();
                    let s = r2 - d * d;
                    // k(r − d) in turns, reduced before the trigonometry.
                    let turns = (s / ((r + d) * lambda)).fract();
                    let (sn, cs) = (2.0 * std::f64::consts::PI * turns).sin_cos();
                    acc += u * Complex::new(cs, sn) * (d / r2);
                }
            }
            *out = acc * front;
        }
    }
}
