//! The micro patch's inner loop: one row of samples for one wiper, where the
//! patch is small against the blade's radius (what every PSF's patch is).
//!
//! Each pass runs over the whole row with no branch, so the compiler packs
//! several samples into one instruction: first the polar coordinates of
//! every sample, as two power series in the sample's offset from the row's
//! middle (below), then the filtered blade profile and the stroke
//! accumulation from their tables, then the product into the row (the
//! lookups: `patch_lookups.rs`).
//! The same source is compiled twice, for the baseline x86-64 target and for
//! AVX2, and the AVX2 copy is chosen at run time where the CPU has it. No
//! fused multiply-add is formed in either (Rust never contracts `a·b + c`),
//! so both give the same bits.
//!
//! The polar coordinates along a row. In the frame of the unit vector `e`
//! from the pivot to the patch centre, a sample `t` samples from the row's
//! middle is at `z(t) = z_m + t·w` (complex: along `e` + i·across it), with
//! `z_m` the middle's offset from the pivot and `w` the step. So
//! `log z(t) = log z_m + log(1 + t·q)` with `q = w/z_m`, and
//! - the angle from `e` is `arg z_m + Im log(1 + tq) = arg z_m +
//!   Σ_k (−1)^(k+1) Im(q^k)·t^k/k`;
//! - the radius is `|z_m|·√(1 + 2·Re(q)·t + |q|²t²)` (`|1 + tq|²` is that
//!   quadratic exactly), whose series `g` follows from `g² = 1 + e₁t + e₂t²`:
//!   `g₀ = 1`, `g_n = (e_n − Σ_{k=1}^{n−1} g_k·g_{n−k})/2`.
//!
//! Both converge like `ρ^k` with `ρ = |q|·t_max`, the row's half-length over
//! its distance from the pivot (below 0.036 wherever this kernel runs, 0.006
//! for a 6 mm patch half a metre from the pivot), so a handful of terms,
//! chosen per row, leave less than 4e-15 of the radius and of a radian: per
//! sample a Horner evaluation of each, where the exact coordinates cost a
//! division, a square root and an arctangent.

#[cfg(target_arch = "x86_64")]
use super::patch_lookups::has_avx512;
use super::patch_lookups::{RowWiper, lookups_simd, residue};

/// Most terms a row's series takes (ρ^12 < 2e-18 at ρ = 0.036).
const MAX_TERMS: usize = 12;
/// What a row's series may leave out, relative (of the radius; of a radian).
const SERIES_TOLERANCE: f64 = 4e-15;

/// One row's radius (metres) and sweep fraction as polynomials in the
/// sample's offset `t = j − ⌊n/2⌋`: coefficient `k` of `t^k`.
struct RowSeries {
    radius: [f64; MAX_TERMS],
    frac: [f64; MAX_TERMS],
    terms: usize,
}

impl RowSeries {
    fn new(w: &RowWiper, p0: [f64; 2], step: [f64; 2], n: usize) -> Self {
        let mid = (n / 2) as f64;
        let [e0, e1] = w.toward_center;
        let d = [p0[0] - w.pivot_m[0] + mid * step[0], p0[1] - w.pivot_m[1] + mid * step[1]];
        let (za, zc) = (d[0] * e0 + d[1] * e1, e0 * d[1] - e1 * d[0]);
        let (wa, wc) = (step[0] * e0 + step[1] * e1, e0 * step[1] - e1 * step[0]);
        let zz = za * za + zc * zc;
        let q = [(wa * za + wc * zc) / zz, (wc * za - wa * zc) / zz];
        let q_abs = q[0].hypot(q[1]);
        let rho = q_abs * mid.max((n - 1) as f64 - mid);
        // Terms up to t^(terms − 1): the first left out, and all after it,
        // sum to less than (terms + 1)·ρ^terms/(1 − ρ) (|g_k| ≤ (k+1)|q|^k).
        let mut terms = 2;
        while terms < MAX_TERMS && (terms + 1) as f64 * rho.powi(terms as i32) / (1.0 - rho) > SERIES_TOLERANCE {
            terms += 1;
        }
        let (mut radius, mut frac) = ([0.0; MAX_TERMS], [0.0; MAX_TERMS]);
        frac[0] = w.center_frac + zc.atan2(za) * w.inv_sweep;
        let mut qk = [1.0, 0.0];
        for (k, f) in frac.iter_mut().enumerate().take(terms).skip(1) {
            qk = [qk[0] * q[0] - qk[1] * q[1], qk[0] * q[1] + qk[1] * q[0]];
            let sign = if k % 2 == 1 { 1.0 } else { -1.0 };
            *f = sign * qk[1] / k as f64 * w.inv_sweep;
        }
        let e = [1.0, 2.0 * q[0], q_abs * q_abs];
        let mut g = [0.0; MAX_TERMS];
        g[0] = 1.0;
        for k in 1..terms {
            let cross: f64 = (1..k).map(|i| g[i] * g[k - i]).sum();
            g[k] = (e.get(k).copied().unwrap_or(0.0) - cross) * 0.5;
        }
        let z_abs = zz.sqrt();
        for (r, g) in radius.iter_mut().zip(&g).take(terms) {
            *r = z_abs * g;
        }
        RowSeries { radius, frac, terms }
    }
}

/// Horner's rule over the first `T` coefficients, `a·b + c` unfused.
#[inline(always)]
fn horner<const T: usize>(c: &[f64; MAX_TERMS], t: f64) -> f64 {
    let mut v = c[T - 1];
    for k in (0..T - 1).rev() {
        v = v * t + c[k];
    }
    v
}

/// Samples [`polar_row`] evaluates side by side: each Horner step is a
/// chain of dependent multiplies and adds, so one vector of samples at a
/// time waits on its own latency. Thirty-two (eight AVX2 vectors a series)
/// ran the 512² patch in 0.90–0.98 of its time with one vector, sixteen in
/// 0.95–0.97, eight no faster (2-core AMD EPYC). Every sample's operations
/// are the same, so are its bits.
const POLAR_LANES: usize = 32;

/// Radius and sweep fraction of every sample of the row, `T` terms each.
#[inline(always)]
fn polar_row<const T: usize>(series: &RowSeries, mid: f64, radius: &mut [f64], frac: &mut [f64]) {
    let whole = radius.len().min(frac.len()) / POLAR_LANES * POLAR_LANES;
    let (r_head, r_tail) = radius.split_at_mut(whole);
    let (s_head, s_tail) = frac.split_at_mut(whole);
    for (b, (rb, sb)) in r_head.chunks_exact_mut(POLAR_LANES).zip(s_head.chunks_exact_mut(POLAR_LANES)).enumerate() {
        let t: [f64; POLAR_LANES] = std::array::from_fn(|l| (b * POLAR_LANES + l) as f64 - mid);
        let (mut vr, mut vs) = ([series.radius[T - 1]; POLAR_LANES], [series.frac[T - 1]; POLAR_LANES]);
        for k in (0..T - 1).rev() {
            for l in 0..POLAR_LANES {
                vr[l] = vr[l] * t[l] + series.radius[k];
                vs[l] = vs[l] * t[l] + series.frac[k];
            }
        }
        rb.copy_from_slice(&vr);
        sb.copy_from_slice(&vs);
    }
    for (j, (r, s)) in r_tail.iter_mut().zip(s_tail.iter_mut()).enumerate() {
        let t = (whole + j) as f64 - mid;
        *r = horner::<T>(&series.radius, t);
        *s = horner::<T>(&series.frac, t);
    }
}

/// [`polar_row`] with the row's own number of terms.
#[inline(always)]
fn fast_row_polar(series: &RowSeries, mid: f64, radius: &mut [f64], frac: &mut [f64]) {
    match series.terms {
        ..=2 => polar_row::<2>(series, mid, radius, frac),
        3 => polar_row::<3>(series, mid, radius, frac),
        4 => polar_row::<4>(series, mid, radius, frac),
        5 => polar_row::<5>(series, mid, radius, frac),
        6 => polar_row::<6>(series, mid, radius, frac),
        7 => polar_row::<7>(series, mid, radius, frac),
        8 => polar_row::<8>(series, mid, radius, frac),
        9 => polar_row::<9>(series, mid, radius, frac),
        10 => polar_row::<10>(series, mid, radius, frac),
        11 => polar_row::<11>(series, mid, radius, frac),
        _ => polar_row::<MAX_TERMS>(series, mid, radius, frac),
    }
}

/// Adds the wiper's residue to a row: sample `j` at `p0 + j·step` (glass
/// metres); `total += ρ`, `amp *= 1 − ρ`, or, where `first` (the row's
/// first wiper: `total` and `amp` not yet written), `total = 0 + ρ`,
/// `amp = 1 − ρ`, the same values. `scratch` holds two rows of radius and
/// sweep fraction.
pub(super) fn fast_row(
    w: &RowWiper,
    p0: [f64; 2],
    step: [f64; 2],
    scratch: [&mut [f64]; 2],
    out: [&mut [f64]; 2],
    first: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU has AVX-512 F, VL and DQ, checked just above.
        unsafe { fast_row_avx512(w, p0, step, scratch, out, first) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { fast_row_avx2(w, p0, step, scratch, out, first) };
        return;
    }
    fast_row_body(w, p0, step, scratch, out, first);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
fn fast_row_avx512(
    w: &RowWiper,
    p0: [f64; 2],
    step: [f64; 2],
    scratch: [&mut [f64]; 2],
    out: [&mut [f64]; 2],
    first: bool,
) {
    fast_row_body(w, p0, step, scratch, out, first);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fast_row_avx2(
    w: &RowWiper,
    p0: [f64; 2],
    step: [f64; 2],
    scratch: [&mut [f64]; 2],
    out: [&mut [f64]; 2],
    first: bool,
) {
    fast_row_body(w, p0, step, scratch, out, first);
}

#[inline(always)]
fn fast_row_body(
    w: &RowWiper,
    p0: [f64; 2],
    step: [f64; 2],
    scratch: [&mut [f64]; 2],
    out: [&mut [f64]; 2],
    first: bool,
) {
    let [radius, frac] = scratch;
    let [total, amp] = out;
    let n = total.len().min(amp.len()).min(radius.len()).min(frac.len());
    let (radius, frac, total, amp) = (&mut radius[..n], &mut frac[..n], &mut total[..n], &mut amp[..n]);
    let series = RowSeries::new(w, p0, step, n);
    let mid = (n / 2) as f64;
    fast_row_polar(&series, mid, radius, frac);
    let done = lookups_simd(w, radius, frac, total, amp, first);
    for j in done..n {
        let rho = residue(w, radius[j], frac[j]);
        if first {
            (total[j], amp[j]) = (0.0 + rho, 1.0 - rho);
        } else {
            total[j] += rho;
            amp[j] *= 1.0 - rho;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use crate::wiper::blade::BladeProfile;
    use crate::wiper::chatter_cells::ChatterCells;

    /// The rows' series against the exact polar coordinates (a square root
    /// and an arctangent per sample), along rows of every direction, at a
    /// patch's distance and at the kernel's bound (a row's half-length 0.036
    /// of its distance from the pivot).
    #[test]
    fn row_series_give_the_exact_polar_coordinates() {
        let tent = BladeProfile::new(11, 0.12, 0.6).tent_table(1e-5, 0.2, 0.3);
        let cells = ChatterCells { x_per_frac: 40.0, first: 0.0, cells: 1, coef: vec![[0.0; 2]; 3] };
        let mut rng = SplitMix64::new(9);
        for (distance_m, half_m, n) in [(0.5, 3e-3, 512), (0.12, 4.3e-3, 1024), (0.9, 1e-4, 7), (0.3, 2e-3, 4096)] {
            for _ in 0..20 {
                let (phi, dir) = (std::f64::consts::TAU * rng.next_f64(), std::f64::consts::TAU * rng.next_f64());
                let pivot = [0.3 * rng.next_f64(), -0.2 * rng.next_f64()];
                let center = [pivot[0] + distance_m * phi.cos(), pivot[1] + distance_m * phi.sin()];
                let toward = [phi.cos(), phi.sin()];
                let sweep = 1.7 * (rng.next_f64() - 0.5);
                let w = RowWiper {
                    tent: &tent,
                    cells: &cells,
                    current: None,
                    pivot_m: pivot,
                    toward_center: toward,
                    center_frac: 0.4,
                    inv_sweep: 1.0 / sweep,
                };
                let pitch = 2.0 * half_m / n as f64;
                let step = [pitch * dir.cos(), pitch * dir.sin()];
                // A row through a point off the centre, as a patch's rows are.
                let off = half_m * (rng.next_f64() - 0.5);
                let p0 = [
                    center[0] - (n / 2) as f64 * step[0] - off * step[1] / pitch,
                    center[1] - (n / 2) as f64 * step[1] + off * step[0] / pitch,
                ];
                let (mut radius, mut frac) = (vec![0.0; n], vec![0.0; n]);
                let series = RowSeries::new(&w, p0, step, n);
                polar_row::<MAX_TERMS>(&series, (n / 2) as f64, &mut radius, &mut frac);
                // The row's lanes evaluated side by side give each sample's
                // own Horner bits (n = 7 runs the tail alone).
                for j in 0..n {
                    let t = j as f64 - (n / 2) as f64;
                    assert_eq!(radius[j].to_bits(), horner::<MAX_TERMS>(&series.radius, t).to_bits(), "radius {j}");
                    assert_eq!(frac[j].to_bits(), horner::<MAX_TERMS>(&series.frac, t).to_bits(), "fraction {j}");
                }
                let mut worst = [0.0f64; 2];
                for j in 0..n {
                    let d = [p0[0] + j as f64 * step[0] - pivot[0], p0[1] + j as f64 * step[1] - pivot[1]];
                    let r = d[0].hypot(d[1]);
                    let angle = (toward[0] * d[1] - toward[1] * d[0]).atan2(toward[0] * d[0] + toward[1] * d[1]);
                    worst[0] = worst[0].max((radius[j] - r).abs() / r);
                    worst[1] = worst[1].max(((frac[j] - 0.4) * sweep - angle).abs());
                }
                assert!(series.terms < MAX_TERMS, "{} terms at distance {distance_m}", series.terms);
                assert!(worst[0] < 2e-14 && worst[1] < 2e-14, "distance {distance_m}, n {n}: errors {worst:?}");
                // The terms chosen give what all of them give.
                let (mut r_chosen, mut f_chosen) = (vec![0.0; n], vec![0.0; n]);
                fast_row_polar(&series, (n / 2) as f64, &mut r_chosen, &mut f_chosen);
                for j in 0..n {
                    assert!((r_chosen[j] - radius[j]).abs() <= 1e-14 * radius[j], "radius at {j}");
                    assert!((f_chosen[j] - frac[j]).abs() * sweep.abs() <= 1e-14, "fraction at {j}");
                }
            }
        }
    }
}
