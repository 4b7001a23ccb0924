//! The blade's defect profile: what residue a pass leaves at each radius.
//!
//! A worn blade leaves fine streaks where its edge is nicked or lifted:
//! docs/PHYSICS.md §3 puts them 10–100 µm apart. The profile `δ(r) ∈ [0, 1]` is
//! built once from a seed: streaks as a renewal process with gaps uniform in
//! 10–100 µm, each a Gaussian of σ 2–12 µm and a strength skewed to weak
//! (`0.1 + 0.9·U³`); a few nicks (σ 20–50 µm, strong) every ~5 cm; and a
//! faint smear varying over millimetres. It is tabulated at 1 µm with two
//! running integrals, so any footprint is a tent-filtered average in O(1):
//! a texel of a millimetre sees the mean, a 12 µm patch sample sees the
//! streaks themselves, both from the same table (never upsampled from a
//! texture).

use crate::rng::{SplitMix64, hash_unit};
use std::sync::Arc;

/// Table resolution, metres.
pub const PROFILE_STEP_M: f64 = 1e-6;

/// A blade's residue profile along its length.
#[derive(Debug, Clone)]
pub struct BladeProfile {
    inner_m: f64,
    /// Running integral of δ at `inner_m + i·STEP`, in metres·(fraction).
    /// Shared (`Arc`): a blade's tables are ~9 MB and never change, so a
    /// snapshot of a wiper system for a background task costs nothing.
    integral: Arc<[f64]>,
    /// Running integral of `integral`, for the tent filter.
    integral2: Arc<[f64]>,
}

impl BladeProfile {
    /// Builds the profile of a blade spanning `inner_m … inner_m + length_m`.
    pub fn new(seed: u64, inner_m: f64, length_m: f64) -> Self {
        let n = (length_m / PROFILE_STEP_M).ceil() as usize + 1;
        let mut delta = vec![0.0f64; n];
        let mut rng = SplitMix64::new(seed ^ 0xB1ADE);
        let add = |delta: &mut [f64], at_m: f64, sigma_m: f64, strength: f64| {
            let lo = ((at_m - 4.0 * sigma_m) / PROFILE_STEP_M).floor().max(0.0) as usize;
            let hi = (((at_m + 4.0 * sigma_m) / PROFILE_STEP_M).ceil() as usize).min(n - 1);
            for (i, d) in delta.iter_mut().enumerate().take(hi + 1).skip(lo) {
                let x = (i as f64 * PROFILE_STEP_M - at_m) / sigma_m;
                *d += strength * (-0.5 * x * x).exp();
            }
        };
        // Fine streaks, 10-100 µm apart.
        let mut at = rng.next_f64() * 100e-6;
        while at < length_m {
            let sigma = 2e-6 + 10e-6 * rng.next_f64();
            let strength = 0.1 + 0.9 * rng.next_f64().powi(3);
            add(&mut delta, at, sigma, strength);
            at += 10e-6 + 90e-6 * rng.next_f64();
        }
        // Nicks in the rubber: rare, wide, strong.
        let mut at = rng.next_f64() * 0.05;
        while at < length_m {
            add(&mut delta, at, 20e-6 + 30e-6 * rng.next_f64(), 0.6 + 0.4 * rng.next_f64());
            at += 0.02 + 0.06 * rng.next_f64();
        }
        // A faint smear over millimetres: smooth value noise, 2 mm cells.
        for (i, d) in delta.iter_mut().enumerate() {
            let x = i as f64 * PROFILE_STEP_M / 2e-3;
            *d = (*d + 0.08 * value_noise(seed ^ 0x5BEA2, x)).min(1.0);
        }
        let integral = running_integral(&delta);
        let integral2 = running_integral(&integral);
        Self { inner_m, integral: integral.into(), integral2: integral2.into() }
    }

    /// Inner radius of the blade, metres.
    pub fn inner_m(&self) -> f64 {
        self.inner_m
    }

    /// Length of the blade, metres.
    pub fn length_m(&self) -> f64 {
        (self.integral.len() - 1) as f64 * PROFILE_STEP_M
    }

    fn lookup(table: &[f64], inner_m: f64, r_m: f64) -> f64 {
        let x = ((r_m - inner_m) / PROFILE_STEP_M).clamp(0.0, (table.len() - 1) as f64);
        let i = (x as usize).min(table.len() - 2);
        let f = x - i as f64;
        table[i] + f * (table[i + 1] - table[i])
    }

    /// Second integral at `r_m`, continued linearly past the blade's end
    /// (where δ = 0, the first integral is constant).
    fn integral2_at(&self, r_m: f64) -> f64 {
        let end = self.inner_m + self.length_m();
        if r_m <= self.inner_m {
            0.0
        } else if r_m >= end {
            self.integral2[self.integral2.len() - 1] + self.integral[self.integral.len() - 1] * (r_m - end)
        } else {
            Self::lookup(&self.integral2, self.inner_m, r_m)
        }
    }

    /// δ filtered at radius `r_m` by a tent of half-width `width_m` (the
    /// sample pitch): the box filter of a pixel convolved with itself, which
    /// suppresses the aliasing of streaks finer than the pitch far better
    /// than a box. Computed from the second running integral in O(1):
    /// `(I₂(r+h) − 2I₂(r) + I₂(r−h))/h²`. Below the table step it is the
    /// interpolated δ. 0 outside the blade.
    pub fn mean(&self, r_m: f64, width_m: f64) -> f64 {
        let h = width_m.max(PROFILE_STEP_M);
        let end = self.inner_m + self.length_m();
        if r_m + h <= self.inner_m || r_m - h >= end {
            return 0.0;
        }
        let v = (self.integral2_at(r_m + h) - 2.0 * self.integral2_at(r_m) + self.integral2_at(r_m - h)) / (h * h);
        v.clamp(0.0, 1.0)
    }
}

impl BladeProfile {
    /// The mean of the defect profile `δ` over each of its 1 µm cells, from
    /// the inner end outwards: the differences of its running integral, so
    /// that sums of them rebuild [`BladeProfile::mean`]'s tables exactly.
    pub fn cell_means(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.integral.windows(2).map(|w| (w[1] - w[0]) / PROFILE_STEP_M)
    }

    /// Whether `other` is this blade's profile (the same shared tables, as
    /// in a clone of the system): an uploaded copy of one serves the other.
    pub fn shares_tables_with(&self, other: &BladeProfile) -> bool {
        std::sync::Arc::ptr_eq(&self.integral, &other.integral)
    }
}

/// The blade profile pre-filtered at one footprint (a texture's texel),
/// tabulated at 1/16 of it: a texel lookup is one linear interpolation in
/// a table that fits in cache, instead of three far-apart reads of the
/// 1 µm integrals (38 % of a texture frame before, by perf).
#[derive(Debug, Clone, PartialEq)]
pub struct FilteredProfile {
    start_m: f64,
    end_m: f64,
    inv_step: f64,
    values: Vec<f32>,
}

impl FilteredProfile {
    /// Radius of the table's first point, metres.
    pub fn start_m(&self) -> f64 {
        self.start_m
    }

    /// Radius from which the filtered profile is zero, metres.
    pub fn end_m(&self) -> f64 {
        self.end_m
    }

    /// Spacing of the table's points, metres (1/16 of the footprint).
    pub fn step_m(&self) -> f64 {
        1.0 / self.inv_step
    }

    /// The filtered profile at `start_m + k·step_m`, `k` = 0, 1, …
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// δ filtered at this table's footprint at radius `r_m` (0 off the blade).
    #[inline]
    pub fn at(&self, r_m: f64) -> f64 {
        // Exactly zero where the exact filter is (beyond the blade ± h).
        if !(r_m > self.start_m && r_m < self.end_m) {
            return 0.0;
        }
        let x = (r_m - self.start_m) * self.inv_step;
        if x >= (self.values.len() - 1) as f64 {
            return 0.0;
        }
        let i = x as usize;
        let f = (x - i as f64) as f32;
        (self.values[i] + f * (self.values[i + 1] - self.values[i])) as f64
    }
}

impl BladeProfile {
    /// Tabulates [`BladeProfile::mean`] at footprint `width_m` (> 0).
    pub fn filtered(&self, width_m: f64) -> FilteredProfile {
        let h = width_m.max(PROFILE_STEP_M);
        let step = h / 16.0;
        let start_m = self.inner_m - h;
        let count = ((self.length_m() + 2.0 * h) / step).ceil() as usize + 2;
        let values = (0..count).map(|k| self.mean(start_m + k as f64 * step, h) as f32).collect();
        FilteredProfile { start_m, end_m: self.inner_m + self.length_m() + h, inv_step: 1.0 / step, values }
    }
}

/// [`BladeProfile::mean`] at one footprint over a range of radii, as the
/// piecewise-linear function it is: `I₂` is linear between its 1 µm
/// samples, so `(I₂(r+h) − 2I₂(r) + I₂(r−h))/h²` is linear in `r` wherever
/// none of `r`, `r ± h` crosses a sample, i.e. between knots at the offsets
/// 0, `frac(h/step)` and `1 − frac(h/step)` of each 1 µm cell. Tabulated at
/// those knots it is [`BladeProfile::mean`] itself up to the rounding of
/// that second difference (tested), read with one interpolation instead of three far-apart ones: what
/// a micro patch of 262 144 samples per source pays per sample.
#[derive(Debug, Clone)]
pub struct TentTable {
    /// Radius of cell 0's first knot (a 1 µm sample of the profile), metres.
    pub(crate) r0_m: f64,
    /// The two inner knots of every cell, as fractions of the cell, a ≤ b.
    pub(crate) knots: [f64; 2],
    /// Per segment (three a cell): the value at its first knot and the
    /// slope per cell fraction, interleaved.
    pub(crate) segments: Vec<[f64; 2]>,
    /// Radii outside which the filtered profile is exactly 0.
    pub(crate) zero_below_m: f64,
    pub(crate) zero_above_m: f64,
    /// The largest cell coordinate read: just below the number of cells.
    pub(crate) last_x: f64,
}

impl TentTable {
    /// δ filtered at this table's footprint at radius `r_m`, in [0, 1]
    /// (0 off the blade; radii outside the tabulated range read its ends).
    /// Branch-free, so that a row of samples runs several to an instruction.
    #[inline(always)]
    pub fn at(&self, r_m: f64) -> f64 {
        let inside = r_m > self.zero_below_m && r_m < self.zero_above_m;
        let x = ((r_m - self.r0_m) * (1.0 / PROFILE_STEP_M)).clamp(0.0, self.last_x);
        // SAFETY: x is finite and in [0, cells) after the clamp (NaN radii
        // cannot occur: they come from sqrt of a sum of squares of finite
        // glass coordinates), so it fits an i32 (cells < 2^31).
        let k = unsafe { x.to_int_unchecked::<i32>() } as usize;
        let f = x - k as f64;
        let [a, b] = self.knots;
        let (above_a, above_b) = (f >= a, f >= b);
        let seg = 3 * k + above_a as usize + above_b as usize;
        let start = if above_b {
            b
        } else if above_a {
            a
        } else {
            0.0
        };
        // SAFETY: k < cells and seg < 3·cells = segments.len().
        let [v, slope] = unsafe { *self.segments.get_unchecked(seg) };
        let value = (v + (f - start) * slope).clamp(0.0, 1.0);
        if inside { value } else { 0.0 }
    }
}

impl BladeProfile {
    /// [`BladeProfile::mean`] at footprint `width_m` tabulated exactly over
    /// radii `r_lo_m … r_hi_m` (see [`TentTable`]).
    pub fn tent_table(&self, width_m: f64, r_lo_m: f64, r_hi_m: f64) -> TentTable {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.tent_table_avx2(width_m, r_lo_m, r_hi_m) };
        }
        self.tent_table_body(width_m, r_lo_m, r_hi_m)
    }

    /// [`Self::tent_table`] compiled for AVX2: its passes are plain loops
    /// over the cells, four at a time there (two in the baseline build).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn tent_table_avx2(&self, width_m: f64, r_lo_m: f64, r_hi_m: f64) -> TentTable {
        self.tent_table_body(width_m, r_lo_m, r_hi_m)
    }

    #[inline(always)]
    fn tent_table_body(&self, width_m: f64, r_lo_m: f64, r_hi_m: f64) -> TentTable {
        let h = width_m.max(PROFILE_STEP_M);
        let end = self.inner_m + self.length_m();
        let (lo, hi) = (r_lo_m.max(self.inner_m - h), r_hi_m.min(end + h).max(r_lo_m.max(self.inner_m - h)));
        // Cells on the profile's own 1 µm lattice, anchored at the inner end.
        let k0 = ((lo - self.inner_m) / PROFILE_STEP_M).floor() - 1.0;
        let k1 = ((hi - self.inner_m) / PROFILE_STEP_M).ceil() + 1.0;
        let r0_m = self.inner_m + k0 * PROFILE_STEP_M;
        let cells = (k1 - k0).max(1.0) as usize;
        let hs = h / PROFILE_STEP_M;
        let fh = hs.fract();
        let knots = [fh.min(1.0 - fh), fh.max(1.0 - fh)];
        // I₂ on the lattice the knots and the knots ± h fall between, from
        // cell −(⌊h⌋ + 2) to cells + ⌊h⌋ + 3 (continued as integral2_at is:
        // 0 below the blade, linearly beyond it).
        let m = hs.floor() as i64;
        let q_lo = -(m + 2);
        let last = self.integral2.len() as i64 - 1;
        let lattice: Vec<f64> = (q_lo..=cells as i64 + m + 3)
            .map(|q| {
                let i = k0 as i64 + q;
                if i <= 0 {
                    0.0
                } else if i >= last {
                    self.integral2[last as usize] + self.integral[last as usize] * (i - last) as f64 * PROFILE_STEP_M
                } else {
                    self.integral2[i as usize]
                }
            })
            .collect();
        let at = |o: f64, count: usize| filter_at_offset(&lattice, q_lo, hs, h, o, count);
        let (at_0, at_a, at_b) = (at(0.0, cells + 1), at(knots[0], cells), at(knots[1], cells));
        // Each segment starts at the value of its first end; its slope per
        // cell fraction is computed one kind of segment at a time, so that
        // the divisions run side by side.
        let ends = [&at_0[..cells], &at_a[..], &at_b[..], &at_0[1..]];
        let offsets = [0.0, knots[0], knots[1], 1.0];
        let mut slopes = [vec![0.0; cells], vec![0.0; cells], vec![0.0; cells]];
        for (s, slope) in slopes.iter_mut().enumerate() {
            let width = offsets[s + 1] - offsets[s];
            if width > 0.0 {
                for ((o, a), b) in slope.iter_mut().zip(ends[s]).zip(ends[s + 1]) {
                    *o = (b - a) / width;
                }
            }
        }
        let mut segments = vec![[0.0; 2]; 3 * cells];
        for (k, cell) in segments.chunks_exact_mut(3).enumerate() {
            for (s, segment) in cell.iter_mut().enumerate() {
                *segment = [ends[s][k], slopes[s][k]];
            }
        }
        let last_x = cells as f64 * (1.0 - f64::EPSILON);
        TentTable { r0_m, knots, segments, zero_below_m: self.inner_m - h, zero_above_m: end + h, last_x }
    }
}

/// The unclamped filter at offset `o` (cell fractions) of `count` cells:
/// the second difference of I₂ (`lattice`, from cell `q_lo`) at ±`hs`
/// cells over `h`², three interpolations whose fractions are the same for
/// every cell, so each pass is a plain loop. Functions of their own (not
/// closures) so that they are compiled into [`BladeProfile::tent_table`]'s
/// AVX2 copy: a closure was compiled for the baseline target.
#[inline(always)]
fn filter_at_offset(lattice: &[f64], q_lo: i64, hs: f64, h: f64, o: f64, count: usize) -> Vec<f64> {
    let (plus, mid, minus) = (
        lerp_at(lattice, q_lo, o + hs, count),
        lerp_at(lattice, q_lo, o, count),
        lerp_at(lattice, q_lo, o - hs, count),
    );
    let inv_h2 = 1.0 / (h * h);
    let mut out = plus;
    for ((p, c), q) in out.iter_mut().zip(&mid).zip(&minus) {
        *p = (*p - 2.0 * c + q) * inv_h2;
    }
    out
}

/// I₂ (`lattice`, from cell `q_lo`) interpolated at `c` cells past each of
/// `count` cells; the fraction is the same for all of them.
#[inline(always)]
fn lerp_at(lattice: &[f64], q_lo: i64, c: f64, count: usize) -> Vec<f64> {
    let i = c.floor();
    let phi = c - i;
    let start = (i as i64 - q_lo) as usize;
    let (p, q) = (&lattice[start..start + count], &lattice[start + 1..start + 1 + count]);
    let mut out = vec![0.0; count];
    for ((o, a), b) in out.iter_mut().zip(p).zip(q) {
        *o = a + phi * (b - a);
    }
    out
}

/// Trapezoid running integral of samples `PROFILE_STEP_M` apart, from 0.
fn running_integral(values: &[f64]) -> Vec<f64> {
    let mut acc = 0.0;
    std::iter::once(0.0)
        .chain(values.windows(2).map(|w| {
            acc += 0.5 * (w[0] + w[1]) * PROFILE_STEP_M;
            acc
        }))
        .collect()
}

/// Smooth value noise in [0, 1]: hashed lattice values at integers of `x`,
/// blended with a smoothstep.
pub fn value_noise(seed: u64, x: f64) -> f64 {
    let i = x.floor();
    let f = x - i;
    let s = f * f * (3.0 - 2.0 * f);
    let a = hash_unit(seed, i as i64 as u64);
    let b = hash_unit(seed, (i as i64 + 1) as u64);
    a + s * (b - a)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact table against the filter it tabulates, over the whole blade
    /// and past both ends, at footprints that put the knots anywhere in a
    /// cell: on the lattice (5 µm, 1 µm), below it (0.4 µm reads 1 µm),
    /// between (a 512² patch's 11.71875 µm, 37.3 µm).
    #[test]
    fn the_tent_table_is_the_tent_filter() {
        let blade = BladeProfile::new(7, 0.12, 0.6);
        let mut rng = SplitMix64::new(3);
        for width in [11.71875e-6, 5e-6, 1e-6, 0.4e-6, 37.3e-6] {
            for (lo, hi) in [(0.119, 0.131), (0.40, 0.41), (0.715, 0.73)] {
                let table = blade.tent_table(width, lo, hi);
                let mut worst = 0.0f64;
                for _ in 0..20_000 {
                    let r = lo + (hi - lo) * rng.next_f64();
                    worst = worst.max((table.at(r) - blade.mean(r, width)).abs());
                }
                // The filter is a second difference of I₂ over h², so its own
                // rounding is a few ε·I₂/h², growing along the blade: 1e-10
                // near the inner end and 3e-7 at 0.72 m for 11.7 µm, 5e-5 for
                // point sampling. Measured, the two differ by 30-70 % of that
                // bound; a real error in the table (a knot misplaced, a cell
                // off by one) would show at the scale of δ itself.
                let h = width.max(PROFILE_STEP_M);
                let rounding = 8.0 * f64::EPSILON * blade.integral2_at(hi + h) / (h * h);
                assert!(
                    worst <= rounding + 1e-12,
                    "width {width:e}, radii {lo}..{hi}: off by {worst:e} ({rounding:e})"
                );
            }
        }
    }
}
