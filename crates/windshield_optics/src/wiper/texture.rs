//! The windshield-wide view: the residue on a texture in glass UV space,
//! updated per frame only where the blades passed.
//!
//! Texel `(row, col)` of a `width`×`height` texture covers the glass
//! rectangle whose centre is `u = (col + ½)·W/width`,
//! `v = V − (row + ½)·V/height` (row 0 at the top, as in an image). A
//! texel holds one residue layer per wiper, each the mean over the texel's
//! radial width of the blade profile times the stroke accumulation, and the
//! amplitude `Π(1 − ρ_w)` for display and for the plugin.
//!
//! Incremental update: each [`SweepSegment`] is an annular sector; only
//! 16×16 tiles of its bounding box that the sector can touch are visited,
//! and only texels the segment covers are blended, `ρ ← (1 − e)ρ + g·m·δ̄`, exactly the rule the full
//! evaluation sums in closed form.

use super::blade::FilteredProfile;
use super::{CHATTER_CELL_RAD, SweepSegment, WiperSystem};
use crate::error::OpticsError;
use crate::rng::hash_unit;
use std::f64::consts::FRAC_PI_2;

/// Side of the square tiles culled against a swept sector, texels.
const TILE: usize = 16;

/// A rectangle of texels, `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TexelRect {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

impl TexelRect {
    /// Number of texels.
    pub fn area(&self) -> usize {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
}

/// The residue of a [`WiperSystem`] on a texture.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidueTexture {
    width: usize,
    height: usize,
    glass_size_m: [f64; 2],
    layers: Vec<Vec<f32>>,
    amplitude: Vec<f32>,
    /// Each wiper's blade profile filtered at the texel footprint.
    profiles: Vec<FilteredProfile>,
}

impl ResidueTexture {
    /// A texture of `width`×`height` texels (each 2–8192) evaluated in full
    /// from the system's current state.
    pub fn try_new(system: &WiperSystem, width: usize, height: usize) -> Result<Self, OpticsError> {
        let mut t = Self::try_unevaluated(system, width, height)?;
        t.recompute_full(system);
        Ok(t)
    }

    /// A texture of `width`×`height` texels (each 2–8192) for the system's
    /// blades, none of its texels evaluated: they read clean glass
    /// (amplitude 1) until [`ResidueTexture::recompute_full`]. Its layout
    /// ([`ResidueTexture::layout`]) and swept rectangles
    /// ([`ResidueTexture::swept_rects`]) are ready: for an evaluator that
    /// keeps the texels elsewhere (the plugin's GPU mask), which then spares
    /// the whole texture's evaluation here.
    pub fn try_unevaluated(system: &WiperSystem, width: usize, height: usize) -> Result<Self, OpticsError> {
        for (name, v) in [("width", width), ("height", height)] {
            if !(2..=8192).contains(&v) {
                return Err(OpticsError::BadSize { name, value: v, valid: "between 2 and 8192" });
            }
        }
        let mut t = Self {
            width,
            height,
            glass_size_m: system.glass_size_m(),
            layers: vec![vec![0.0; width * height]; system.wipers().len()],
            amplitude: vec![1.0; width * height],
            profiles: Vec::new(),
        };
        t.filter_profiles(system);
        Ok(t)
    }

    /// Each blade's profile filtered at the texel footprint.
    fn filter_profiles(&mut self, system: &WiperSystem) {
        let footprint = self.footprint_m();
        self.profiles = system.wipers().iter().map(|w| w.blade.filtered(footprint)).collect();
    }

    /// Width in texels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Amplitude transmittance per texel, row-major, in [0, 1].
    pub fn amplitude(&self) -> &[f32] {
        &self.amplitude
    }

    /// Each wiper's blade profile filtered at the texel footprint.
    pub(crate) fn profiles(&self) -> &[FilteredProfile] {
        &self.profiles
    }

    /// Residue layer of wiper `w`, row-major.
    pub fn layer(&self, w: usize) -> &[f32] {
        &self.layers[w]
    }

    fn pitch(&self) -> (f64, f64) {
        (self.glass_size_m[0] / self.width as f64, self.glass_size_m[1] / self.height as f64)
    }

    /// Glass position (metres) of texel `(row, col)`'s centre.
    pub fn texel_center_m(&self, row: usize, col: usize) -> [f64; 2] {
        let (pu, pv) = self.pitch();
        [(col as f64 + 0.5) * pu, self.glass_size_m[1] - (row as f64 + 0.5) * pv]
    }

    /// Radial filter half-width: one texel (the tent of [`super::blade`]).
    fn footprint_m(&self) -> f64 {
        let (pu, pv) = self.pitch();
        pu.max(pv)
    }

    /// Evaluates every texel from the system's state (the reference the
    /// incremental update is tested against): the blade profile filtered
    /// at the texel footprint (tabulated at 1/16 texel for the system's
    /// current blades; within 2.3e-4 of the exact filter) times the
    /// closed-form stroke accumulation, read from the chatter cells (two
    /// numbers a 1.5° cell: the strokes' sum, regrouped) where the profile
    /// is not zero.
    pub fn recompute_full(&mut self, system: &WiperSystem) {
        self.filter_profiles(system);
        if self.layers.len() != system.wipers().len() {
            self.layers = vec![vec![0.0; self.width * self.height]; system.wipers().len()];
        }
        let (pu, pv) = self.pitch();
        let top = self.glass_size_m[1];
        let pass = system.current_stroke().map(|s| (s, s.fraction_at(system.time_s())));
        for (w, layer) in self.layers.iter_mut().enumerate() {
            let arm = &system.wipers()[w].arm;
            let profile = &self.profiles[w];
            let cells = system.chatter_cells(w, 0.0, 1.0);
            for row in 0..self.height {
                let dv = top - (row as f64 + 0.5) * pv - arm.pivot_m[1];
                for col in 0..self.width {
                    // `WiperArm::polar`'s numbers, the angle only where
                    // the blade's profile reaches.
                    let du = (col as f64 + 0.5) * pu - arm.pivot_m[0];
                    let delta = profile.at(du.hypot(dv));
                    layer[row * self.width + col] = if delta == 0.0 {
                        0.0
                    } else {
                        let frac = arm.fraction_of_offset(du, dv);
                        let passed = pass.is_some_and(|(s, reached)| s.has_passed(frac, reached));
                        let a = if (0.0..=1.0).contains(&frac) { cells.at(frac, passed) } else { 0.0 };
                        (delta * a) as f32
                    };
                }
            }
        }
        let all = TexelRect { x0: 0, y0: 0, x1: self.width, y1: self.height };
        self.update_amplitude(all);
    }

    fn update_amplitude(&mut self, r: TexelRect) {
        for row in r.y0..r.y1 {
            for col in r.x0..r.x1 {
                let i = row * self.width + col;
                self.amplitude[i] = self.layers.iter().map(|l| 1.0 - l[i]).product();
            }
        }
    }

    /// Applies the segments the system just swept (from
    /// [`WiperSystem::advance`]) and returns the texel rectangles changed:
    /// runs of the 16×16 tiles the swept sectors can touch (a thin wedge's
    /// tiles, not its bounding box). Cost is proportional to those tiles.
    pub fn apply(&mut self, system: &WiperSystem, segments: &[SweepSegment]) -> Vec<TexelRect> {
        let mut changed = Vec::new();
        let (pu, pv) = self.pitch();
        for seg in segments {
            for (w, wiper) in system.wipers().iter().enumerate() {
                let tiles = self.sector_tiles(seg, wiper);
                if tiles.is_empty() {
                    continue;
                }
                let (lo, hi) = if seg.from <= seg.to { (seg.from, seg.to) } else { (seg.to, seg.from) };
                let layer = &mut self.layers[w];
                let profile = &self.profiles[w];
                // The wedge the segment swept as a cone about its middle
                // direction: a texel more than its half-angle (and a margin
                // far above rounding) off the middle is not covered, which a
                // dot product tells without the arctangent; the rest take
                // the exact test. Most texels of a kept tile are off a thin
                // wedge.
                let (a_lo, a_hi) = (wiper.arm.angle_at(lo), wiper.arm.angle_at(hi));
                let (mid, half) = (0.5 * (a_lo + a_hi), 0.5 * (a_hi - a_lo).abs() + 1e-6);
                let cone_cos = if half < std::f64::consts::PI { half.cos() } else { -2.0 };
                let (mu, mv) = (mid.cos(), mid.sin());
                let pivot = wiper.arm.pivot_m;
                // The stroke's chatter lattice over the cells the segment
                // spans, hashed once: a texel then reads its two values
                // instead of hashing them (the same numbers, in the same
                // order, as `WiperSystem::chatter`).
                let seed = system.chatter_seed(w, &seg.stroke);
                let cells_per_frac = wiper.arm.sweep_rad.abs() / CHATTER_CELL_RAD;
                let first_cell = (lo.max(0.0) * cells_per_frac) as i64;
                let last_cell = (hi.clamp(0.0, 1.0) * cells_per_frac) as i64 + 1;
                let lattice: Vec<f64> = (first_cell..=last_cell).map(|c| hash_unit(seed, c as u64)).collect();
                let chatter = |frac: f64| {
                    let x = frac * wiper.arm.sweep_rad.abs() / CHATTER_CELL_RAD;
                    // x ≥ 0 (a covered fraction lies in [0, 1]): truncation
                    // is the floor.
                    let i = x as i64;
                    match (lattice.get((i - first_cell) as usize), lattice.get((i + 1 - first_cell) as usize)) {
                        (Some(&a), Some(&b)) if i >= first_cell => {
                            let f = x - i as f64;
                            let s = f * f * (3.0 - 2.0 * f);
                            0.7 + 0.3 * (a + s * (b - a))
                        }
                        _ => system.chatter(wiper, &seg.stroke, frac),
                    }
                };
                for tile in &tiles {
                    for row in tile.y0..tile.y1 {
                        let v = self.glass_size_m[1] - (row as f64 + 0.5) * pv;
                        for col in tile.x0..tile.x1 {
                            // `WiperArm::polar`'s numbers, the angle last.
                            let (du, dv) = ((col as f64 + 0.5) * pu - pivot[0], v - pivot[1]);
                            let r = du.hypot(dv);
                            let delta = profile.at(r);
                            if delta == 0.0 || du * mu + dv * mv < r * cone_cos {
                                continue;
                            }
                            let frac = wiper.arm.fraction_of_offset(du, dv);
                            if !seg.covers(frac) {
                                continue;
                            }
                            let s = &seg.stroke;
                            let i = row * self.width + col;
                            let rho = (1.0 - s.removal) * layer[i] as f64 + s.deposit * chatter(frac) * delta;
                            layer[i] = rho as f32;
                        }
                    }
                }
                changed.extend(tile_runs(&tiles));
            }
        }
        for r in &changed {
            self.update_amplitude(*r);
        }
        changed
    }

    /// The texel rectangles [`ResidueTexture::apply`] would change for
    /// `segments`, without evaluating a texel: for an evaluator that keeps
    /// the texture elsewhere (the plugin's GPU mask), which then owns the
    /// texels and leaves this texture's values behind.
    pub fn swept_rects(&self, system: &WiperSystem, segments: &[SweepSegment]) -> Vec<TexelRect> {
        let mut rects = Vec::new();
        for seg in segments {
            for wiper in system.wipers() {
                rects.extend(tile_runs(&self.sector_tiles(seg, wiper)));
            }
        }
        rects
    }

    /// The 16×16 tiles, row by row, that the annular sector `seg` sweeps
    /// with `wiper`'s blade (widened by the texel footprint) can touch: the
    /// tiles of its bounding box whose circumscribed circle meets it.
    fn sector_tiles(&self, seg: &SweepSegment, wiper: &super::Wiper) -> Vec<TexelRect> {
        let h = self.footprint_m();
        let (r_in, r_out) = (wiper.blade.inner_m() - h, wiper.blade.inner_m() + wiper.blade.length_m() + h);
        let Some(rect) = self.sector_rect(seg, &wiper.arm, r_in, r_out) else { return Vec::new() };
        let (lo, hi) = if seg.from <= seg.to { (seg.from, seg.to) } else { (seg.to, seg.from) };
        let (pu, pv) = self.pitch();
        let tile_radius = std::f64::consts::FRAC_1_SQRT_2 * TILE as f64 * pu.max(pv);
        let mut tiles = Vec::new();
        for ty in (rect.y0..rect.y1).step_by(TILE) {
            for tx in (rect.x0..rect.x1).step_by(TILE) {
                let (y_end, x_end) = ((ty + TILE).min(rect.y1), (tx + TILE).min(rect.x1));
                let q = [0.5 * (tx + x_end) as f64 * pu, self.glass_size_m[1] - 0.5 * (ty + y_end) as f64 * pv];
                let (rq, fq) = wiper.arm.polar(q);
                if rq + tile_radius < r_in || rq - tile_radius > r_out {
                    continue;
                }
                if rq > tile_radius {
                    let half = (tile_radius / rq).asin() / wiper.arm.sweep_rad.abs();
                    if fq + half < lo || fq - half > hi {
                        continue;
                    }
                }
                tiles.push(TexelRect { x0: tx, y0: ty, x1: x_end, y1: y_end });
            }
        }
        tiles
    }

    /// Bounding texel rectangle of the annular sector a segment swept.
    fn sector_rect(&self, seg: &SweepSegment, arm: &super::WiperArm, r_in: f64, r_out: f64) -> Option<TexelRect> {
        if seg.from == seg.to && !seg.from_stroke_start {
            return None;
        }
        let (a0, a1) = (arm.angle_at(seg.from), arm.angle_at(seg.to));
        let (lo, hi) = (a0.min(a1), a0.max(a1));
        let mut pts = vec![];
        for a in [lo, hi] {
            for r in [r_in.max(0.0), r_out] {
                pts.push([arm.pivot_m[0] + r * a.cos(), arm.pivot_m[1] + r * a.sin()]);
            }
        }
        let mut k = (lo / FRAC_PI_2).ceil();
        while k * FRAC_PI_2 <= hi {
            let a = k * FRAC_PI_2;
            pts.push([arm.pivot_m[0] + r_out * a.cos(), arm.pivot_m[1] + r_out * a.sin()]);
            k += 1.0;
        }
        let (pu, pv) = self.pitch();
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &pts {
            umin = umin.min(p[0]);
            umax = umax.max(p[0]);
            vmin = vmin.min(p[1]);
            vmax = vmax.max(p[1]);
        }
        // One texel of margin either side covers the centre-sampling edge.
        let x0 = ((umin / pu).floor() - 1.0).max(0.0) as usize;
        let x1 = (((umax / pu).ceil() + 1.0).max(0.0) as usize).min(self.width);
        let y0 = (((self.glass_size_m[1] - vmax) / pv).floor() - 1.0).max(0.0) as usize;
        let y1 = ((((self.glass_size_m[1] - vmin) / pv).ceil() + 1.0).max(0.0) as usize).min(self.height);
        (x0 < x1 && y0 < y1).then_some(TexelRect { x0, y0, x1, y1 })
    }
}

/// Row-major tiles merged into runs: side by side in one tile row, one
/// rectangle.
fn tile_runs(tiles: &[TexelRect]) -> Vec<TexelRect> {
    let mut runs: Vec<TexelRect> = Vec::new();
    for t in tiles {
        match runs.last_mut() {
            Some(run) if run.y0 == t.y0 && run.y1 == t.y1 && run.x1 == t.x0 => run.x1 = t.x1,
            _ => runs.push(*t),
        }
    }
    runs
}
