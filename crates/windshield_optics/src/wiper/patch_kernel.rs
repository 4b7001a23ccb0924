//! The micro patch's inner loop: one row of samples for one wiper, where the
//! patch is small against the blade's radius (what every PSF's patch is).
//!
//! Each pass runs over the whole row with no branch, so the compiler packs
//! several samples into one instruction: first the polar coordinates of
//! every sample, as two power series in the sample's offset from the row's
//! middle (below), then the filtered blade profile and the stroke
//! accumulation from their tables, then the product into the row.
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

use super::Stroke;
use super::blade::{PROFILE_STEP_M, TentTable};
use super::chatter_cells::ChatterCells;

/// What one wiper's row kernel reads.
pub(super) struct RowWiper<'a> {
    /// The blade profile filtered at the sample's footprint.
    pub tent: &'a TentTable,
    /// `A(s)` over the chatter cells the patch spans.
    pub cells: &'a ChatterCells,
    /// The stroke in progress and the sweep fraction it has reached.
    pub current: Option<(Stroke, f64)>,
    /// The wiper's pivot, glass metres.
    pub pivot_m: [f64; 2],
    /// Unit vector from the pivot to the patch centre.
    pub toward_center: [f64; 2],
    /// Sweep fraction of the patch centre.
    pub center_frac: f64,
    /// 1 / the signed sweep angle, rad⁻¹.
    pub inv_sweep: f64,
}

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
/// metres); `total += ρ`, `amp *= 1 − ρ`. `scratch` holds two rows of
/// radius and sweep fraction.
pub(super) fn fast_row(w: &RowWiper, p0: [f64; 2], step: [f64; 2], scratch: [&mut [f64]; 2], out: [&mut [f64]; 2]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU has AVX-512 F, VL and DQ, checked just above.
        unsafe { fast_row_avx512(w, p0, step, scratch, out) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { fast_row_avx2(w, p0, step, scratch, out) };
        return;
    }
    fast_row_body(w, p0, step, scratch, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
fn fast_row_avx512(w: &RowWiper, p0: [f64; 2], step: [f64; 2], scratch: [&mut [f64]; 2], out: [&mut [f64]; 2]) {
    fast_row_body(w, p0, step, scratch, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fast_row_avx2(w: &RowWiper, p0: [f64; 2], step: [f64; 2], scratch: [&mut [f64]; 2], out: [&mut [f64]; 2]) {
    fast_row_body(w, p0, step, scratch, out);
}

#[inline(always)]
fn fast_row_body(w: &RowWiper, p0: [f64; 2], step: [f64; 2], scratch: [&mut [f64]; 2], out: [&mut [f64]; 2]) {
    let [radius, frac] = scratch;
    let [total, amp] = out;
    let n = total.len().min(amp.len()).min(radius.len()).min(frac.len());
    let (radius, frac, total, amp) = (&mut radius[..n], &mut frac[..n], &mut total[..n], &mut amp[..n]);
    let series = RowSeries::new(w, p0, step, n);
    let mid = (n / 2) as f64;
    fast_row_polar(&series, mid, radius, frac);
    let done = lookups_simd(w, radius, frac, total, amp);
    for j in done..n {
        let rho = residue(w, radius[j], frac[j]);
        total[j] += rho;
        amp[j] *= 1.0 - rho;
    }
}

/// ρ of one sample at radius `r` and sweep fraction `s`: the filtered
/// profile times `A(s)` (with the current stroke's pass where the blade has
/// passed `s`), 0 outside the sweep.
#[inline(always)]
fn residue(w: &RowWiper, r: f64, s: f64) -> f64 {
    let delta = w.tent.at(r);
    let passed = w.current.is_some_and(|(stroke, reached)| stroke.has_passed(s, reached));
    let a = w.cells.at(s, passed);
    if (0.0..=1.0).contains(&s) { delta * a } else { 0.0 }
}

/// [`residue`] four samples at a time with AVX2, the same
/// operations in the same order (so the same bits); returns how many
/// samples it did (a multiple of four; 0 without AVX2). `radius` and `frac`
/// are overwritten.
#[inline(always)]
fn lookups_simd(w: &RowWiper, radius: &mut [f64], frac: &mut [f64], total: &mut [f64], amp: &mut [f64]) -> usize {
    let c = w.cells;
    assert!(c.coef.len() == 2 * c.cells + 1 && c.cells >= 1 && c.cells < 1 << 29, "chatter cells: {}", c.cells);
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU has the three AVX-512 parts used (checked above);
        // see the function for the bounds of every read.
        return unsafe { lookups_avx512(w, radius, frac, total, amp) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above); see the function for the
        // bounds of every read.
        return unsafe { lookups_avx2(w, radius, frac, total, amp) };
    }
    let _ = (radius, frac, total, amp);
    0
}

/// Whether the CPU has what [`lookups_avx512`] uses: AVX-512 F, VL and DQ.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

/// The rounding of `_mm256_round_pd` and `_mm512_roundscale_pd` that
/// truncates, without raising exceptions.
#[cfg(target_arch = "x86_64")]
const TRUNCATE: i32 = std::arch::x86_64::_MM_FROUND_TO_ZERO | std::arch::x86_64::_MM_FROUND_NO_EXC;

/// Samples a block of [`lookups_avx2`] handles: its table indices fit in
/// two small arrays on the stack.
const BLOCK: usize = 64;

/// The lookups in blocks, each in two passes: the first finds every
/// sample's table entries and the fractions it reads them at (arithmetic
/// only, so that the core overlaps many samples), the second reads the
/// entries by their indices from memory and combines them. In one pass the
/// chain from a radius to its table read was some twenty instructions long
/// and kept too few samples in flight to hide the reads.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lookups_avx2(
    w: &RowWiper,
    radius: &mut [f64],
    frac: &mut [f64],
    total: &mut [f64],
    amp: &mut [f64],
) -> usize {
    use std::arch::x86_64::*;
    let n = radius.len().min(frac.len()).min(total.len()).min(amp.len()) / 4 * 4;
    let t = w.tent;
    let (zero, one) = (_mm256_setzero_pd(), _mm256_set1_pd(1.0));
    let (zero_below, zero_above) = (_mm256_set1_pd(t.zero_below_m), _mm256_set1_pd(t.zero_above_m));
    let (r0, inv_step, last_x) =
        (_mm256_set1_pd(t.r0_m), _mm256_set1_pd(1.0 / PROFILE_STEP_M), _mm256_set1_pd(t.last_x));
    let (knot_a, knot_b, three) = (_mm256_set1_pd(t.knots[0]), _mm256_set1_pd(t.knots[1]), _mm256_set1_pd(3.0));
    let segments = t.segments.as_ptr() as *const f64;
    let c = w.cells;
    let (x_per_frac, first) = (_mm256_set1_pd(c.x_per_frac), _mm256_set1_pd(c.first));
    let x_max = _mm256_set1_pd((c.first + c.cells as f64) * (1.0 - f64::EPSILON));
    let (last_cell, cells_f, two) =
        (_mm256_set1_pd((c.cells - 1) as f64), _mm256_set1_pd(c.cells as f64), _mm256_set1_pd(2.0));
    // Samples off the blade or outside the sweep read the last entry, whose
    // A is 0: ρ = value·0 = +0, as masking ρ gives.
    let nothing = _mm256_set1_pd((2 * c.cells) as f64);
    let coef = c.coef.as_ptr() as *const f64;
    let (has_current, outward, reached) = match w.current {
        Some((stroke, reached)) => (true, stroke.outward, _mm256_set1_pd(reached)),
        None => (false, true, zero),
    };
    let (mut seg_at, mut held_at) = ([0i32; BLOCK], [0i32; BLOCK]);
    let mut start = 0;
    while start < n {
        let end = (start + BLOCK).min(n);
        let mut j = start;
        while j < end {
            // SAFETY (loads and stores): j + 4 ≤ n ≤ every slice's length,
            // and j − start + 4 ≤ BLOCK.
            let r = unsafe { _mm256_loadu_pd(radius.as_ptr().add(j)) };
            let s = unsafe { _mm256_loadu_pd(frac.as_ptr().add(j)) };
            // The filtered profile's segment and the offset into it
            // (TentTable::at).
            let inside =
                _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(r, zero_below), _mm256_cmp_pd::<_CMP_LT_OQ>(r, zero_above));
            let x = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(_mm256_sub_pd(r, r0), inv_step), zero), last_x);
            // x ≥ 0, so truncation is the floor (and the cell index stays
            // a double: the integer round trip cost two conversions).
            let kf = _mm256_round_pd::<TRUNCATE>(x);
            let f = _mm256_sub_pd(x, kf);
            let (above_a, above_b) = (_mm256_cmp_pd::<_CMP_GE_OQ>(f, knot_a), _mm256_cmp_pd::<_CMP_GE_OQ>(f, knot_b));
            let seg = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(kf, three), _mm256_and_pd(above_a, one)),
                _mm256_and_pd(above_b, one),
            );
            let knot = _mm256_blendv_pd(_mm256_blendv_pd(zero, knot_a, above_a), knot_b, above_b);
            // The stroke accumulation's cell and smoothstep (ChatterCells::at).
            let passed = match (has_current, outward) {
                (false, _) => zero,
                (true, true) => _mm256_cmp_pd::<_CMP_LE_OQ>(s, reached),
                (true, false) => _mm256_cmp_pd::<_CMP_GE_OQ>(s, reached),
            };
            let xc = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(s, x_per_frac), first), x_max);
            let cell = _mm256_round_pd::<TRUNCATE>(xc);
            let fc = _mm256_sub_pd(xc, cell);
            // The entry, in exact small integers held as doubles.
            let entry =
                _mm256_add_pd(_mm256_min_pd(_mm256_sub_pd(cell, first), last_cell), _mm256_and_pd(passed, cells_f));
            let in_sweep = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(s, zero), _mm256_cmp_pd::<_CMP_LE_OQ>(s, one));
            let entry = _mm256_blendv_pd(nothing, entry, _mm256_and_pd(inside, in_sweep));
            let held = _mm256_cvttpd_epi32(_mm256_add_pd(entry, entry));
            let smooth = _mm256_mul_pd(_mm256_mul_pd(fc, fc), _mm256_sub_pd(three, _mm256_mul_pd(two, fc)));
            unsafe {
                _mm_storeu_si128(
                    seg_at.as_mut_ptr().add(j - start) as *mut __m128i,
                    _mm256_cvttpd_epi32(_mm256_add_pd(seg, seg)),
                );
                _mm_storeu_si128(held_at.as_mut_ptr().add(j - start) as *mut __m128i, held);
                _mm256_storeu_pd(radius.as_mut_ptr().add(j), _mm256_sub_pd(f, knot));
                _mm256_storeu_pd(frac.as_mut_ptr().add(j), smooth);
            }
            j += 4;
        }
        let mut j = start;
        while j < end {
            let k = j - start;
            // SAFETY: every segment index is 2·seg with seg < 3·cells (k <
            // cells after the clamp), every cell index 2·held with held <
            // 2·cells or the last entry, so each pair read lies inside
            // `segments` or `coef` (asserted); the rest as above.
            unsafe {
                let [v, slope] = pairs(segments, &seg_at[k..k + 4]);
                let [c0, c1] = pairs(coef, &held_at[k..k + 4]);
                let offset = _mm256_loadu_pd(radius.as_ptr().add(j));
                let smooth = _mm256_loadu_pd(frac.as_ptr().add(j));
                let value = _mm256_min_pd(_mm256_max_pd(_mm256_add_pd(v, _mm256_mul_pd(offset, slope)), zero), one);
                let a = _mm256_add_pd(c0, _mm256_mul_pd(c1, smooth));
                let rho = _mm256_mul_pd(value, a);
                let tp = total.as_mut_ptr().add(j);
                _mm256_storeu_pd(tp, _mm256_add_pd(_mm256_loadu_pd(tp), rho));
                let ap = amp.as_mut_ptr().add(j);
                _mm256_storeu_pd(ap, _mm256_mul_pd(_mm256_loadu_pd(ap), _mm256_sub_pd(one, rho)));
            }
            j += 4;
        }
        start = end;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use crate::wiper::blade::BladeProfile;

    /// The AVX2 and AVX-512 lookups against [`residue`], sample by sample,
    /// bit for bit:
    /// radii across and beyond the blade, sweep fractions across and beyond
    /// the sweep and the table, with and without a stroke in progress.
    #[test]
    fn the_simd_lookups_give_the_scalar_bits() {
        let blade = BladeProfile::new(11, 0.12, 0.6);
        let tent = blade.tent_table(11.71875e-6, 0.115, 0.73);
        let mut rng = SplitMix64::new(5);
        // Two cells (their entries in registers) and five (read from memory).
        for cells in [2, 5] {
            let mut coef: Vec<[f64; 2]> =
                (0..2 * cells).map(|_| [0.5 * rng.next_f64(), 0.3 * rng.next_f64() - 0.15]).collect();
            coef.push([0.0; 2]);
            let cells = ChatterCells { x_per_frac: 40.0, first: 12.0, cells, coef };
            let n = 1027;
            let radius: Vec<f64> = (0..n).map(|_| 0.115 + 0.615 * rng.next_f64()).collect();
            // Fractions across and beyond the sweep and the cells held (from
            // 12/40 of the sweep).
            let frac: Vec<f64> = (0..n - 3).map(|_| -0.2 + 1.4 * rng.next_f64()).chain([0.3, 0.425, 0.35]).collect();
            let stroke =
                |outward| Stroke { index: 0, start_s: 0.0, duration_s: 1.0, outward, deposit: 0.3, removal: 0.4 };
            for current in [None, Some((stroke(true), 0.4)), Some((stroke(false), 0.6))] {
                let w = RowWiper {
                    tent: &tent,
                    cells: &cells,
                    current,
                    pivot_m: [0.0; 2],
                    toward_center: [1.0, 0.0],
                    center_frac: 0.5,
                    inv_sweep: 1.0,
                };
                // Each vector path this CPU has, and the one the kernel picks.
                type Lookups = unsafe fn(&RowWiper, &mut [f64], &mut [f64], &mut [f64], &mut [f64]) -> usize;
                // (The chosen AVX-512 path reads the entries by a permute
                // for two cells, from memory for five.)
                let mut paths: Vec<(&str, Lookups, usize)> = Vec::new();
                #[cfg(target_arch = "x86_64")]
                {
                    if std::arch::is_x86_feature_detected!("avx2") {
                        paths.push(("avx2", lookups_avx2, n / 4 * 4));
                    }
                    if has_avx512() {
                        paths.push(("avx512", lookups_avx512, n / 8 * 8));
                        paths.push(("avx512, cells from memory", lookups_avx512_with::<false>, n / 8 * 8));
                    }
                }
                for (name, lookups, expected) in paths {
                    let (mut total, mut amp) = (vec![0.25; n], vec![0.75; n]);
                    // SAFETY: the CPU has what the path needs (checked above).
                    let done = unsafe { lookups(&w, &mut radius.clone(), &mut frac.clone(), &mut total, &mut amp) };
                    assert_eq!(done, expected, "the {name} path's samples");
                    for j in 0..n {
                        let rho = residue(&w, radius[j], frac[j]);
                        let (want_total, want_amp) =
                            if j < done { (0.25 + rho, 0.75 * (1.0 - rho)) } else { (0.25, 0.75) };
                        let got = (total[j].to_bits(), amp[j].to_bits());
                        assert_eq!(got, (want_total.to_bits(), want_amp.to_bits()), "{name}, sample {j}");
                    }
                }
                assert!(radius.iter().zip(&frac).any(|(r, s)| residue(&w, *r, *s) > 0.0), "the test reads residue");
            }
        }
    }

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

/// [`lookups_avx2`] eight samples at a time with AVX-512: the same
/// operations on twice the lanes, the comparisons as mask registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
unsafe fn lookups_avx512(
    w: &RowWiper,
    radius: &mut [f64],
    frac: &mut [f64],
    total: &mut [f64],
    amp: &mut [f64],
) -> usize {
    // A patch of millimetres spans one or two chatter cells: with at most
    // three, the cells' entries (2·3 + the zero one) fit one register per
    // coefficient and one permute reads them for eight samples.
    if w.cells.coef.len() <= 8 {
        // SAFETY: the caller's promise, and the entries fit (just checked).
        unsafe { lookups_avx512_with::<true>(w, radius, frac, total, amp) }
    } else {
        // SAFETY: the caller's promise.
        unsafe { lookups_avx512_with::<false>(w, radius, frac, total, amp) }
    }
}

/// [`lookups_avx512`] with the chatter cells' entries read by a permute
/// (`PERMUTE`, at most eight entries) or from memory.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
unsafe fn lookups_avx512_with<const PERMUTE: bool>(
    w: &RowWiper,
    radius: &mut [f64],
    frac: &mut [f64],
    total: &mut [f64],
    amp: &mut [f64],
) -> usize {
    use std::arch::x86_64::*;
    let n = radius.len().min(frac.len()).min(total.len()).min(amp.len()) / 8 * 8;
    let t = w.tent;
    let (zero, one) = (_mm512_setzero_pd(), _mm512_set1_pd(1.0));
    let (zero_below, zero_above) = (_mm512_set1_pd(t.zero_below_m), _mm512_set1_pd(t.zero_above_m));
    let (r0, inv_step, last_x) =
        (_mm512_set1_pd(t.r0_m), _mm512_set1_pd(1.0 / PROFILE_STEP_M), _mm512_set1_pd(t.last_x));
    let (knot_a, knot_b, three) = (_mm512_set1_pd(t.knots[0]), _mm512_set1_pd(t.knots[1]), _mm512_set1_pd(3.0));
    let segments = t.segments.as_ptr() as *const f64;
    let c = w.cells;
    let (x_per_frac, first) = (_mm512_set1_pd(c.x_per_frac), _mm512_set1_pd(c.first));
    let x_max = _mm512_set1_pd((c.first + c.cells as f64) * (1.0 - f64::EPSILON));
    let (last_cell, cells_f, two) =
        (_mm512_set1_pd((c.cells - 1) as f64), _mm512_set1_pd(c.cells as f64), _mm512_set1_pd(2.0));
    let nothing = _mm512_set1_pd((2 * c.cells) as f64);
    let coef = c.coef.as_ptr() as *const f64;
    // The entries as two registers (the c₀ and the c₁), where they fit.
    let (mut c0_of, mut c1_of) = ([0.0; 8], [0.0; 8]);
    for (k, [c0, c1]) in c.coef.iter().take(8).enumerate() {
        (c0_of[k], c1_of[k]) = (*c0, *c1);
    }
    // SAFETY: both arrays hold eight f64.
    let (c0_of, c1_of) = unsafe { (_mm512_loadu_pd(c0_of.as_ptr()), _mm512_loadu_pd(c1_of.as_ptr())) };
    let (has_current, outward, reached) = match w.current {
        Some((stroke, reached)) => (true, stroke.outward, _mm512_set1_pd(reached)),
        None => (false, true, zero),
    };
    let (mut seg_at, mut held_at) = ([0i32; BLOCK], [0i32; BLOCK]);
    let mut start = 0;
    while start < n {
        let end = (start + BLOCK).min(n);
        let mut j = start;
        while j < end {
            // SAFETY (loads and stores): j + 8 ≤ n ≤ every slice's length,
            // and j − start + 8 ≤ BLOCK.
            let r = unsafe { _mm512_loadu_pd(radius.as_ptr().add(j)) };
            let s = unsafe { _mm512_loadu_pd(frac.as_ptr().add(j)) };
            let inside =
                _mm512_cmp_pd_mask::<_CMP_GT_OQ>(r, zero_below) & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r, zero_above);
            let x = _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(_mm512_sub_pd(r, r0), inv_step), zero), last_x);
            let kf = _mm512_roundscale_pd::<TRUNCATE>(x);
            let f = _mm512_sub_pd(x, kf);
            let (above_a, above_b) =
                (_mm512_cmp_pd_mask::<_CMP_GE_OQ>(f, knot_a), _mm512_cmp_pd_mask::<_CMP_GE_OQ>(f, knot_b));
            let seg = _mm512_mul_pd(kf, three);
            let seg =
                _mm512_add_pd(_mm512_add_pd(seg, _mm512_maskz_mov_pd(above_a, one)), _mm512_maskz_mov_pd(above_b, one));
            let knot = _mm512_mask_mov_pd(_mm512_maskz_mov_pd(above_a, knot_a), above_b, knot_b);
            let passed = match (has_current, outward) {
                (false, _) => 0,
                (true, true) => _mm512_cmp_pd_mask::<_CMP_LE_OQ>(s, reached),
                (true, false) => _mm512_cmp_pd_mask::<_CMP_GE_OQ>(s, reached),
            };
            let xc = _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(s, x_per_frac), first), x_max);
            let cell = _mm512_roundscale_pd::<TRUNCATE>(xc);
            let fc = _mm512_sub_pd(xc, cell);
            let entry = _mm512_add_pd(
                _mm512_min_pd(_mm512_sub_pd(cell, first), last_cell),
                _mm512_maskz_mov_pd(passed, cells_f),
            );
            let in_sweep = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(s, zero) & _mm512_cmp_pd_mask::<_CMP_LE_OQ>(s, one);
            let entry = _mm512_mask_mov_pd(nothing, inside & in_sweep, entry);
            let held = _mm512_cvttpd_epi32(_mm512_add_pd(entry, entry));
            let smooth = _mm512_mul_pd(_mm512_mul_pd(fc, fc), _mm512_sub_pd(three, _mm512_mul_pd(two, fc)));
            // With PERMUTE, `frac` takes A itself; otherwise the smoothstep.
            let a_or_smooth = if PERMUTE {
                let entry = _mm512_cvttpd_epi64(entry);
                let (c0, c1) = (_mm512_permutexvar_pd(entry, c0_of), _mm512_permutexvar_pd(entry, c1_of));
                _mm512_add_pd(c0, _mm512_mul_pd(c1, smooth))
            } else {
                smooth
            };
            unsafe {
                let seg2 = _mm512_cvttpd_epi32(_mm512_add_pd(seg, seg));
                _mm256_storeu_si256(seg_at.as_mut_ptr().add(j - start) as *mut __m256i, seg2);
                _mm256_storeu_si256(held_at.as_mut_ptr().add(j - start) as *mut __m256i, held);
                _mm512_storeu_pd(radius.as_mut_ptr().add(j), _mm512_sub_pd(f, knot));
                _mm512_storeu_pd(frac.as_mut_ptr().add(j), a_or_smooth);
            }
            j += 8;
        }
        let mut j = start;
        while j < end {
            let k = j - start;
            // SAFETY: as in lookups_avx2.
            unsafe {
                let [v, slope] = pairs8(segments, &seg_at[k..k + 8]);
                let offset = _mm512_loadu_pd(radius.as_ptr().add(j));
                let value = _mm512_min_pd(_mm512_max_pd(_mm512_add_pd(v, _mm512_mul_pd(offset, slope)), zero), one);
                let a = if PERMUTE {
                    _mm512_loadu_pd(frac.as_ptr().add(j))
                } else {
                    let [c0, c1] = pairs8(coef, &held_at[k..k + 8]);
                    _mm512_add_pd(c0, _mm512_mul_pd(c1, _mm512_loadu_pd(frac.as_ptr().add(j))))
                };
                let rho = _mm512_mul_pd(value, a);
                let tp = total.as_mut_ptr().add(j);
                _mm512_storeu_pd(tp, _mm512_add_pd(_mm512_loadu_pd(tp), rho));
                let ap = amp.as_mut_ptr().add(j);
                _mm512_storeu_pd(ap, _mm512_mul_pd(_mm512_loadu_pd(ap), _mm512_sub_pd(one, rho)));
            }
            j += 8;
        }
        start = end;
    }
    n
}

/// [`pairs`] at eight indices: eight 16-byte loads and a transpose.
///
/// # Safety
/// The CPU has AVX-512 F and DQ, `at` holds eight indices, and `p + i + 1`
/// is readable for every index `i`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
#[inline]
unsafe fn pairs8(p: *const f64, at: &[i32]) -> [std::arch::x86_64::__m512d; 2] {
    use std::arch::x86_64::*;
    // SAFETY: the caller's promise.
    unsafe {
        let q = [0, 1, 2, 3, 4, 5, 6, 7].map(|k| _mm_loadu_pd(p.add(*at.get_unchecked(k) as usize)));
        let join = |a: __m128d, b: __m128d, c: __m128d, d: __m128d| {
            _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(_mm256_set_m128d(b, a)), _mm256_set_m128d(d, c))
        };
        // [x0, y0 | x2, y2 | x4, y4 | x6, y6] and the odd ones: unpacking
        // within each 128-bit lane gives the eight x and the eight y.
        let (even, odd) = (join(q[0], q[2], q[4], q[6]), join(q[1], q[3], q[5], q[7]));
        [_mm512_unpacklo_pd(even, odd), _mm512_unpackhi_pd(even, odd)]
    }
}

/// The pairs `(p[i], p[i + 1])` at four indices, as a vector of the firsts
/// and one of the seconds: four 16-byte loads and a transpose. (AVX2's gather
/// instructions did the same at a quarter of the speed here: microcode that
/// mitigates Gather Data Sampling makes them slow on many Intel parts.)
///
/// # Safety
/// The CPU has AVX2, `at` holds four indices, and `p + i + 1` is readable
/// for every index `i`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pairs(p: *const f64, at: &[i32]) -> [std::arch::x86_64::__m256d; 2] {
    use std::arch::x86_64::*;
    // SAFETY: the caller's promise.
    unsafe {
        let q = [0, 1, 2, 3].map(|k| _mm_loadu_pd(p.add(*at.get_unchecked(k) as usize)));
        // [x0, y0, x2, y2] and [x1, y1, x3, y3]: unpacking within each
        // 128-bit lane gives [x0, x1, x2, x3] and [y0, y1, y2, y3].
        let (even, odd) = (_mm256_set_m128d(q[2], q[0]), _mm256_set_m128d(q[3], q[1]));
        [_mm256_unpacklo_pd(even, odd), _mm256_unpackhi_pd(even, odd)]
    }
}
