//! A micro patch described for an evaluator outside this crate: the plugin's
//! GPU kernel evaluates the same residue as [`WiperSystem::micro_patch`]
//! from these numbers and from two kinds of data that change rarely, each
//! blade's cell means ([`super::blade::BladeProfile::cell_means`], new only with a new
//! blade) and each wiper's chatter terms ([`WiperSystem::chatter_terms`],
//! new only when a stroke ends).
//!
//! The residue of wiper `w` at a sample is `ρ = δ_h(r)·A(s)`:
//! - `δ_h(r)` is the blade profile tent-filtered at half-width `h`
//!   ([`super::blade::BladeProfile::mean`]): with `c_k` the mean of `δ` over the profile's
//!   1 µm cell `k` (zero off the blade), `I₁` the running sum of `c` and `I₂`
//!   the running trapezoid sum of `I₁` (both in cell units, from 0 at the
//!   blade's inner end), `δ_h = (Ĩ₂(x + H) − 2Ĩ₂(x) + Ĩ₂(x − H))/H²`, with
//!   `x = (r − inner)/1 µm`, `H = h/1 µm` and `Ĩ₂` the linear interpolant of
//!   `I₂`, clamped to [0, 1] and zero unless `−H < x < cells + H`. A second
//!   difference ignores any linear term, so an evaluator may sum `c` from a
//!   base next to `x` instead of from the inner end: in f32 that keeps every
//!   term near 1 instead of near 10⁵.
//! - `A(s)` at sweep fraction `s ∈ [0, 1]` is `Σ weight·m(seed, s)` over the
//!   chatter terms, with the chatter `m = 0.7 + 0.3·value_noise(seed,
//!   s·|sweep|/1.5°)` ([`super::blade::value_noise`] over
//!   [`crate::rng::hash_unit`]); where the stroke in progress has passed `s`,
//!   `A ← deposit·m(current seed, s) + (1 − removal)·A`. An evaluator may
//!   tabulate `A` at [`TABLE_POINTS`] points over the patch and interpolate
//!   linearly (the stroke's edge then still falls exactly between samples,
//!   since the two tables are chosen per sample); the interpolation errs by
//!   up to about 3e-7 where a chatter cell's edge crosses the patch (the
//!   smoothstep's curvature jumps there). The CPU evaluates `A` exactly,
//!   cell by cell.
//! - The sample's radius and sweep fraction come from its offset `o` from
//!   the patch centre: `along = r_c + o·e`, `across = e × o` (with `e` the
//!   unit vector from the pivot to the centre), `r = √(along² + across²)`,
//!   `s = s_c + atan(across/along)/sweep`.
//!
//! The amplitude is `Π_w (1 − ρ_w)`; a film adds the phase
//! `2π(n − 1)·thickness·Σρ/λ`.

use super::blade::PROFILE_STEP_M;
use super::patch::{PatchSampling, SampleGrid, TABLE_LEN};
use super::{CHATTER_CELL_RAD, NEGLIGIBLE_WEIGHT, Stroke, WiperSystem};
use crate::error::OpticsError;

/// One completed stroke's share of a wiper's `A(s)`: `weight·m(seed, s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChatterTerm {
    /// Seed of the stroke's chatter along this wiper's arc.
    pub seed: u64,
    /// The stroke's deposit times what the newer strokes left of it, in [0, 1].
    pub weight: f64,
}

/// The stroke in progress as one wiper's table sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentPass {
    /// Seed of this stroke's chatter along this wiper's arc.
    pub seed: u64,
    /// Residue deposited by the pass, in [0, 1].
    pub deposit: f64,
    /// Fraction of the older residue the pass removes, in [0, 1].
    pub removal: f64,
    /// Whether the stroke runs away from the parked position (then it has
    /// passed every `s ≤ reached`; otherwise every `s ≥ reached`).
    pub outward: bool,
    /// Sweep fraction the blade has reached.
    pub reached: f64,
}

/// One wiper's part of a patch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchWiper {
    /// The blade never reaches the patch: this wiper adds nothing.
    pub misses: bool,
    /// Distance from the pivot to the patch centre, metres.
    pub center_radius_m: f64,
    /// Unit vector from the pivot to the patch centre, glass (u, v).
    pub toward_center: [f64; 2],
    /// Sweep fraction of the patch centre (outside [0, 1] off the sweep).
    pub center_fraction: f64,
    /// 1 / the signed sweep angle, rad⁻¹.
    pub inv_sweep_per_rad: f64,
    /// Sweep fraction of the first point of the patch's table of `A`.
    pub table_lo: f64,
    /// Sweep fraction between the table's points.
    pub table_step: f64,
    /// Chatter cells per unit of sweep fraction: `|sweep| / 1.5°`.
    pub chatter_cells_per_fraction: f64,
    /// The blade's inner radius, metres.
    pub blade_inner_m: f64,
    /// The blade's 1 µm cells ([`super::blade::BladeProfile::cell_means`]' length).
    pub blade_cells: usize,
    /// The stroke in progress, if the blades are moving.
    pub current: Option<CurrentPass>,
}

/// Points of the table of `A(s)` a patch evaluator may build over
/// [`PatchWiper::table_lo`] … `table_lo + (TABLE_POINTS − 1)·table_step`.
pub const TABLE_POINTS: usize = TABLE_LEN;

/// Everything but the blades' and strokes' data that an evaluator needs to
/// compute a grid's residue (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PatchLayout {
    /// The samples.
    pub grid: SampleGrid,
    /// Half-width of the tent each sample sees the profile through, metres
    /// (at least the profile's 1 µm step).
    pub filter_half_width_m: f64,
    /// One entry per wiper, in the system's order (the product's order).
    pub wipers: Vec<PatchWiper>,
}

impl WiperSystem {
    /// The seed of `stroke`'s chatter along wiper `w`'s arc.
    pub fn chatter_seed(&self, w: usize, stroke: &Stroke) -> u64 {
        self.seed ^ (stroke.index.wrapping_mul(0x9E37_79B9) ^ self.wipers[w].index.wrapping_mul(0x0051_ED27))
    }

    /// Wiper `w`'s completed strokes as terms of `A(s)`, newest first, cut
    /// where the CPU's sum stops (a weight below 1e-7 before the deposit).
    pub fn chatter_terms(&self, w: usize) -> Vec<ChatterTerm> {
        let mut weight = 1.0;
        let mut terms = Vec::new();
        for s in self.history.iter().rev() {
            if weight < NEGLIGIBLE_WEIGHT {
                break;
            }
            terms.push(ChatterTerm { seed: self.chatter_seed(w, s), weight: weight * s.deposit });
            weight *= 1.0 - s.removal;
        }
        terms
    }

    /// The layout of `grid`'s residue for an evaluator outside this crate,
    /// validated as [`WiperSystem::sample_grid_amplitude`]. Refused where a
    /// swept grid's bounding square is wider than about 1/14 of its distance
    /// from that wiper's pivot (its half-diagonal above 1/20 of it), or spans
    /// the pivot: there the angle's series does not hold and only the CPU's
    /// exact path applies.
    pub fn patch_layout(&self, grid: &SampleGrid, sampling: PatchSampling) -> Result<PatchLayout, OpticsError> {
        self.check_grid(grid)?;
        let pitch = grid.pitch_along_m;
        let extent = grid.extent_m();
        let n = (extent / pitch).ceil() as usize;
        let current = self.current_stroke();
        let reached = current.map(|s| s.fraction_at(self.time_s));
        let mut wipers = Vec::with_capacity(self.wipers.len());
        for (w, wiper) in self.wipers.iter().enumerate() {
            let span = self.table_span(w, grid.center, extent, n).filter(|s| s.misses || s.fast_angle);
            let Some(span) = span else {
                return Err(OpticsError::OutOfRange {
                    name: "grid_extent_m",
                    value: extent,
                    valid: "at most about 1/14 of the grid's distance from each wiper's pivot",
                });
            };
            wipers.push(PatchWiper {
                misses: span.misses,
                center_radius_m: span.r_center,
                toward_center: span.toward_center,
                center_fraction: span.center_frac,
                inv_sweep_per_rad: 1.0 / wiper.arm.sweep_rad,
                table_lo: span.lo,
                table_step: span.step,
                chatter_cells_per_fraction: wiper.arm.sweep_rad.abs() / CHATTER_CELL_RAD,
                blade_inner_m: wiper.blade.inner_m(),
                blade_cells: wiper.blade.cell_means().len(),
                current: current.zip(reached).map(|(s, reached)| CurrentPass {
                    seed: self.chatter_seed(w, &s),
                    deposit: s.deposit,
                    removal: s.removal,
                    outward: s.outward,
                    reached,
                }),
            });
        }
        let filter = match sampling {
            PatchSampling::Tent => pitch,
            PatchSampling::Point => 0.0,
        };
        Ok(PatchLayout { grid: *grid, filter_half_width_m: filter.max(PROFILE_STEP_M), wipers })
    }

    /// [`WiperSystem::patch_layout`] of the axis-aligned `n`×`n` patch that
    /// [`WiperSystem::micro_patch`] computes, validated as it is.
    pub fn micro_patch_layout(&self, center: [f64; 2], size_m: f64, n: usize) -> Result<PatchLayout, OpticsError> {
        self.check_patch(center, size_m, n)?;
        self.patch_layout(&Self::patch_grid(center, size_m, n), PatchSampling::Tent)
    }
}
