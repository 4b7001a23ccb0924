//! The micro patch's inner loop: one row of samples for one wiper, where the
//! patch is small against the blade's radius (what every PSF's patch is).
//!
//! Each pass runs over the whole row with no branch, so the compiler packs
//! several samples into one instruction: first the polar coordinates of
//! every sample (the samples are evenly spaced, so their offsets from the
//! pivot are one multiply-add each, and the angle is the series of
//! [`super::patch`]'s module docs), then the filtered blade profile and the
//! stroke accumulation from their tables, then the product into the row.
//! The same source is compiled twice, for the baseline x86-64 target and for
//! AVX2, and the AVX2 copy is chosen at run time where the CPU has it. No
//! fused multiply-add is formed in either (Rust never contracts `a·b + c`),
//! so both give the same bits.

use super::Stroke;
use super::blade::{PROFILE_STEP_M, TentTable};

/// What one wiper's row kernel reads.
pub(super) struct RowWiper<'a> {
    /// The blade profile filtered at the sample's footprint.
    pub tent: &'a TentTable,
    /// `A(s)` over completed strokes (`len` values), then with the current
    /// stroke's pass (`len` more), at `lo + k·step`.
    pub table: &'a [f64],
    pub len: usize,
    pub lo: f64,
    /// 1 / the table's step in sweep fraction.
    pub inv_step: f64,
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

/// Adds the wiper's residue to a row: sample `j` at `p0 + j·step` (glass
/// metres); `total += ρ`, `amp *= 1 − ρ`. `scratch` holds two rows of
/// radius and sweep fraction.
pub(super) fn fast_row(w: &RowWiper, p0: [f64; 2], step: [f64; 2], scratch: [&mut [f64]; 2], out: [&mut [f64]; 2]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { fast_row_avx2(w, p0, step, scratch, out) };
        return;
    }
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
    let d0 = [p0[0] - w.pivot_m[0], p0[1] - w.pivot_m[1]];
    let [e0, e1] = w.toward_center;
    // 1 / along by Newton's iteration from its tangent at the row's middle:
    // along varies by less than ±5.3 % over a fast row, so the tangent errs
    // by t² < 2.8e-3 and three steps (each squares the error) end below
    // f64's rounding. The division they replace was the loop's bottleneck.
    let mid = (n / 2) as f64;
    let along_mid = (d0[0] + mid * step[0]) * e0 + (d0[1] + mid * step[1]) * e1;
    let inv_mid = 1.0 / along_mid;
    let slope = (step[0] * e0 + step[1] * e1) * inv_mid;
    for (j, (r, s)) in radius.iter_mut().zip(frac.iter_mut()).enumerate() {
        let jf = j as f64;
        let (du, dv) = (d0[0] + jf * step[0], d0[1] + jf * step[1]);
        // The offset along the centre's direction and across it: x = tan of
        // the angle from that direction, |x| < 0.053 on a fast patch.
        let (along, across) = (du * e0 + dv * e1, e0 * dv - e1 * du);
        let mut inv = inv_mid * (1.0 - (jf - mid) * slope);
        for _ in 0..3 {
            inv *= 2.0 - along * inv;
        }
        let x = across * inv;
        let x2 = x * x;
        // r = along·√(1 + x²) by its binomial series, which stops below
        // 7x¹⁰/256 < 5e-15 of r: a square root less per sample.
        *r = along * (1.0 + x2 * (0.5 - x2 * (0.125 - x2 * (0.0625 - x2 * (5.0 / 128.0)))));
        // atan x by its series (the last term kept errs by < x⁹/9 < 2e-13).
        let angle = x * (1.0 - x2 * (1.0 / 3.0 - x2 * (0.2 - x2 * (1.0 / 7.0))));
        *s = w.center_frac + angle * w.inv_sweep;
    }
    let done = lookups_simd(w, radius, frac, total, amp);
    for j in done..n {
        let rho = residue(w, radius[j], frac[j]);
        total[j] += rho;
        amp[j] *= 1.0 - rho;
    }
}

/// ρ of one sample at radius `r` and sweep fraction `s`: the filtered
/// profile times `A(s)` from the table (with the current stroke's pass where
/// the blade has passed `s`), 0 outside the sweep.
#[inline(always)]
fn residue(w: &RowWiper, r: f64, s: f64) -> f64 {
    let delta = w.tent.at(r);
    let passed = w.current.is_some_and(|(stroke, reached)| stroke.has_passed(s, reached));
    let (completed, with_current) = w.table.split_at(w.len);
    let a = table_at(if passed { with_current } else { completed }, w.lo, w.inv_step, s);
    if (0.0..=1.0).contains(&s) { delta * a } else { 0.0 }
}

/// A table of values at `lo + k/inv_step` (at least two) read at `s` by
/// linear interpolation, clamped to its ends: the stroke accumulation's
/// lookup, for this kernel and the patch's exact path alike.
#[inline(always)]
pub(super) fn table_at(table: &[f64], lo: f64, inv_step: f64, s: f64) -> f64 {
    let x = ((s - lo) * inv_step).clamp(0.0, (table.len() - 1) as f64);
    let i = (x as usize).min(table.len() - 2);
    let f = x - i as f64;
    table[i] + f * (table[i + 1] - table[i])
}

/// [`residue`] four samples at a time with AVX2, the same
/// operations in the same order (so the same bits); returns how many
/// samples it did (a multiple of four; 0 without AVX2).
#[inline(always)]
fn lookups_simd(w: &RowWiper, radius: &[f64], frac: &[f64], total: &mut [f64], amp: &mut [f64]) -> usize {
    assert!(w.table.len() >= 2 * w.len && w.len >= 2 && w.len < 1 << 30, "accumulation table of {}", w.len);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above); see the function for the
        // bounds of every gather.
        return unsafe { lookups_avx2(w, radius, frac, total, amp) };
    }
    let _ = (radius, frac, total, amp);
    0
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lookups_avx2(w: &RowWiper, radius: &[f64], frac: &[f64], total: &mut [f64], amp: &mut [f64]) -> usize {
    use std::arch::x86_64::*;
    let n = radius.len().min(frac.len()).min(total.len()).min(amp.len()) / 4 * 4;
    let t = w.tent;
    let (zero, one) = (_mm256_setzero_pd(), _mm256_set1_pd(1.0));
    let (zero_below, zero_above) = (_mm256_set1_pd(t.zero_below_m), _mm256_set1_pd(t.zero_above_m));
    let (r0, inv_step, last_x) =
        (_mm256_set1_pd(t.r0_m), _mm256_set1_pd(1.0 / PROFILE_STEP_M), _mm256_set1_pd(t.last_x));
    let (knot_a, knot_b, three) = (_mm256_set1_pd(t.knots[0]), _mm256_set1_pd(t.knots[1]), _mm256_set1_pd(3.0));
    let segments = t.segments.as_ptr() as *const f64;
    let (lo, inv_step_a) = (_mm256_set1_pd(w.lo), _mm256_set1_pd(w.inv_step));
    let (last_a, len_f, max_i) =
        (_mm256_set1_pd((w.len - 1) as f64), _mm256_set1_pd(w.len as f64), _mm_set1_epi32(w.len as i32 - 2));
    let table = w.table.as_ptr();
    let (has_current, outward, reached) = match w.current {
        Some((stroke, reached)) => (true, stroke.outward, _mm256_set1_pd(reached)),
        None => (false, true, zero),
    };
    let mut j = 0;
    while j < n {
        // SAFETY (loads and stores): j + 4 ≤ n ≤ every slice's length.
        let r = unsafe { _mm256_loadu_pd(radius.as_ptr().add(j)) };
        let s = unsafe { _mm256_loadu_pd(frac.as_ptr().add(j)) };
        // The filtered profile (TentTable::at).
        let inside =
            _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(r, zero_below), _mm256_cmp_pd::<_CMP_LT_OQ>(r, zero_above));
        let x = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(_mm256_sub_pd(r, r0), inv_step), zero), last_x);
        let k = _mm256_cvttpd_epi32(x);
        let kf = _mm256_cvtepi32_pd(k);
        let f = _mm256_sub_pd(x, kf);
        let (above_a, above_b) = (_mm256_cmp_pd::<_CMP_GE_OQ>(f, knot_a), _mm256_cmp_pd::<_CMP_GE_OQ>(f, knot_b));
        let seg = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(kf, three), _mm256_and_pd(above_a, one)),
            _mm256_and_pd(above_b, one),
        );
        // SAFETY: seg < 3·cells (k < cells after the clamp), so every pair
        // read (at 2·seg in the interleaved values) lies inside `segments`.
        let [v, slope] = unsafe { pairs(segments, _mm256_cvttpd_epi32(_mm256_add_pd(seg, seg))) };
        let start = _mm256_blendv_pd(_mm256_blendv_pd(zero, knot_a, above_a), knot_b, above_b);
        let value =
            _mm256_min_pd(_mm256_max_pd(_mm256_add_pd(v, _mm256_mul_pd(_mm256_sub_pd(f, start), slope)), zero), one);
        let delta = _mm256_and_pd(value, inside);
        // The stroke accumulation (residue's table lookup).
        let passed = match (has_current, outward) {
            (false, _) => zero,
            (true, true) => _mm256_cmp_pd::<_CMP_LE_OQ>(s, reached),
            (true, false) => _mm256_cmp_pd::<_CMP_GE_OQ>(s, reached),
        };
        let xa = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(_mm256_sub_pd(s, lo), inv_step_a), zero), last_a);
        let i = _mm_min_epi32(_mm256_cvttpd_epi32(xa), max_i);
        let fi = _mm256_cvtepi32_pd(i);
        let fa = _mm256_sub_pd(xa, fi);
        let row = _mm256_cvttpd_epi32(_mm256_add_pd(fi, _mm256_and_pd(passed, len_f)));
        // SAFETY: i ≤ len − 2, so row + 1 < 2·len ≤ table.len() (asserted).
        let [a0, a1] = unsafe { pairs(table, row) };
        let a = _mm256_add_pd(a0, _mm256_mul_pd(fa, _mm256_sub_pd(a1, a0)));
        let in_sweep = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(s, zero), _mm256_cmp_pd::<_CMP_LE_OQ>(s, one));
        let rho = _mm256_and_pd(_mm256_mul_pd(delta, a), in_sweep);
        unsafe {
            let tp = total.as_mut_ptr().add(j);
            _mm256_storeu_pd(tp, _mm256_add_pd(_mm256_loadu_pd(tp), rho));
            let ap = amp.as_mut_ptr().add(j);
            _mm256_storeu_pd(ap, _mm256_mul_pd(_mm256_loadu_pd(ap), _mm256_sub_pd(one, rho)));
        }
        j += 4;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use crate::wiper::blade::BladeProfile;

    /// The AVX2 lookups against [`residue`], sample by sample, bit for bit:
    /// radii across and beyond the blade, sweep fractions across and beyond
    /// the sweep and the table, with and without a stroke in progress.
    #[test]
    fn the_simd_lookups_give_the_scalar_bits() {
        let blade = BladeProfile::new(11, 0.12, 0.6);
        let tent = blade.tent_table(11.71875e-6, 0.115, 0.73);
        let mut rng = SplitMix64::new(5);
        let len = 257;
        let table: Vec<f64> = (0..2 * len).map(|_| rng.next_f64()).collect();
        let n = 1027;
        let radius: Vec<f64> = (0..n).map(|_| 0.115 + 0.615 * rng.next_f64()).collect();
        let frac: Vec<f64> = (0..n).map(|_| -0.2 + 1.4 * rng.next_f64()).collect();
        let stroke = |outward| Stroke { index: 0, start_s: 0.0, duration_s: 1.0, outward, deposit: 0.3, removal: 0.4 };
        for current in [None, Some((stroke(true), 0.4)), Some((stroke(false), 0.6))] {
            let w = RowWiper {
                tent: &tent,
                table: &table,
                len,
                lo: 0.1,
                inv_step: (len - 1) as f64 / 0.8,
                current,
                pivot_m: [0.0; 2],
                toward_center: [1.0, 0.0],
                center_frac: 0.5,
                inv_sweep: 1.0,
            };
            let (mut total, mut amp) = (vec![0.25; n], vec![0.75; n]);
            let done = lookups_simd(&w, &radius, &frac, &mut total, &mut amp);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                assert_eq!(done, n / 4 * 4, "the AVX2 path ran");
            }
            for j in 0..n {
                let rho = residue(&w, radius[j], frac[j]);
                let (want_total, want_amp) = if j < done { (0.25 + rho, 0.75 * (1.0 - rho)) } else { (0.25, 0.75) };
                assert_eq!((total[j].to_bits(), amp[j].to_bits()), (want_total.to_bits(), want_amp.to_bits()), "{j}");
            }
            assert!(radius.iter().zip(&frac).any(|(r, s)| residue(&w, *r, *s) > 0.0), "the test reads residue");
        }
    }
}

/// The pairs `(p[i], p[i + 1])` at four indices, as a vector of the firsts
/// and one of the seconds: four 16-byte loads and a transpose. (AVX2's gather
/// instructions did the same at a quarter of the speed here: microcode that
/// mitigates Gather Data Sampling makes them slow on many Intel parts.)
///
/// # Safety
/// The CPU has AVX2, and `p + i + 1` is readable for every index `i`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pairs(p: *const f64, at: std::arch::x86_64::__m128i) -> [std::arch::x86_64::__m256d; 2] {
    use std::arch::x86_64::*;
    let mut i = [0i32; 4];
    // SAFETY: `i` is 16 bytes; the loads are the caller's promise.
    unsafe {
        _mm_storeu_si128(i.as_mut_ptr() as *mut __m128i, at);
        let q = i.map(|k| _mm_loadu_pd(p.add(k as usize)));
        // [x0, y0, x2, y2] and [x1, y1, x3, y3]: unpacking within each
        // 128-bit lane gives [x0, x1, x2, x3] and [y0, y1, y2, y3].
        let (even, odd) = (_mm256_set_m128d(q[2], q[0]), _mm256_set_m128d(q[3], q[1]));
        [_mm256_unpacklo_pd(even, odd), _mm256_unpackhi_pd(even, odd)]
    }
}
