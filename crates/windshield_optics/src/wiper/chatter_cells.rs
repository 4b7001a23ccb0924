//! A wiper's stroke accumulation `A(s)` over the chatter cells a patch
//! spans, exactly: two numbers a cell.
//!
//! Every stroke's chatter is value noise over the same cells of the arc
//! (1.5° each, [`super::blade::value_noise`]): in cell `c`, at the fraction
//! `f` of the cell, `m = 0.7 + 0.3·(h_c + σ(f)·(h_{c+1} − h_c))` with `h` the
//! stroke's hashed lattice values and `σ(f) = f²(3 − 2f)` the smoothstep.
//! The strokes share the cells and the smoothstep, so their weighted sum is
//! one such blend too: `A = c₀ + c₁·σ(f)`, with `c₀ = Σ w·(0.7 + 0.3·h_c)`
//! and `c₁ = 0.3·Σ w·(h_{c+1} − h_c)` over the chatter terms. Where the
//! stroke in progress has passed a sample, `A ← g·m + (1 − e)·A` is a blend
//! of the same kind with its own two numbers. A patch of millimetres spans
//! one or two cells, so its whole `A(s)` is a handful of numbers, built from
//! two hashes a stroke and a cell, and read with one smoothstep a sample
//! (the 257-point table this replaced needed a chatter evaluation per point
//! and stroke, and was exact only to its interpolation, about 1e-9).

use super::{CHATTER_CELL_RAD, NEGLIGIBLE_WEIGHT, WiperSystem};
use crate::rng::hash_unit;

/// `A(s)` of one wiper over a range of chatter cells: in cell `first + k`,
/// `A = coef[k][0] + coef[k][1]·σ(f)` over completed strokes, and
/// `coef[cells + k]` with the stroke in progress's pass; `coef[2·cells]` is
/// zero (what the row kernel reads for a sample outside the sweep).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ChatterCells {
    /// Chatter cells per unit of sweep fraction: `|sweep| / 1.5°`.
    pub x_per_frac: f64,
    /// Index of the first cell (≥ 0).
    pub first: f64,
    /// Cells held (≥ 1).
    pub cells: usize,
    /// `[c₀, c₁]` per cell, completed strokes first, then with the pass,
    /// then one zero entry.
    pub coef: Vec<[f64; 2]>,
}

impl ChatterCells {
    /// Cell coordinate `x` clamped to the cells held, so that its integer
    /// part picks a held cell (samples past the ends, only ever outside the
    /// sweep or within rounding of it, read the end cells' blends).
    #[inline(always)]
    pub fn clamp_x(&self, s: f64) -> f64 {
        (s * self.x_per_frac).clamp(self.first, (self.first + self.cells as f64) * (1.0 - f64::EPSILON))
    }

    /// `A(s)` (with the pass where `passed`); callers zero it outside the
    /// sweep (`s ∉ [0, 1]`).
    #[inline(always)]
    pub fn at(&self, s: f64, passed: bool) -> f64 {
        let x = self.clamp_x(s);
        // x ≥ first ≥ 0, so truncation is the floor.
        let cell = x as i64 as f64;
        let f = x - cell;
        let k = ((cell - self.first) as usize).min(self.cells - 1) + if passed { self.cells } else { 0 };
        let [c0, c1] = self.coef[k];
        c0 + c1 * (f * f * (3.0 - 2.0 * f))
    }
}

/// One wiper's view of a patch: where it lies about the pivot, and `A(s)`
/// over the chatter cells it spans.
pub(super) struct AccumulationTable {
    pub cells: ChatterCells,
    /// Radii the patch spans about the pivot, metres (its boundary's, with
    /// a sample's margin).
    pub r_range: [f64; 2],
    /// The blade never reaches the patch: the wiper adds nothing.
    pub misses: bool,
    /// Unit vector from the pivot to the patch centre, for the fast angle.
    pub toward_center: [f64; 2],
    /// Sweep fraction of the patch centre.
    pub center_frac: f64,
    /// Whether the patch is small enough against its radius for the fast
    /// angle (offset |δ| ≤ 0.05: the angle's series of `patch_kernel` errs
    /// by < δ⁷/7 ≈ 1e-10).
    pub fast_angle: bool,
}

impl AccumulationTable {
    /// Whether the wiper leaves every sample of the patch as it is (ρ = 0
    /// exactly): its blade misses the patch, or `A(s)` is zero over every
    /// cell the patch spans, with and without the stroke in progress.
    pub(super) fn adds_nothing(&self) -> bool {
        self.misses || self.cells.coef.iter().all(|c| *c == [0.0; 2])
    }
}

impl WiperSystem {
    /// Whether every sample of the `n`² patch of side `size_m` centred at
    /// `center` (glass metres) has a transmittance of exactly 1, as
    /// [`WiperSystem::micro_patch`] would give it: every blade misses the
    /// patch or has left nothing where it passed (no stroke has deposited
    /// residue yet). It takes no sample, only each blade's cells over the
    /// patch; around a pivot, where a patch has none, and for a patch
    /// `micro_patch` refuses, it says no.
    pub fn is_clear(&self, center: [f64; 2], size_m: f64, n: usize) -> bool {
        self.check_patch(center, size_m, n).is_ok()
            && (self.deposited_nothing()
                || self
                    .accumulation_tables(&Self::patch_grid(center, size_m, n))
                    .iter()
                    .all(|t| t.as_ref().is_some_and(AccumulationTable::adds_nothing)))
    }

    /// No stroke, done or in progress, has deposited residue: every term
    /// of every `A(s)` is zero, so the whole glass is clear (new glass, or
    /// blades that only ever ran dry).
    fn deposited_nothing(&self) -> bool {
        self.history.iter().all(|s| s.deposit == 0.0) && self.current_stroke().is_none_or(|s| s.deposit == 0.0)
    }

    /// Wiper `w`'s [`ChatterCells`] over sweep fractions `lo … hi` (clamped
    /// to the sweep), with the stroke in progress's pass.
    pub(crate) fn chatter_cells(&self, w: usize, lo: f64, hi: f64) -> ChatterCells {
        let wiper = &self.wipers[w];
        let x_per_frac = wiper.arm.sweep_rad.abs() / CHATTER_CELL_RAD;
        let (lo, hi) = (lo.clamp(0.0, 1.0), hi.clamp(0.0, 1.0).max(lo.clamp(0.0, 1.0)));
        let first = (lo * x_per_frac).floor();
        let cells = ((hi * x_per_frac).floor() - first) as usize + 1;
        // The completed strokes' terms, newest first, cut where their
        // weight is negligible (as WiperSystem::accumulation sums them).
        let mut terms = Vec::new();
        let mut weight = 1.0;
        for s in self.history.iter().rev() {
            if weight < NEGLIGIBLE_WEIGHT {
                break;
            }
            terms.push((self.chatter_seed(w, s), weight * s.deposit));
            weight *= 1.0 - s.removal;
        }
        let blend = |seed: u64, cell: u64, weight: f64| {
            let (a, b) = (hash_unit(seed, cell), hash_unit(seed, cell + 1));
            [weight * (0.7 + 0.3 * a), weight * 0.3 * (b - a)]
        };
        let mut coef: Vec<[f64; 2]> = (0..cells)
            .map(|k| {
                let cell = first as u64 + k as u64;
                terms.iter().fold([0.0, 0.0], |[c0, c1], &(seed, weight)| {
                    let [d0, d1] = blend(seed, cell, weight);
                    [c0 + d0, c1 + d1]
                })
            })
            .collect();
        for k in 0..cells {
            let [c0, c1] = coef[k];
            coef.push(match self.current_stroke() {
                Some(s) => {
                    let [d0, d1] = blend(self.chatter_seed(w, &s), first as u64 + k as u64, s.deposit);
                    [d0 + (1.0 - s.removal) * c0, d1 + (1.0 - s.removal) * c1]
                }
                None => [c0, c1],
            });
        }
        coef.push([0.0, 0.0]);
        ChatterCells { x_per_frac, first, cells, coef }
    }
}

#[cfg(test)]
mod tests {
    use super::super::WiperMode;
    use super::*;

    /// `A(s)` summed stroke by stroke from the chatter itself: the completed
    /// strokes newest first, cut as the cells cut them, then the pass.
    fn by_strokes(glass: &WiperSystem, w: usize, s: f64, passed: bool) -> f64 {
        let wiper = &glass.wipers[w];
        let (mut weight, mut acc) = (1.0, 0.0);
        for stroke in glass.history.iter().rev() {
            if weight < NEGLIGIBLE_WEIGHT {
                break;
            }
            acc += weight * stroke.deposit * glass.chatter(wiper, stroke, s);
            weight *= 1.0 - stroke.removal;
        }
        match glass.current_stroke() {
            Some(pass) if passed => pass.deposit * glass.chatter(wiper, &pass, s) + (1.0 - pass.removal) * acc,
            _ => acc,
        }
    }

    /// The cells against the stroke sum, at fractions across several cells,
    /// mid-stroke (both sides of the blade) and with the blades parked.
    #[test]
    fn cells_give_the_stroke_sum() {
        for moving in [true, false] {
            let mut glass = WiperSystem::night_after_rain(7);
            glass.set_mode(if moving { WiperMode::Low } else { WiperMode::Off }).unwrap();
            glass.advance(0.3);
            let current = glass.current_stroke().map(|s| (s, s.fraction_at(glass.time_s)));
            assert_eq!(current.is_some(), moving, "a stroke in progress: {moving}");
            for w in 0..glass.wipers.len() {
                let cells = glass.chatter_cells(w, 0.01, 0.47);
                assert!(cells.cells >= 3, "the range spans several cells");
                let (mut worst, mut sides) = (0.0f64, [false; 2]);
                for k in 0..=4000 {
                    let s = 0.01 + 0.46 * k as f64 / 4000.0;
                    let passed = current.is_some_and(|(stroke, reached)| stroke.has_passed(s, reached));
                    sides[passed as usize] = true;
                    worst = worst.max((cells.at(s, passed) - by_strokes(&glass, w, s, passed)).abs());
                }
                assert!(worst < 1e-14, "wiper {w}: cells differ from the stroke sum by {worst:e}");
                assert!(!moving || sides == [true; 2], "both sides of the blade read: {sides:?}");
            }
        }
    }

    /// `is_clear` says yes only where every sample of the micro patch is
    /// exactly 1: on new glass, off the blades' reach after a night's rain,
    /// and at random patches across the glass, parked and mid-stroke; and
    /// it says no where a blade has left residue.
    #[test]
    fn clear_patches_are_exactly_clear() {
        use crate::rng::SplitMix64;
        let all_one = |glass: &WiperSystem, c: [f64; 2], size: f64, n: usize| {
            let t = glass.micro_patch(c, size, n, None, crate::HELIUM_D_M).expect("a patch");
            t.data().iter().all(|z| z.re == 1.0 && z.im == 0.0)
        };
        let arms = [WiperSystem::driver_arm(), WiperSystem::passenger_tandem_arm()];
        let new = WiperSystem::try_new(&arms, [1.4, 0.75], 7).expect("a system");
        let center = new.default_patch_center_m();
        assert!(new.is_clear(center, 6e-3, 64) && all_one(&new, center, 6e-3, 64), "new glass");
        let mut glass = WiperSystem::night_after_rain(7);
        assert!(!glass.is_clear(center, 6e-3, 64) && !all_one(&glass, center, 6e-3, 64), "the driver's sweep");
        // The top corner above the passenger's blade, beyond both blades' reach.
        assert!(glass.is_clear([1.38, 0.72], 6e-3, 64) && all_one(&glass, [1.38, 0.72], 6e-3, 64), "off the blades");
        let mut rng = SplitMix64::new(3);
        for moving in [false, true] {
            if moving {
                glass.set_mode(WiperMode::Low).expect("a mode");
                glass.advance(0.4);
                assert!(glass.current_stroke().is_some(), "mid-stroke");
            }
            let (mut clear, mut not) = (0, 0);
            for _ in 0..300 {
                let c = [1.4 * rng.next_f64(), 0.75 * rng.next_f64()];
                let size = 1e-3 + 5e-3 * rng.next_f64();
                if glass.is_clear(c, size, 32) {
                    assert!(all_one(&glass, c, size, 32), "clear at {c:?} ({size} m) but not all 1");
                    clear += 1;
                } else {
                    not += 1;
                }
            }
            assert!(clear > 20 && not > 20, "both kinds tried: {clear} clear, {not} not");
        }
    }
}
