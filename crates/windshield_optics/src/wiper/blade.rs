//! The blade's defect profile: what residue a pass leaves at each radius.
//!
//! A worn blade leaves fine streaks where its edge is nicked or lifted:
//! PHYSICS.md §3 puts them 10–100 µm apart. The profile `δ(r) ∈ [0, 1]` is
//! built once from a seed: streaks as a renewal process with gaps uniform in
//! 10–100 µm, each a Gaussian of σ 2–12 µm and a strength skewed to weak
//! (`0.1 + 0.9·U³`); a few nicks (σ 20–50 µm, strong) every ~5 cm; and a
//! faint smear varying over millimetres. It is tabulated at 1 µm with its
//! running integral, so any footprint is a box average in O(1): a texel of a
//! millimetre sees the mean, a 12 µm patch sample sees the streaks
//! themselves, both from the same table (never upsampled from a texture).

use crate::rng::{SplitMix64, hash_unit};

/// Table resolution, metres.
pub const PROFILE_STEP_M: f64 = 1e-6;

/// A blade's residue profile along its length.
#[derive(Debug, Clone)]
pub struct BladeProfile {
    inner_m: f64,
    /// Running integral of δ at `inner_m + i·STEP`, in metres·(fraction).
    integral: Vec<f64>,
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
        let mut integral = Vec::with_capacity(n);
        let mut acc = 0.0;
        integral.push(0.0);
        for w in delta.windows(2) {
            acc += 0.5 * (w[0] + w[1]) * PROFILE_STEP_M;
            integral.push(acc);
        }
        Self { inner_m, integral }
    }

    /// Inner radius of the blade, metres.
    pub fn inner_m(&self) -> f64 {
        self.inner_m
    }

    /// Length of the blade, metres.
    pub fn length_m(&self) -> f64 {
        (self.integral.len() - 1) as f64 * PROFILE_STEP_M
    }

    fn integral_at(&self, r_m: f64) -> f64 {
        let x = ((r_m - self.inner_m) / PROFILE_STEP_M).clamp(0.0, (self.integral.len() - 1) as f64);
        let i = (x as usize).min(self.integral.len() - 2);
        let f = x - i as f64;
        self.integral[i] + f * (self.integral[i + 1] - self.integral[i])
    }

    /// Mean of δ over radii `r_m ± half_width_m` (0 outside the blade); for
    /// footprints below the table step, the linearly interpolated δ.
    pub fn mean(&self, r_m: f64, half_width_m: f64) -> f64 {
        let h = half_width_m.max(0.5 * PROFILE_STEP_M);
        let (lo, hi) = (r_m - h, r_m + h);
        let end = self.inner_m + self.length_m();
        if hi <= self.inner_m || lo >= end {
            return 0.0;
        }
        ((self.integral_at(hi) - self.integral_at(lo)) / (2.0 * h)).clamp(0.0, 1.0)
    }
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
