//! The wiper sweep model and the residue it leaves (docs/PHYSICS.md §2, §3).
//!
//! Geometry: glass coordinates in metres, `u` to the right from the glass's
//! left edge, `v` up from its bottom edge. Each [`WiperArm`] turns about a
//! pivot; its blade spans radii `r0 … r0 + L`; it parks at `park_angle_rad`
//! (measured from +u, counter-clockwise) and sweeps `sweep_rad` (signed:
//! positive = counter-clockwise). A point at angle φ about the pivot is at
//! sweep fraction `s = (φ − park)/sweep`; the blade covers `s ∈ [0, 1]`.
//!
//! Residue. The paper accumulates a random blade alpha while rotating the
//! blade, each rotation step's alpha bounded by the step's angular
//! displacement and by the alpha accumulated so far. Here that rule is
//! taken to its continuous limit, so it holds at any resolution and any
//! frame rate: each time a blade passes a point, the point's residue
//! `ρ ∈ [0, 1]` becomes
//!
//! `ρ ← (1 − e)·ρ + g·m(φ)·δ(r)`
//!
//! with `δ(r)` the blade's seeded defect profile ([`blade`]), `m(φ) ∈
//! [0.7, 1]` the chatter of that stroke along the arc, `g` the deposit and
//! `e` the removal of the stroke (wet strokes lift and lay more,
//! [`motion::pass_coefficients`]). Because `g ≤ e`, every pass changes ρ by
//! at most `max(g, e)` and ρ never leaves [0, 1], however long the wipers
//! run. The update is linear in δ, so the mean over a texel of the exact
//! micro-structure is the texel's value: the texture and the micro patch
//! are two views of one state. Each wiper keeps its own layer, and the
//! amplitude transmittance is `Π(1 − ρ_w)`: where the sweeps overlap, both
//! families of arcs show, as on real glass.
//!
//! State is the stroke history (the last strokes, up to where older passes
//! weigh < 1e-7), so the same seed and the same times give the same masks,
//! whatever the frame split.

pub mod blade;
mod chatter_cells;
pub mod motion;
pub mod patch;
mod patch_kernel;
pub mod patch_layout;
mod patch_lookups;
mod patch_store;
pub mod texture;
pub mod texture_layout;

use crate::error::{OpticsError, in_range, positive};
use blade::{BladeProfile, value_noise};
pub use motion::{Stroke, WiperMode};
use std::collections::VecDeque;

/// Strokes kept at most (older passes weigh less than 1e-7 long before).
const MAX_HISTORY: usize = 256;
/// Weight below which older passes are dropped from a sum.
const NEGLIGIBLE_WEIGHT: f64 = 1e-7;
/// Angular size of the chatter cells along the arc, radians (1.5°).
const CHATTER_CELL_RAD: f64 = 1.5 * std::f64::consts::PI / 180.0;

/// The geometry of one wiper arm and blade.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WiperArm {
    /// Pivot in glass coordinates (u, v), metres (may lie below the glass).
    pub pivot_m: [f64; 2],
    /// Radius of the blade's inner end from the pivot, metres (> 0).
    pub blade_inner_m: f64,
    /// Blade length, metres (0.1–1.2).
    pub blade_length_m: f64,
    /// Parked angle from +u, counter-clockwise, radians.
    pub park_angle_rad: f64,
    /// Signed sweep angle, radians (0 < |sweep| ≤ π; + = counter-clockwise).
    pub sweep_rad: f64,
    /// Seed of the blade's defect profile.
    pub blade_seed: u64,
}

impl WiperArm {
    /// Checks every field against its valid range.
    pub fn validate(&self) -> Result<(), OpticsError> {
        for (name, v) in [("pivot_u_m", self.pivot_m[0]), ("pivot_v_m", self.pivot_m[1])] {
            in_range(name, v, -10.0, 10.0, "finite, within 10 m of the glass origin")?;
        }
        positive("blade_inner_m", self.blade_inner_m)?;
        in_range("blade_length_m", self.blade_length_m, 0.1, 1.2, "between 0.1 and 1.2 m")?;
        in_range("park_angle_rad", self.park_angle_rad, -7.0, 7.0, "finite, within ±7 rad")?;
        let s = self.sweep_rad;
        if !(s.is_finite() && s != 0.0 && s.abs() <= std::f64::consts::PI) {
            return Err(OpticsError::OutOfRange { name: "sweep_rad", value: s, valid: "non-zero, |sweep| <= pi" });
        }
        Ok(())
    }

    /// Radius and sweep fraction of glass point `p` (metres) about the pivot.
    #[inline]
    pub fn polar(&self, p: [f64; 2]) -> (f64, f64) {
        let (du, dv) = (p[0] - self.pivot_m[0], p[1] - self.pivot_m[1]);
        (du.hypot(dv), self.fraction_of_offset(du, dv))
    }

    /// The sweep fraction of the point `(du, dv)` metres from the pivot
    /// ([`WiperArm::polar`]'s second value).
    #[inline]
    pub(crate) fn fraction_of_offset(&self, du: f64, dv: f64) -> f64 {
        let mut a = dv.atan2(du) - self.park_angle_rad;
        // Angle offset into the sweep's own half-turn window.
        let mid = 0.5 * self.sweep_rad;
        a = (a - mid + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI + mid;
        a / self.sweep_rad
    }

    /// Angle from +u of sweep fraction `s`, radians.
    pub fn angle_at(&self, s: f64) -> f64 {
        self.park_angle_rad + s * self.sweep_rad
    }
}

/// One wiper: its geometry and its blade's defect profile.
#[derive(Debug, Clone)]
pub struct Wiper {
    /// Geometry.
    pub arm: WiperArm,
    /// The blade's residue profile.
    pub blade: BladeProfile,
    pub(crate) index: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Phase {
    Parked,
    Stroking(Stroke),
    Pausing { until_s: f64 },
}

/// The part of a stroke a blade covered during one [`WiperSystem::advance`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSegment {
    /// The stroke (the same for every wiper: one motor drives them all).
    pub stroke: Stroke,
    /// Sweep fraction where the segment starts (exclusive unless the stroke
    /// starts here).
    pub from: f64,
    /// Sweep fraction where it ends (inclusive).
    pub to: f64,
    /// Whether `from` is the stroke's own start (then inclusive).
    pub from_stroke_start: bool,
}

impl SweepSegment {
    /// Whether sweep fraction `s` was passed during this segment.
    #[inline]
    pub fn covers(&self, s: f64) -> bool {
        let (lo, hi) = if self.stroke.outward { (self.from, self.to) } else { (self.to, self.from) };
        let after_start = if self.stroke.outward {
            s > lo || (self.from_stroke_start && s >= lo)
        } else {
            s < hi || (self.from_stroke_start && s <= hi)
        };
        let before_end = if self.stroke.outward { s <= hi } else { s >= lo };
        after_start && before_end && (0.0..=1.0).contains(&s)
    }
}

/// The wipers of one windshield, their motor and the glass they streak.
#[derive(Debug, Clone)]
pub struct WiperSystem {
    wipers: Vec<Wiper>,
    glass_size_m: [f64; 2],
    mode: WiperMode,
    wetness: f64,
    time_s: f64,
    pub(crate) phase: Phase,
    next_index: u64,
    pub(crate) history: VecDeque<Stroke>,
    seed: u64,
    /// See [`WiperSystem::history_revision`].
    history_revision: u64,
}

/// The next [`WiperSystem::history_revision`]: unique in the process.
fn next_history_revision() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl WiperSystem {
    /// A system of 1–4 wipers on a glass of `glass_size_m` (u, v) metres.
    pub fn try_new(arms: &[WiperArm], glass_size_m: [f64; 2], seed: u64) -> Result<Self, OpticsError> {
        if !(1..=4).contains(&arms.len()) {
            return Err(OpticsError::BadSize { name: "wipers", value: arms.len(), valid: "between 1 and 4" });
        }
        in_range("glass_width_m", glass_size_m[0], 0.1, 5.0, "between 0.1 and 5 m")?;
        in_range("glass_height_m", glass_size_m[1], 0.1, 5.0, "between 0.1 and 5 m")?;
        let mut wipers = Vec::new();
        for (i, arm) in arms.iter().enumerate() {
            arm.validate()?;
            let blade = BladeProfile::new(arm.blade_seed ^ seed, arm.blade_inner_m, arm.blade_length_m);
            wipers.push(Wiper { arm: *arm, blade, index: i as u64 });
        }
        Ok(Self {
            wipers,
            glass_size_m,
            mode: WiperMode::Off,
            wetness: 1.0,
            time_s: 0.0,
            phase: Phase::Parked,
            next_index: 0,
            history: VecDeque::new(),
            seed,
            history_revision: next_history_revision(),
        })
    }

    /// A number that two systems share only where one is a clone of the
    /// other and neither has completed a stroke since: a new one, unique in
    /// the process, is taken at construction and at every completed stroke.
    /// Equal revisions mean equal stroke histories (and so equal
    /// [`WiperSystem::chatter_terms`]), so that a cache of what the history
    /// determines can skip rebuilding it; unequal ones say nothing.
    pub fn history_revision(&self) -> u64 {
        self.history_revision
    }

    /// The driver's wiper of a left-hand-drive car on a 1.4 m × 0.75 m glass.
    pub fn driver_arm() -> WiperArm {
        WiperArm {
            pivot_m: [0.25, -0.03],
            blade_inner_m: 0.12,
            blade_length_m: 0.60,
            park_angle_rad: 6f64.to_radians(),
            sweep_rad: 100f64.to_radians(),
            blade_seed: 0xD1,
        }
    }

    /// The passenger's wiper, tandem with [`Self::driver_arm`] (both turn
    /// counter-clockwise).
    pub fn passenger_tandem_arm() -> WiperArm {
        WiperArm {
            pivot_m: [0.85, -0.03],
            blade_inner_m: 0.10,
            blade_length_m: 0.50,
            park_angle_rad: 5f64.to_radians(),
            sweep_rad: 88f64.to_radians(),
            blade_seed: 0xA5,
        }
    }

    /// The passenger's wiper of an opposed pair: pivot on the right, turning
    /// clockwise towards the driver's.
    pub fn passenger_opposed_arm() -> WiperArm {
        WiperArm {
            pivot_m: [1.18, -0.03],
            blade_inner_m: 0.10,
            blade_length_m: 0.55,
            park_angle_rad: 174f64.to_radians(),
            sweep_rad: -85f64.to_radians(),
            blade_seed: 0xA5,
        }
    }

    /// The glass after a night's rain: tandem wipers that have run 20 s on
    /// low over wet glass, then parked. The natural default: streaked glass.
    pub fn night_after_rain(seed: u64) -> Self {
        let mut s = Self::try_new(&[Self::driver_arm(), Self::passenger_tandem_arm()], [1.4, 0.75], seed)
            .expect("preset geometry is valid");
        s.mode = WiperMode::Low;
        s.advance(20.0);
        s.mode = WiperMode::Off;
        s.advance(2.0);
        s
    }

    /// A centre for micro patches in front of a left-hand driver's eyes,
    /// swept by the driver's blade only (so one family of arcs).
    pub fn default_patch_center_m(&self) -> [f64; 2] {
        [0.35, 0.45]
    }

    /// The wipers.
    pub fn wipers(&self) -> &[Wiper] {
        &self.wipers
    }

    /// Glass size (u, v), metres.
    pub fn glass_size_m(&self) -> [f64; 2] {
        self.glass_size_m
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The switch position.
    pub fn mode(&self) -> WiperMode {
        self.mode
    }

    /// Sets the switch; it acts from the current time (a running stroke
    /// finishes at its own speed). An invalid pause is refused and the old
    /// mode kept.
    pub fn set_mode(&mut self, mode: WiperMode) -> Result<(), OpticsError> {
        self.mode = mode.validate()?;
        Ok(())
    }

    /// Wetness of the glass in [0, 1] (0 dry, 1 running water); it sets how
    /// much the next strokes deposit and remove.
    pub fn set_wetness(&mut self, wetness: f64) -> Result<(), OpticsError> {
        self.wetness = in_range("wetness", wetness, 0.0, 1.0, "between 0 and 1")?;
        Ok(())
    }

    /// Wetness in [0, 1].
    pub fn wetness(&self) -> f64 {
        self.wetness
    }

    /// Whether the blades are moving (or about to, from a pause).
    pub fn is_parked(&self) -> bool {
        matches!(self.phase, Phase::Parked)
    }

    /// Current sweep fraction of the blades (0 = parked).
    pub fn blade_fraction(&self) -> f64 {
        match self.phase {
            Phase::Stroking(s) => s.fraction_at(self.time_s),
            _ => 0.0,
        }
    }

    fn start_stroke(&mut self, start_s: f64, outward: bool, duration_s: f64) -> Stroke {
        let (deposit, removal) = motion::pass_coefficients(self.wetness);
        let s = Stroke { index: self.next_index, start_s, duration_s, outward, deposit, removal };
        self.next_index += 1;
        s
    }

    fn push_history(&mut self, s: Stroke) {
        self.history_revision = next_history_revision();
        self.history.push_back(s);
        if self.history.len() > MAX_HISTORY {
            self.history.pop_front();
        }
    }

    /// Advances time by `dt_s` seconds (finite, 0–3600) and returns the
    /// segments of strokes the blades covered, in time order. A bad `dt_s`
    /// is refused and nothing changes.
    pub fn advance(&mut self, dt_s: f64) -> Vec<SweepSegment> {
        let mut out = Vec::new();
        self.try_advance(dt_s, &mut out).map(|_| out).unwrap_or_default()
    }

    /// [`Self::advance`] into a caller's buffer (cleared first).
    pub fn try_advance(&mut self, dt_s: f64, out: &mut Vec<SweepSegment>) -> Result<(), OpticsError> {
        in_range("dt_s", dt_s, 0.0, 3600.0, "between 0 and 3600 seconds")?;
        out.clear();
        let end = self.time_s + dt_s;
        let mut now = self.time_s;
        loop {
            match self.phase {
                Phase::Parked => match self.mode.stroke_s() {
                    Some(d) if now < end => self.phase = Phase::Stroking(self.start_stroke(now, true, d)),
                    _ => break,
                },
                Phase::Pausing { until_s } => {
                    if self.mode == WiperMode::Off {
                        self.phase = Phase::Parked;
                        break;
                    }
                    if until_s > end {
                        break;
                    }
                    now = until_s;
                    let d = self.mode.stroke_s().expect("not off");
                    self.phase = Phase::Stroking(self.start_stroke(now, true, d));
                }
                Phase::Stroking(s) => {
                    let from = s.fraction_at(now);
                    let from_stroke_start = now <= s.start_s;
                    if s.end_s() > end {
                        out.push(SweepSegment { stroke: s, from, to: s.fraction_at(end), from_stroke_start });
                        break;
                    }
                    out.push(SweepSegment {
                        stroke: s,
                        from,
                        to: if s.outward { 1.0 } else { 0.0 },
                        from_stroke_start,
                    });
                    self.push_history(s);
                    now = s.end_s();
                    self.phase = if s.outward {
                        Phase::Stroking(self.start_stroke(now, false, s.duration_s))
                    } else {
                        match self.mode {
                            WiperMode::Off => Phase::Parked,
                            WiperMode::Intermittent { pause_s } => Phase::Pausing { until_s: now + pause_s },
                            m => Phase::Stroking(self.start_stroke(now, true, m.stroke_s().expect("not off"))),
                        }
                    };
                }
            }
        }
        self.time_s = end;
        Ok(())
    }

    /// The chatter `m ∈ [0.7, 1]` of wiper `w`'s blade in stroke `s` at
    /// sweep fraction `frac`: smooth along the arc, new every stroke.
    #[inline]
    pub(crate) fn chatter(&self, w: &Wiper, s: &Stroke, frac: f64) -> f64 {
        let seed = self.seed ^ (s.index.wrapping_mul(0x9E37_79B9) ^ w.index.wrapping_mul(0x0051_ED27));
        let x = frac * w.arm.sweep_rad.abs() / CHATTER_CELL_RAD;
        0.7 + 0.3 * value_noise(seed, x)
    }

    /// The accumulated deposit weight `A(s) = Σ weight·g·m` of wiper `w` at
    /// sweep fraction `frac`, newest pass first; ρ = δ(r)·A.
    pub fn accumulation(&self, w: usize, frac: f64) -> f64 {
        let wiper = &self.wipers[w];
        if !(0.0..=1.0).contains(&frac) {
            return 0.0;
        }
        let mut weight = 1.0;
        let mut acc = 0.0;
        if let Phase::Stroking(s) = self.phase
            && s.has_passed(frac, s.fraction_at(self.time_s))
        {
            acc += s.deposit * self.chatter(wiper, &s, frac);
            weight *= 1.0 - s.removal;
        }
        for s in self.history.iter().rev() {
            if weight < NEGLIGIBLE_WEIGHT {
                break;
            }
            acc += weight * s.deposit * self.chatter(wiper, s, frac);
            weight *= 1.0 - s.removal;
        }
        acc
    }

    /// Whether `accumulation(w, frac) > 0`, found from the newest pass
    /// that deposited: every term of the sum is `weight·g·m` with the chatter
    /// `m ≥ 0.4`, so the sum is positive as soon as one term is (NaN counts
    /// as residue, as the sum's `> 0` test did), and one chatter evaluation
    /// usually settles it where the sum takes one a pass (about 70).
    pub fn has_residue_at(&self, w: usize, frac: f64) -> bool {
        let wiper = &self.wipers[w];
        if !(0.0..=1.0).contains(&frac) {
            return false;
        }
        let mut weight = 1.0;
        if let Phase::Stroking(s) = self.phase
            && s.has_passed(frac, s.fraction_at(self.time_s))
        {
            if s.deposit != 0.0 && !(s.deposit * self.chatter(wiper, &s, frac) <= 0.0) {
                return true;
            }
            weight *= 1.0 - s.removal;
        }
        for s in self.history.iter().rev() {
            if weight < NEGLIGIBLE_WEIGHT {
                break;
            }
            let w_g = weight * s.deposit;
            if w_g != 0.0 && !(w_g * self.chatter(wiper, s, frac) <= 0.0) {
                return true;
            }
            weight *= 1.0 - s.removal;
        }
        false
    }

    /// The residue `ρ_w` of wiper `w` at glass point `p` (metres), filtered
    /// radially over a sample pitch of `width_m`.
    pub fn residue(&self, w: usize, p: [f64; 2], width_m: f64) -> f64 {
        let wiper = &self.wipers[w];
        let (r, frac) = wiper.arm.polar(p);
        let delta = wiper.blade.mean(r, width_m);
        if delta == 0.0 { 0.0 } else { delta * self.accumulation(w, frac) }
    }

    /// Amplitude transmittance `Π(1 − ρ_w)` at `p`.
    pub fn amplitude(&self, p: [f64; 2], width_m: f64) -> f64 {
        (0..self.wipers.len()).map(|w| 1.0 - self.residue(w, p, width_m)).product()
    }

    /// Total residue `Σ ρ_w` at `p` (what sets a film's thickness).
    pub fn total_residue(&self, p: [f64; 2], width_m: f64) -> f64 {
        (0..self.wipers.len()).map(|w| self.residue(w, p, width_m)).sum()
    }

    /// Stroke currently in progress, if any.
    pub fn current_stroke(&self) -> Option<Stroke> {
        match self.phase {
            Phase::Stroking(s) => Some(s),
            _ => None,
        }
    }
}
