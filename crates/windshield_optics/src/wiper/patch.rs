//! The micro view: the transmittance of any small square of the glass at
//! any resolution, evaluated from the wiper state (not from the texture).
//!
//! Patch convention: `n`×`n` samples of pitch `size/n` centred on `center`
//! with the grid convention of [`crate::grid`]; rows run *down* the glass
//! (row `i` at `v = c_v − (i − ⌊n/2⌋)·pitch`), columns along +u, as in an
//! image. Each sample is the blade profile tent-filtered over one pitch
//! radially (see [`super::blade`]), so fine streaks are filtered, not
//! aliased.
//!
//! Speed: every stroke's chatter is value noise over the same 1.5° cells
//! of the arc, so over a patch (which spans one or two of them) the stroke
//! accumulation `A(s)` is exactly two numbers a cell and a smoothstep
//! (`chatter_cells.rs`); where the stroke in progress has passed a
//! sample, two more, chosen per sample, so the blade's edge, where `A`
//! jumps, is resolved exactly. The blade profile filtered at the sample's
//! footprint is tabulated over the patch's radii as the piecewise-linear
//! function it is ([`super::blade::TentTable`]). A wiper whose blade misses
//! the patch is skipped, and where the patch is small against its radius a
//! row's polar coordinates are two short power series in the sample's place
//! along it and the row runs through the branch-free loops of
//! `patch_kernel.rs`.

use super::WiperSystem;
use super::blade::TentTable;
use super::chatter_cells::AccumulationTable;
use super::patch_kernel::fast_row;
use super::patch_lookups::RowWiper;
use super::patch_store::{bounded_moduli, store_amplitude};
use crate::error::{OpticsError, in_range, positive};
use crate::grid::{Field, Grid};
use crate::real::Real;
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use std::mem::MaybeUninit;

/// How each patch sample sees the residue beneath it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PatchSampling {
    /// The blade profile tent-filtered over one pitch radially (the
    /// default): fine streaks are filtered, not aliased, at the price of
    /// damping the far field by sinc⁴(θΔx/λ) across the arcs
    /// ([`tent_transfer`]).
    #[default]
    Tent,
    /// The profile at the sample's radius itself (its 1 µm table
    /// interpolated): no damping, and every streak finer than two pitches
    /// aliased. Right for a reference sampled finely enough that the
    /// residue holds no light beyond its Nyquist angle.
    Point,
}

/// The intensity transfer of [`PatchSampling::Tent`] at a spatial frequency
/// `f_per_m` across the arcs, pitch `pitch_m`: a tent of half-width Δx has
/// the amplitude transfer sinc²(fΔx) (sinc x = sin πx / πx), so the
/// intensity is damped by sinc⁴(fΔx). Divide a tent-sampled spectrum by it
/// to undo the filter inside its passband.
pub fn tent_transfer(f_per_m: f64, pitch_m: f64) -> f64 {
    let x = std::f64::consts::PI * f_per_m * pitch_m;
    let sinc = if x.abs() < 1e-8 { 1.0 } else { x.sin() / x };
    sinc.powi(4)
}

/// A thin residue film that delays the phase (docs/PHYSICS.md §3): thickness
/// `thickness_m · Σρ`, phase `2π(n − 1)h/λ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Film {
    /// Film thickness where the residue is 1, metres (0–10 µm).
    pub thickness_m: f64,
    /// Refractive index of the film (1–2; water 1.333).
    pub index: f64,
}

impl Film {
    /// A water film up to 1 µm thick (water n = 1.333 at 589 nm: Hale &
    /// Querry, Appl. Opt. 12(3):555, 1973).
    pub const WATER: Film = Film { thickness_m: 1.0e-6, index: 1.333 };
}

/// Points of a patch's table of `A(s)` (see the module docs).
pub(super) const TABLE_LEN: usize = 257;

/// Where a patch's table of `A(s)` lies, and the patch's place about one
/// wiper's pivot.
#[derive(Debug, Clone, Copy)]
pub(super) struct TableSpan {
    /// Sweep fraction of the table's first point.
    pub lo: f64,
    /// Sweep fraction between table points.
    pub step: f64,
    /// Radii the patch spans about the pivot, metres (with a sample's margin).
    pub r_range: [f64; 2],
    /// The blade never reaches the patch.
    pub misses: bool,
    /// Radius of the patch centre, metres.
    pub r_center: f64,
    /// Unit vector from the pivot to the patch centre.
    pub toward_center: [f64; 2],
    /// Sweep fraction of the patch centre.
    pub center_frac: f64,
    /// Small enough against its radius for the angle's series.
    pub fast_angle: bool,
}

/// Rows of samples along any direction on the glass: sample `j` of row
/// `i` at `center + (j − ⌊n/2⌋)·Δx·a + (⌊rows/2⌋ − i)·Δy·a⊥`, with `a` the
/// unit direction `along` (glass u, v) and `a⊥` it turned +90° (towards +v
/// for `a` = +u): with `a` = +u and Δy = Δx, the patch convention above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleGrid {
    /// Centre, glass metres.
    pub center: [f64; 2],
    /// Unit direction of the rows, glass (u, v).
    pub along: [f64; 2],
    /// Pitch along a row, metres (also the tent's half-width).
    pub pitch_along_m: f64,
    /// Samples per row.
    pub n_along: usize,
    /// Distance between rows, metres.
    pub pitch_across_m: f64,
    /// Rows.
    pub rows: usize,
}

impl SampleGrid {
    /// Side of the square the patch's tables span, metres: the grid itself
    /// when it is axis-aligned and square (as before rows existed), its
    /// diagonal otherwise.
    pub(super) fn extent_m(&self) -> f64 {
        let (la, lc) = (self.n_along as f64 * self.pitch_along_m, self.rows as f64 * self.pitch_across_m);
        if self.along == [1.0, 0.0] { la.max(lc) } else { la.hypot(lc) }
    }

    #[inline]
    fn position(&self, i: usize, j: usize) -> [f64; 2] {
        let x = (j as f64 - (self.n_along / 2) as f64) * self.pitch_along_m;
        let y = ((self.rows / 2) as f64 - i as f64) * self.pitch_across_m;
        let [a, b] = self.along;
        [self.center[0] + x * a - y * b, self.center[1] + x * b + y * a]
    }
}

impl WiperSystem {
    /// Amplitude transmittance `Π(1 − ρ_w)` at every sample of `grid`,
    /// row-major (`rows` × `n_along`), each sample seen through `sampling`'s
    /// filter along the arcs' normal.
    pub fn sample_grid_amplitude(&self, grid: &SampleGrid, sampling: PatchSampling) -> Result<Vec<f64>, OpticsError> {
        self.check_grid(grid)?;
        Ok(self.grid_amplitude(grid, sampling))
    }

    /// Checks a grid's centre, pitches, direction and size.
    pub(super) fn check_grid(&self, grid: &SampleGrid) -> Result<(), OpticsError> {
        let [w, h] = self.glass_size_m;
        in_range("grid_center_u_m", grid.center[0], 0.0, w, "inside the glass width")?;
        in_range("grid_center_v_m", grid.center[1], 0.0, h, "inside the glass height")?;
        in_range("grid_pitch_along_m", grid.pitch_along_m, 1e-7, 1e-3, "between 0.1 µm and 1 mm")?;
        in_range("grid_pitch_across_m", grid.pitch_across_m, 1e-7, 1e-2, "between 0.1 µm and 10 mm")?;
        let norm = grid.along[0].hypot(grid.along[1]);
        in_range("grid_along", norm, 0.999, 1.001, "a unit vector")?;
        if grid.n_along == 0 || grid.rows == 0 || grid.n_along * grid.rows > 1 << 26 {
            return Err(OpticsError::BadSize {
                name: "grid_samples",
                value: grid.n_along * grid.rows,
                valid: "between 1 and 2^26",
            });
        }
        Ok(())
    }

    /// The directions (unit glass (u, v), from the pivot outwards) across
    /// which the residue at `center` is streaked: the arcs' normal of every
    /// blade that has swept it. Wide-angle glare lies along these.
    pub fn streak_directions(&self, center: [f64; 2]) -> Vec<[f64; 2]> {
        self.wipers
            .iter()
            .enumerate()
            .filter_map(|(w, wiper)| {
                let (r, frac) = wiper.arm.polar(center);
                let on_blade = r >= wiper.blade.inner_m() && r <= wiper.blade.inner_m() + wiper.blade.length_m();
                if !on_blade || !self.has_residue_at(w, frac) {
                    return None;
                }
                let d = [center[0] - wiper.arm.pivot_m[0], center[1] - wiper.arm.pivot_m[1]];
                Some([d[0] / r, d[1] / r])
            })
            .collect()
    }

    /// Where wiper `w`'s table of `A(s)` spans over a patch of side `size_m`
    /// and `n` samples centred at `center`, from the patch's boundary; None
    /// around the pivot, where the patch spans all angles and no smooth
    /// table exists.
    pub(super) fn table_span(&self, w: usize, center: [f64; 2], size_m: f64, n: usize) -> Option<TableSpan> {
        let arm = &self.wipers[w].arm;
        // Range of sweep fraction over the patch, from its boundary. Along
        // a straight edge that misses the pivot the polar angle is
        // monotonic, so the fraction's extremes are at the corners (where
        // the edge crosses the window's cut the span exceeds half a sweep
        // either way, and the patch has no table).
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let h = 0.5 * size_m * (1.0 + 1e-3);
        for p in [[-h, -h], [h, -h], [-h, h], [h, h]] {
            let s = arm.polar([center[0] + p[0], center[1] + p[1]]).1;
            (lo, hi) = (lo.min(s), hi.max(s));
        }
        // The radius's range over the square, exactly: its point nearest
        // the pivot (the pivot clamped into it) and its farthest corner.
        let (cx, cy) = (center[0] - arm.pivot_m[0], center[1] - arm.pivot_m[1]);
        let r_lo = (0f64.clamp(cx - h, cx + h)).hypot(0f64.clamp(cy - h, cy + h));
        let r_hi = (cx.abs() + h).hypot(cy.abs() + h);
        let margin = size_m / n as f64;
        let r_range = [(r_lo - margin).max(0.0), r_hi + margin];
        let (r_center, center_frac) = arm.polar(center);
        if r_center < size_m || hi - lo > 0.5 {
            return None;
        }
        let blade = &self.wipers[w].blade;
        let reach = std::f64::consts::SQRT_2 * h + size_m / n as f64;
        let misses = hi < 0.0
            || lo > 1.0
            || r_center + reach < blade.inner_m()
            || r_center - reach > blade.inner_m() + blade.length_m();
        let toward_center = [(center[0] - arm.pivot_m[0]) / r_center, (center[1] - arm.pivot_m[1]) / r_center];
        let fast_angle = std::f64::consts::SQRT_2 * h < 0.05 * r_center;
        // The chatter varies over 1.5° cells and a patch spans a fraction of
        // a cell: 257 points make linear interpolation exact to ~1e-9.
        let step = ((hi - lo) / (TABLE_LEN - 1) as f64).max(f64::EPSILON);
        Some(TableSpan { lo, step, r_range, misses, r_center, toward_center, center_frac, fast_angle })
    }

    /// Each wiper's [`AccumulationTable`] over `grid`'s bounding square.
    pub(super) fn accumulation_tables(&self, grid: &SampleGrid) -> Vec<Option<AccumulationTable>> {
        let size_m = grid.extent_m();
        let cells_n = (size_m / grid.pitch_along_m).ceil() as usize;
        (0..self.wipers.len()).map(|w| self.accumulation_table(w, grid.center, size_m, cells_n)).collect()
    }

    fn accumulation_table(&self, w: usize, center: [f64; 2], size_m: f64, n: usize) -> Option<AccumulationTable> {
        let span = self.table_span(w, center, size_m, n)?;
        let TableSpan { lo, step, r_range, misses, toward_center, center_frac, fast_angle, .. } = span;
        // A blade that misses the patch needs no cells; one cell keeps the
        // table well formed.
        let hi = if misses { lo } else { lo + step * (TABLE_LEN - 1) as f64 };
        let cells = self.chatter_cells(w, lo, hi);
        Some(AccumulationTable { cells, r_range, misses, toward_center, center_frac, fast_angle })
    }

    /// The axis-aligned square grid of an `n`×`n` patch of side `size_m`.
    pub(super) fn patch_grid(center: [f64; 2], size_m: f64, n: usize) -> SampleGrid {
        let pitch = size_m / n as f64;
        SampleGrid { center, along: [1.0, 0.0], pitch_along_m: pitch, n_along: n, pitch_across_m: pitch, rows: n }
    }

    /// The amplitude `Π(1 − ρ_w)` at every sample of `grid`, row-major.
    fn grid_amplitude(&self, grid: &SampleGrid, sampling: PatchSampling) -> Vec<f64> {
        self.residue_rows(grid, sampling, Vec::new(), |_, amp, row| {
            for (o, &a) in row.iter_mut().zip(amp) {
                o.write(a);
            }
            bounded_moduli(amp)
        })
        .0
    }

    /// Residue `Σ_w ρ_w` and amplitude `Π(1 − ρ_w)` of every sample of
    /// `grid` (see [`SampleGrid`]), one row at a time: `write(total, amp,
    /// out_row)` turns each row into the caller's values while it is in
    /// cache, so that no whole-grid residue array is kept where none is
    /// needed; it must write every value of `out_row` (`grid.n_along` of
    /// them), and say whether every |amp| is within [`super::patch_store::MODULUS_LIMIT`]
    /// (checked as it writes, while the row is in registers). The values go into `values`' allocation (its contents are
    /// dropped), so that a caller that keeps one patch's buffer for the next
    /// pays no page faults. Returns the values, row-major, and whether every
    /// amplitude is within [`super::patch_store::MODULUS_LIMIT`] (false where one is NaN), found
    /// while each row is in cache: the output is written once and never read
    /// back here, which at 512² saved a zeroing pass and two validation
    /// passes over 4 MiB.
    fn residue_rows<T: Send>(
        &self,
        grid: &SampleGrid,
        sampling: PatchSampling,
        mut values: Vec<T>,
        write: impl Fn(&[f64], &[f64], &mut [MaybeUninit<T>]) -> bool + Sync,
    ) -> (Vec<T>, bool) {
        values.clear();
        values.reserve(grid.n_along * grid.rows);
        let bounded =
            self.residue_rows_into(grid, sampling, &mut values.spare_capacity_mut()[..grid.n_along * grid.rows], write);
        // SAFETY: residue_rows_into called `write` on every row of the
        // first n_along·rows values, and `write` initialises all of a row.
        unsafe { values.set_len(grid.n_along * grid.rows) };
        (values, bounded)
    }

    fn residue_rows_into<T: Send>(
        &self,
        grid: &SampleGrid,
        sampling: PatchSampling,
        out: &mut [MaybeUninit<T>],
        write: impl Fn(&[f64], &[f64], &mut [MaybeUninit<T>]) -> bool + Sync,
    ) -> bool {
        let pitch = grid.pitch_along_m;
        let filter_m = match sampling {
            PatchSampling::Tent => pitch,
            PatchSampling::Point => 0.0,
        };
        // The tables span the grid's bounding square (the patch itself
        // when it is axis-aligned and square, as before rows existed).
        let (center, n) = (grid.center, grid.n_along);
        let size_m = grid.extent_m();
        let tables = self.accumulation_tables(grid);
        let current = self.current_stroke().map(|s| (s, s.fraction_at(self.time_s)));
        // Each blade's filtered profile tabulated over the radii the grid
        // spans (around a pivot: every radius out to the far corner).
        let tents: Vec<Option<TentTable>> = tables
            .iter()
            .zip(&self.wipers)
            .map(|(table, wiper)| match table {
                Some(t) if t.misses => None,
                Some(t) => Some(wiper.blade.tent_table(filter_m, t.r_range[0], t.r_range[1])),
                None => {
                    let (r_center, _) = wiper.arm.polar(center);
                    Some(wiper.blade.tent_table(filter_m, 0.0, r_center + std::f64::consts::SQRT_2 * size_m + pitch))
                }
            })
            .collect();
        let kernels: Vec<Option<RowWiper>> = tables
            .iter()
            .zip(&tents)
            .zip(&self.wipers)
            .map(|((table, tent), wiper)| match (table, tent) {
                (Some(t), Some(tent)) if t.fast_angle => Some(RowWiper {
                    tent,
                    cells: &t.cells,
                    current,
                    pivot_m: wiper.arm.pivot_m,
                    toward_center: t.toward_center,
                    center_frac: t.center_frac,
                    inv_sweep: 1.0 / wiper.arm.sweep_rad,
                }),
                _ => None,
            })
            .collect();
        let step = [pitch * grid.along[0], pitch * grid.along[1]];
        out.par_chunks_mut(n)
            .enumerate()
            .map_init(
                || (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]),
                |(radius, frac, total, amp), (i, row_out)| {
                    let (total, amp) = (&mut total[..], &mut amp[..]);
                    // The row's sums start at 0 and 1: written by its first
                    // fast wiper (0 + ρ, 1 − ρ), else filled here.
                    let mut fresh = true;
                    let p0 = grid.position(i, 0);
                    for (w, ((table, tent), kernel)) in tables.iter().zip(&tents).zip(&kernels).enumerate() {
                        let Some(tent) = tent else { continue };
                        if let Some(k) = kernel {
                            fast_row(k, p0, step, [radius, frac], [total, amp], fresh);
                            fresh = false;
                            continue;
                        }
                        if fresh {
                            total.fill(0.0);
                            amp.fill(1.0);
                            fresh = false;
                        }
                        // Large patches, or around a pivot: the exact polar
                        // coordinates and, without a table, the exact sum.
                        let wiper = &self.wipers[w];
                        for j in 0..n {
                            let (r, s) = wiper.arm.polar(grid.position(i, j));
                            let delta = tent.at(r);
                            if delta == 0.0 || !(0.0..=1.0).contains(&s) {
                                continue;
                            }
                            let a = match table {
                                Some(t) => {
                                    let passed = current.is_some_and(|(stroke, reached)| stroke.has_passed(s, reached));
                                    t.cells.at(s, passed)
                                }
                                None => self.accumulation(w, s),
                            };
                            let rho = delta * a;
                            total[j] += rho;
                            amp[j] *= 1.0 - rho;
                        }
                    }
                    if fresh {
                        total.fill(0.0);
                        amp.fill(1.0);
                    }
                    write(total, amp, row_out)
                },
            )
            .reduce(|| true, |a, b| a & b)
    }

    pub(super) fn check_patch(&self, center: [f64; 2], size_m: f64, n: usize) -> Result<(), OpticsError> {
        let [w, h] = self.glass_size_m;
        in_range("patch_u_m", center[0], 0.0, w, "inside the glass width")?;
        in_range("patch_v_m", center[1], 0.0, h, "inside the glass height")?;
        in_range("patch_size_m", size_m, 1e-5, 0.1, "between 0.01 mm and 100 mm")?;
        Grid::try_new(n, size_m / n as f64).map(|_| ())
    }

    /// Amplitude transmittance of an `n`×`n` patch of side `size_m` centred
    /// at `center` (glass metres), row-major; see the module docs.
    pub fn micro_patch_amplitude(&self, center: [f64; 2], size_m: f64, n: usize) -> Vec<f64> {
        self.grid_amplitude(&Self::patch_grid(center, size_m, n), PatchSampling::Tent)
    }

    /// The complex transmittance of a patch, validated, with an optional
    /// phase film at `wavelength_m`: `t = Π(1 − ρ_w)·exp(j2π(n−1)h/λ)`.
    pub fn micro_patch(
        &self,
        center: [f64; 2],
        size_m: f64,
        n: usize,
        film: Option<Film>,
        wavelength_m: f64,
    ) -> Result<Field<f64>, OpticsError> {
        self.micro_patch_sampled(center, size_m, n, film, wavelength_m, PatchSampling::Tent)
    }

    /// [`WiperSystem::micro_patch`] with a chosen [`PatchSampling`].
    pub fn micro_patch_sampled(
        &self,
        center: [f64; 2],
        size_m: f64,
        n: usize,
        film: Option<Film>,
        wavelength_m: f64,
        sampling: PatchSampling,
    ) -> Result<Field<f64>, OpticsError> {
        self.patch_field(center, size_m, n, film, wavelength_m, sampling, Vec::new())
    }

    /// [`WiperSystem::micro_patch_sampled`] into `out`, reusing its
    /// allocation: a steady stream of patches of one size allocates nothing
    /// and touches no new page. On error `out` holds zeros on its old grid.
    ///
    /// `out` may be `f32` or `f64`: the residue, its film phase and the
    /// modulus check are computed in `f64` either way and rounded once as
    /// each sample is stored, so an `f32` patch is the `f64` patch rounded
    /// (what an `f32` transform would cast it to) at half the bytes written.
    #[allow(clippy::too_many_arguments)]
    pub fn micro_patch_into<T: Real>(
        &self,
        center: [f64; 2],
        size_m: f64,
        n: usize,
        film: Option<Film>,
        wavelength_m: f64,
        sampling: PatchSampling,
        out: &mut Field<T>,
    ) -> Result<(), OpticsError> {
        let old_grid = out.grid();
        match self.patch_field(center, size_m, n, film, wavelength_m, sampling, out.take_data()) {
            Ok(field) => {
                *out = field;
                Ok(())
            }
            Err(e) => {
                *out = Field::zeros(old_grid);
                Err(e)
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn patch_field<T: Real>(
        &self,
        center: [f64; 2],
        size_m: f64,
        n: usize,
        film: Option<Film>,
        wavelength_m: f64,
        sampling: PatchSampling,
        reuse: Vec<Complex<T>>,
    ) -> Result<Field<T>, OpticsError> {
        self.check_patch(center, size_m, n)?;
        positive("wavelength_m", wavelength_m)?;
        if let Some(f) = film {
            in_range("film_thickness_m", f.thickness_m, 0.0, 1e-5, "between 0 and 10 µm")?;
            in_range("film_index", f.index, 1.0, 2.0, "between 1 and 2")?;
        }
        let grid = Grid::try_new(n, size_m / n as f64)?;
        // Each row's residue becomes the transmittance while in cache.
        let patch = Self::patch_grid(center, size_m, n);
        let (data, bounded) = match film {
            Some(f) => self.residue_rows(&patch, sampling, reuse, |total, amp, row| {
                for ((t, &total), &amp) in row.iter_mut().zip(total).zip(amp) {
                    let turns = ((f.index - 1.0) * f.thickness_m * total / wavelength_m).rem_euclid(1.0);
                    let z = Complex::from_polar(amp, std::f64::consts::TAU * turns);
                    t.write(Complex::new(T::of_f64(z.re), T::of_f64(z.im)));
                }
                bounded_moduli(amp)
            }),
            None => self.residue_rows(&patch, sampling, reuse, |_, amp, row| store_amplitude(amp, row)),
        };
        // |t| = |Π(1 − ρ)| with or without the film's phase, so the rows'
        // largest modulus is the whole check of a transmittance; the full
        // scan (which finds the sample) runs only where it fails.
        if !bounded {
            return Field::try_transmittance(grid, data);
        }
        Ok(Field::from_checked_transmittance(grid, data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The span's sweep fractions, found at the patch's corners, against
    /// the fractions at 1025 points along each edge (a finer sampling):
    /// over a grid of patch centres and sizes on the glass, both wipers,
    /// the corners' range holds every sampled fraction and is no wider.
    #[test]
    fn the_sweep_and_radius_ranges_bound_the_whole_patch() {
        let system = WiperSystem::night_after_rain(3);
        let [gw, gh] = system.glass_size_m();
        let mut checked = 0;
        for (iu, iv, size_m) in (0..12).flat_map(|i| (0..6).flat_map(move |j| [(i, j, 6e-3), (i, j, 0.05)])) {
            let center = [gw * (iu as f64 + 0.5) / 12.0, gh * (iv as f64 + 0.5) / 6.0];
            for w in 0..system.wipers.len() {
                let Some(span) = system.table_span(w, center, size_m, 256) else { continue };
                let hi = span.lo + span.step * (TABLE_LEN - 1) as f64;
                let arm = &system.wipers[w].arm;
                let h = 0.5 * size_m * (1.0 + 1e-3);
                let (mut lo_f, mut hi_f) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut r_lo_f, mut r_hi_f) = (f64::INFINITY, f64::NEG_INFINITY);
                for k in 0..=1024 {
                    let t = -h + 2.0 * h * k as f64 / 1024.0;
                    for p in [[t, -h], [t, h], [-h, t], [h, t]] {
                        let (r, s) = arm.polar([center[0] + p[0], center[1] + p[1]]);
                        (lo_f, hi_f) = (lo_f.min(s), hi_f.max(s));
                        (r_lo_f, r_hi_f) = (r_lo_f.min(r), r_hi_f.max(r));
                    }
                }
                // The radius's range holds the edges' (the pivot lies outside
                // a patch with a table, so the nearest point is on an edge),
                // one sample's margin wider and no more: the sampled least
                // radius lies above the exact one by the arc's bow between
                // samples, (2h/1024)²/(8r).
                let margin = size_m / 256.0;
                let bow = (2.0 * h / 1024.0).powi(2) / (8.0 * r_lo_f) + 1e-12;
                let [r0, r1] = span.r_range;
                assert!(
                    r0 <= (r_lo_f - margin).max(0.0) + 1e-12 && r0 >= r_lo_f - margin - bow,
                    "wiper {w} at {center:?}: radii from {r0} against {r_lo_f} − {margin}"
                );
                assert!(
                    (r1 - (r_hi_f + margin)).abs() <= 1e-12,
                    "wiper {w} at {center:?}: radii to {r1} against {r_hi_f}"
                );
                let tol = 1e-12 * (hi - span.lo).max(1e-9);
                assert!(
                    span.lo <= lo_f + tol && hi >= hi_f - tol,
                    "wiper {w} at {center:?}: {} … {hi} vs {lo_f} … {hi_f}",
                    span.lo
                );
                assert!((span.lo - lo_f).abs() <= tol && (hi - hi_f).abs() <= tol.max(1e-12 * hi.abs()), "no wider");
                checked += 1;
            }
        }
        assert!(checked > 50, "{checked} spans checked");
    }
}
