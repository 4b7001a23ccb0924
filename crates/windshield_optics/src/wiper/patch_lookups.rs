//! The table lookups of the micro patch's row kernel (`patch_kernel.rs`):
//! per sample, ρ = the blade profile filtered at the sample's footprint, at
//! its radius, times the stroke accumulation `A(s)` at its sweep fraction
//! (with the current stroke's pass where the blade has passed `s`), 0
//! outside the sweep. [`residue`] is one sample, the reference; the AVX2 and
//! AVX-512 copies do four and eight at a time with the same operations in
//! the same order, so the same bits (tested sample by sample below).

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

/// ρ of one sample at radius `r` and sweep fraction `s`: the filtered
/// profile times `A(s)` (with the current stroke's pass where the blade has
/// passed `s`), 0 outside the sweep.
#[inline(always)]
pub(super) fn residue(w: &RowWiper, r: f64, s: f64) -> f64 {
    let delta = w.tent.at(r);
    let passed = w.current.is_some_and(|(stroke, reached)| stroke.has_passed(s, reached));
    let a = w.cells.at(s, passed);
    if (0.0..=1.0).contains(&s) { delta * a } else { 0.0 }
}

/// [`residue`] four samples at a time with AVX2, the same
/// operations in the same order (so the same bits), added into the row:
/// `total += ρ`, `amp *= 1 − ρ`, or where `first` (the row's first wiper,
/// `total` and `amp` not yet written) `total = 0 + ρ`, `amp = 1 − ρ`, the
/// same values without the row's fill and loads. Returns how many samples
/// it did (a multiple of four; 0 without AVX2). `radius` and `frac` are
/// overwritten.
#[inline(always)]
pub(super) fn lookups_simd(
    w: &RowWiper,
    radius: &mut [f64],
    frac: &mut [f64],
    total: &mut [f64],
    amp: &mut [f64],
    first: bool,
) -> usize {
    let c = w.cells;
    assert!(c.coef.len() == 2 * c.cells + 1 && c.cells >= 1 && c.cells < 1 << 29, "chatter cells: {}", c.cells);
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU has the three AVX-512 parts used (checked above);
        // see the function for the bounds of every read.
        return unsafe {
            if first {
                lookups_avx512::<true>(w, radius, frac, total, amp)
            } else {
                lookups_avx512::<false>(w, radius, frac, total, amp)
            }
        };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above); see the function for the
        // bounds of every read.
        return unsafe {
            if first {
                lookups_avx2::<true>(w, radius, frac, total, amp)
            } else {
                lookups_avx2::<false>(w, radius, frac, total, amp)
            }
        };
    }
    let _ = (radius, frac, total, amp, first);
    0
}

/// Whether the CPU has what [`lookups_avx512`] uses: AVX-512 F, VL and DQ.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn has_avx512() -> bool {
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
unsafe fn lookups_avx2<const FIRST: bool>(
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
                let (tp, ap) = (total.as_mut_ptr().add(j), amp.as_mut_ptr().add(j));
                if FIRST {
                    // 0 + ρ, not ρ: the sum's own bits (a −0 becomes +0).
                    _mm256_storeu_pd(tp, _mm256_add_pd(zero, rho));
                    _mm256_storeu_pd(ap, _mm256_sub_pd(one, rho));
                } else {
                    _mm256_storeu_pd(tp, _mm256_add_pd(_mm256_loadu_pd(tp), rho));
                    _mm256_storeu_pd(ap, _mm256_mul_pd(_mm256_loadu_pd(ap), _mm256_sub_pd(one, rho)));
                }
            }
            j += 4;
        }
        start = end;
    }
    n
}

/// [`lookups_avx2`] eight samples at a time with AVX-512: the same
/// operations on twice the lanes, the comparisons as mask registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
unsafe fn lookups_avx512<const FIRST: bool>(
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
        unsafe { lookups_avx512_with::<true, FIRST>(w, radius, frac, total, amp) }
    } else {
        // SAFETY: the caller's promise.
        unsafe { lookups_avx512_with::<false, FIRST>(w, radius, frac, total, amp) }
    }
}

/// [`lookups_avx512`] with the chatter cells' entries read by a permute
/// (`PERMUTE`, at most eight entries) or from memory.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
unsafe fn lookups_avx512_with<const PERMUTE: bool, const FIRST: bool>(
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
                let (tp, ap) = (total.as_mut_ptr().add(j), amp.as_mut_ptr().add(j));
                if FIRST {
                    _mm512_storeu_pd(tp, _mm512_add_pd(zero, rho));
                    _mm512_storeu_pd(ap, _mm512_sub_pd(one, rho));
                } else {
                    _mm512_storeu_pd(tp, _mm512_add_pd(_mm512_loadu_pd(tp), rho));
                    _mm512_storeu_pd(ap, _mm512_mul_pd(_mm512_loadu_pd(ap), _mm512_sub_pd(one, rho)));
                }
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
                // Each path adds into a row (`false`) or writes a row's
                // first values (`true`: 0 + ρ and 1 − ρ).
                let mut paths: Vec<(&str, Lookups, usize, bool)> = Vec::new();
                #[cfg(target_arch = "x86_64")]
                {
                    if std::arch::is_x86_feature_detected!("avx2") {
                        paths.push(("avx2", lookups_avx2::<false>, n / 4 * 4, false));
                        paths.push(("avx2, first", lookups_avx2::<true>, n / 4 * 4, true));
                    }
                    if has_avx512() {
                        paths.push(("avx512", lookups_avx512::<false>, n / 8 * 8, false));
                        paths.push(("avx512, first", lookups_avx512::<true>, n / 8 * 8, true));
                        let memory = lookups_avx512_with::<false, false>;
                        paths.push(("avx512, cells from memory", memory, n / 8 * 8, false));
                        let memory = lookups_avx512_with::<false, true>;
                        paths.push(("avx512, cells from memory, first", memory, n / 8 * 8, true));
                    }
                }
                for (name, lookups, expected, first) in paths {
                    let (mut total, mut amp) = (vec![0.25; n], vec![0.75; n]);
                    // SAFETY: the CPU has what the path needs (checked above).
                    let done = unsafe { lookups(&w, &mut radius.clone(), &mut frac.clone(), &mut total, &mut amp) };
                    assert_eq!(done, expected, "the {name} path's samples");
                    for j in 0..n {
                        let rho = residue(&w, radius[j], frac[j]);
                        let (want_total, want_amp) = match (j < done, first) {
                            (true, false) => (0.25 + rho, 0.75 * (1.0 - rho)),
                            (true, true) => (0.0 + rho, 1.0 * (1.0 - rho)),
                            (false, _) => (0.25, 0.75),
                        };
                        let got = (total[j].to_bits(), amp[j].to_bits());
                        assert_eq!(got, (want_total.to_bits(), want_amp.to_bits()), "{name}, sample {j}");
                    }
                }
                assert!(radius.iter().zip(&frac).any(|(r, s)| residue(&w, *r, *s) > 0.0), "the test reads residue");
            }
        }
    }
}
