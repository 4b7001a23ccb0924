//! The residue texture described for an evaluator outside this crate: the
//! plugin's GPU mask pass evaluates every texel of a [`ResidueTexture`]
//! from these numbers, so that a wiping frame sends no texel to the GPU.
//!
//! Texel `(row, col)`'s centre `p` is placed as in [`ResidueTexture`]. Per
//! wiper, `(r, s)` are `p`'s radius about the pivot and its sweep fraction
//! ([`super::WiperArm::polar`] of [`TextureWiper::arm`]: the angle from the
//! parked blade, wrapped into the half-turn window centred on the sweep,
//! over the sweep). The residue is `ρ = δ̄(r)·A(s)`:
//! - `δ̄` is the blade profile filtered at the texel footprint
//!   ([`TextureWiper::profile`], [`super::blade::FilteredProfile::at`]): the
//!   linear interpolant of its values at `x = (r − start)/step`, zero unless
//!   `start < r < end` and `x` lies below the table's last point;
//! - `A(s)` is zero outside `[0, 1]` and inside it `c₀ + c₁·σ(f)` with
//!   `σ(f) = f²(3 − 2f)`, `x = s·cells_per_fraction` clamped to
//!   `[0, cells·(1 − ε)]`, cell `k = ⌊x⌋`, `f = x − k` and `[c₀, c₁]` =
//!   `coef[k]`, or `coef[cells + k]` where the stroke in progress has passed
//!   `s` (`s ≤ reached` outward, `s ≥ reached` inward): the completed
//!   strokes' chatter summed per cell, exactly (the chatter cells' module
//!   explains why two numbers a cell are the whole sum).
//!
//! The amplitude is `Π_w (1 − ρ_w)`, what [`ResidueTexture::recompute_full`]
//! gives (tested: [`TextureLayout::amplitude_at`] is this evaluation in
//! `f64`). Only [`TextureLayout::pass`] moves while the blades do; the rest
//! changes with [`TextureLayout::key_of`].

use super::blade::FilteredProfile;
use super::texture::ResidueTexture;
use super::{Stroke, WiperArm, WiperSystem};

/// One wiper's share of a texture's layout (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TextureWiper {
    /// The wiper's arm (its pivot, parked angle and sweep).
    pub arm: WiperArm,
    /// Its blade's profile filtered at the texel footprint.
    pub profile: FilteredProfile,
    /// Chatter cells per unit of sweep fraction (`|sweep| / 1.5°`).
    pub cells_per_fraction: f64,
    /// Cells over the whole sweep (≥ 1).
    pub cells: usize,
    /// `[c₀, c₁]` per cell over the completed strokes, then with the stroke
    /// in progress's pass, then one zero entry (`2·cells + 1` in all).
    pub coef: Vec<[f64; 2]>,
}

/// Where the stroke in progress has reached (its pass applies to the
/// fractions it has passed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TexturePass {
    /// Away from the parked position.
    pub outward: bool,
    /// Sweep fraction reached, 0–1.
    pub reached: f64,
}

impl TexturePass {
    /// Whether the pass has reached sweep fraction `s`.
    #[inline]
    pub fn has_passed(&self, s: f64) -> bool {
        if self.outward { s <= self.reached } else { s >= self.reached }
    }
}

/// A texture's whole layout: its size, the glass, and each wiper's share.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureLayout {
    /// Texels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The glass, metres (u, v).
    pub glass_size_m: [f64; 2],
    /// One per wiper, in the system's order.
    pub wipers: Vec<TextureWiper>,
    /// The stroke in progress, if any (the same for every wiper).
    pub pass: Option<TexturePass>,
    /// [`TextureLayout::key_of`] the system it was made from.
    pub key: TextureKey,
}

/// What a layout's tables depend on besides the texture's size and blades:
/// the stroke history's revision and the stroke in progress's index. Equal
/// keys (for the same texture and blades) mean equal tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TextureKey {
    pub history_revision: u64,
    pub stroke_in_progress: Option<u64>,
}

impl TextureLayout {
    /// The key of `system`'s state now.
    pub fn key_of(system: &WiperSystem) -> TextureKey {
        TextureKey {
            history_revision: system.history_revision(),
            stroke_in_progress: system.current_stroke().map(|s| s.index),
        }
    }

    /// Where `system`'s stroke in progress has reached now.
    pub fn pass_of(system: &WiperSystem) -> Option<TexturePass> {
        system
            .current_stroke()
            .map(|s: Stroke| TexturePass { outward: s.outward, reached: s.fraction_at(system.time_s()) })
    }

    /// Texel `(row, col)`'s amplitude transmittance, evaluated in `f64` as
    /// the module docs state (the reference for an evaluator of the layout).
    pub fn amplitude_at(&self, row: usize, col: usize) -> f64 {
        let (pu, pv) = (self.glass_size_m[0] / self.width as f64, self.glass_size_m[1] / self.height as f64);
        let p = [(col as f64 + 0.5) * pu, self.glass_size_m[1] - (row as f64 + 0.5) * pv];
        self.wipers
            .iter()
            .map(|w| {
                let (r, s) = w.arm.polar(p);
                1.0 - w.profile.at(r) * self.accumulation(w, s)
            })
            .product()
    }

    fn accumulation(&self, w: &TextureWiper, s: f64) -> f64 {
        if !(0.0..=1.0).contains(&s) {
            return 0.0;
        }
        let x = (s * w.cells_per_fraction).clamp(0.0, w.cells as f64 * (1.0 - f64::EPSILON));
        let cell = x.floor();
        let f = x - cell;
        let passed = self.pass.is_some_and(|p| p.has_passed(s));
        let k = (cell as usize).min(w.cells - 1) + if passed { w.cells } else { 0 };
        let [c0, c1] = w.coef[k];
        c0 + c1 * (f * f * (3.0 - 2.0 * f))
    }
}

impl ResidueTexture {
    /// This texture's layout for `system` now (the system its blades'
    /// profiles were filtered for: the one it was made or last fully
    /// recomputed from).
    pub fn layout(&self, system: &WiperSystem) -> TextureLayout {
        let wipers = system
            .wipers()
            .iter()
            .zip(self.profiles())
            .enumerate()
            .map(|(w, (wiper, profile))| {
                let cells = system.chatter_cells(w, 0.0, 1.0);
                TextureWiper {
                    arm: wiper.arm,
                    profile: profile.clone(),
                    cells_per_fraction: cells.x_per_frac,
                    cells: cells.cells,
                    coef: cells.coef,
                }
            })
            .collect();
        TextureLayout {
            width: self.width(),
            height: self.height(),
            glass_size_m: system.glass_size_m(),
            wipers,
            pass: TextureLayout::pass_of(system),
            key: TextureLayout::key_of(system),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::WiperMode;
    use super::*;

    /// The layout's evaluation is the texture's, parked and mid-stroke
    /// (texels on both sides of the blade), after rain and on new glass.
    #[test]
    fn the_layout_gives_the_texture() {
        for (moving, seconds) in [(false, 0.0), (true, 0.31), (true, 0.93)] {
            let mut glass = WiperSystem::night_after_rain(5);
            glass.set_mode(if moving { WiperMode::Low } else { WiperMode::Off }).unwrap();
            glass.advance(seconds);
            let texture = ResidueTexture::try_new(&glass, 192, 96).unwrap();
            let layout = texture.layout(&glass);
            assert_eq!(layout.pass.is_some(), moving);
            let (mut worst, mut streaked) = (0.0f64, 0usize);
            for row in 0..96 {
                for col in 0..192 {
                    let want = texture.amplitude()[row * 192 + col] as f64;
                    worst = worst.max((layout.amplitude_at(row, col) - want).abs());
                    streaked += (want < 0.999) as usize;
                }
            }
            assert!(streaked > 2000, "the test glass is streaked: {streaked} texels");
            assert!(worst < 5e-7, "moving {moving}, {seconds} s: worst {worst:e}");
        }
    }

    /// A texture left unevaluated reads clean glass, yet gives the layout
    /// and the swept rectangles of the evaluated one: an evaluator elsewhere
    /// needs no texel of it.
    #[test]
    fn an_unevaluated_texture_has_the_evaluated_ones_layout() {
        let mut glass = WiperSystem::night_after_rain(5);
        glass.set_mode(WiperMode::Low).unwrap();
        let mut segments = Vec::new();
        glass.try_advance(0.2, &mut segments).unwrap();
        let evaluated = ResidueTexture::try_new(&glass, 192, 96).unwrap();
        let unevaluated = ResidueTexture::try_unevaluated(&glass, 192, 96).unwrap();
        assert!(unevaluated.amplitude().iter().all(|&a| a == 1.0), "no texel evaluated");
        assert!(evaluated.amplitude().iter().any(|&a| a < 0.999), "the test glass is streaked");
        assert_eq!(unevaluated.layout(&glass), evaluated.layout(&glass));
        assert!(!segments.is_empty());
        assert_eq!(unevaluated.swept_rects(&glass, &segments), evaluated.swept_rects(&glass, &segments));
        assert!(matches!(
            ResidueTexture::try_unevaluated(&glass, 1, 96),
            Err(crate::OpticsError::BadSize { name: "width", .. })
        ));
    }

    #[test]
    fn the_key_moves_with_the_strokes_only() {
        let mut glass = WiperSystem::night_after_rain(5);
        let parked = TextureLayout::key_of(&glass);
        assert_eq!(parked, TextureLayout::key_of(&glass.clone()));
        glass.set_mode(WiperMode::Low).unwrap();
        glass.advance(0.1);
        let stroking = TextureLayout::key_of(&glass);
        assert_ne!(stroking, parked);
        let reached = TextureLayout::pass_of(&glass).unwrap().reached;
        glass.advance(0.05);
        assert_eq!(TextureLayout::key_of(&glass), stroking, "the same stroke");
        assert!(TextureLayout::pass_of(&glass).unwrap().reached != reached, "its pass moved");
    }
}
