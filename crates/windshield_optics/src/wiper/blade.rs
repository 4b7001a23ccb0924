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
