//! What the CPU works out for one multi-scale PSF before the GPU records
//! it ([`prepare`]): whether the GPU computes it at all
//! ([`gpu_directions`]), its buffers' shape (PSFs of one [`Shape`] share a
//! batch's passes), its uniform, its rows' chords, its wavelengths and the
//! layouts of its residue patches. A few hundred trigonometric calls and
//! about 1 KiB of uniforms a PSF.

use super::fft_mixed::radices;
use super::multiscale_params::{RowBand, add_eye, ms_params, row_params};
use super::multiscale_sub::{PreparedSub, SubShape, prepare_sub};
use super::params::{MAX_SUB_LEVELS, MsParams};
use super::residue_params::{MAX_WIPERS, exact_part};
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::{BLEND_START, MultiScale};
use windshield_optics::straylight::Eye;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::{PatchSampling, SampleGrid};
use windshield_optics::wiper::patch_layout::PatchLayout;

/// Most wavelengths a colour PSF rescales (`Windshield::spectral_samples`' limit).
pub const MAX_WAVELENGTHS: usize = 64;

/// How a PSF is seen: along which ray, in which colour, by which eye.
#[derive(Debug, Clone, Copy)]
pub struct Seen<'a> {
    /// The ray through the raked glass (its foreshortening).
    pub view: ObliqueView,
    /// In colour, each wavelength (metres, the PSF's `wavelength_m` the
    /// shortest) with its X, Y, Z weights (the optics crate's
    /// `spectral::xyz_weights`); None: monochrome.
    pub colour: Option<&'a [(f64, [f64; 3])]>,
    /// The eye's own glare (CIE 146) added, as the plugin's `Windshield::eye_glare`.
    pub eye: Option<Eye>,
}

impl Seen<'_> {
    /// Along `view`, monochrome, no eye term.
    pub fn along(view: ObliqueView) -> Self {
        Seen { view, colour: None, eye: None }
    }
}

/// One PSF of a batch: the wiper state, where on the glass (metres), the
/// settings and how it is seen.
#[derive(Debug, Clone, Copy)]
pub struct MsItem<'a> {
    pub wipers: &'a WiperSystem,
    pub center_m: [f64; 2],
    pub ms: &'a MultiScale,
    pub seen: Seen<'a>,
}

/// Most row groups a PSF takes (the focused observer takes one a band of
/// angles beyond level 0, `MultiScale::level_edges_rad`).
pub const MAX_ROW_GROUPS: usize = 12;

/// The sizes a PSF's buffers and plans take; PSFs of one shape run in one
/// batch's passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) struct Shape {
    pub n0: usize,
    pub out_n: usize,
    /// Rows of every set of streak rows.
    pub k: usize,
    /// Each row group's samples per row and sets of rows, `(m, sets)`;
    /// `(0, 0)` past the last group.
    pub groups: [(usize, usize); MAX_ROW_GROUPS],
    /// Its sub-patch levels (unstreaked glass with residue; none otherwise).
    pub sub: SubShape,
}

impl Shape {
    /// The row groups, `(m, sets)` each.
    pub fn row_groups(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.groups.iter().copied().take_while(|&(_, sets)| sets > 0)
    }

    /// Samples of one PSF's residue rows in every group.
    pub fn row_samples(&self) -> usize {
        self.row_groups().map(|(m, sets)| m * self.k * sets).sum()
    }

    /// Samples of one PSF's rows in its largest group (the transforms'
    /// buffers hold one group at a time).
    pub fn most_group_samples(&self) -> usize {
        self.row_groups().map(|(m, sets)| m * self.k * sets).max().unwrap_or(0)
    }

    /// Bytes of each per-PSF part of a plan's buffers: level 0 (its patch,
    /// its transform, its energies), the residue rows of every group, the
    /// transforms and energies of the largest group, the sub-patches and
    /// their transforms, and the drawn grids (glass, view, X Y Z, R G B).
    pub fn bytes_per_psf(&self) -> usize {
        self.n0 * self.n0 * 20
            + self.row_samples().max(1) * 8
            + self.most_group_samples().max(1) * 20
            + self.sub.samples() * 16
            + self.out_n * self.out_n * 36
    }

    /// The largest single buffer one PSF takes a part of (the device's
    /// storage binding limit holds for it times the batch): the patches'
    /// holds its rows, its level 0 and its sub-patches.
    pub fn largest_binding_per_psf(&self) -> usize {
        ((self.n0 * self.n0 + self.row_samples().max(1) + self.sub.samples()) * 8).max(self.out_n * self.out_n * 16)
    }
}

/// One row group of a PSF, planned: its uniform (the PSF's, with the
/// group's rows), its rows' half chords and each set's residue layout.
pub(super) struct PreparedGroup {
    pub params: MsParams,
    pub row_half: Vec<[f32; 2]>,
    pub layouts: Vec<PatchLayout>,
}

/// One PSF, planned: everything its passes read.
pub(super) struct Prepared<'a> {
    pub wipers: &'a WiperSystem,
    pub shape: Shape,
    /// Level 0's, the view's and the first row group's uniform (the whole
    /// PSF's where it has no rows).
    pub params: MsParams,
    /// Its row groups, the first one's uniform [`Prepared::params`].
    pub groups: Vec<PreparedGroup>,
    /// Per wavelength (s_hi, s_lo, s, 0) then its X, Y, Z weights; empty
    /// when monochrome.
    pub lambdas: Vec<[f32; 4]>,
    pub wavelength_m: f64,
    pub level0: PatchLayout,
    /// Its sub-patch levels, on unstreaked glass with residue under them.
    pub sub: Option<PreparedSub>,
}

/// Whether the GPU computes `ms`'s PSF at `center_m` of `wipers` (see the
/// multiscale module's docs), with the streak directions it would use.
pub fn gpu_directions(wipers: &WiperSystem, center_m: [f64; 2], ms: &MultiScale) -> Result<Vec<[f64; 2]>, String> {
    let ms = ms.validate().map_err(|e| e.to_string())?;
    directions(wipers, center_m, &ms).map(|(dirs, _)| dirs)
}

/// [`gpu_directions`] for settings already validated, and whether the PSF
/// takes sub-patch levels (unstreaked glass with residue under them).
fn directions(wipers: &WiperSystem, center_m: [f64; 2], ms: &MultiScale) -> Result<(Vec<[f64; 2]>, bool), String> {
    let edges = ms.level_edges_rad();
    if edges.len() == 1 {
        return Ok((Vec::new(), false));
    }
    if ms.observer_distance_m != 0.0 && edges.len() - 1 > MAX_ROW_GROUPS {
        return Err(format!(
            "{} bands of angles beyond level 0: the GPU takes the focused observer's rows in at most \
             {MAX_ROW_GROUPS}",
            edges.len() - 1
        ));
    }
    if ms.line_rows == 0 || radices(ms.line_rows).is_none() {
        return Err(format!(
            "line_rows = {}: the GPU takes streak rows whose count has no prime factor but 2, 3 and 5",
            ms.line_rows
        ));
    }
    let [w, h] = wipers.glass_size_m();
    let center = [center_m[0].clamp(0.0, w), center_m[1].clamp(0.0, h)];
    let dirs = wipers.streak_directions(center);
    if dirs.is_empty() {
        // Unstreaked glass: the CPU averages sub-patches beyond level 0,
        // and so do the sub-patch passes, unless every one is clear.
        let sub = !unstreaked_and_clear(wipers, center_m, ms);
        if sub && edges.len() - 1 > MAX_SUB_LEVELS {
            return Err(format!(
                "{} levels of sub-patches beyond level 0: the GPU takes at most {MAX_SUB_LEVELS}",
                edges.len() - 1
            ));
        }
        return Ok((Vec::new(), sub));
    }
    if dirs.len() > MAX_WIPERS {
        return Err(format!("{} streak directions, the GPU takes {MAX_WIPERS}", dirs.len()));
    }
    Ok((dirs, false))
}

/// Whether the unstreaked glass at `center_m` is, beyond level 0, what the
/// passes draw with no rows and no sub-patches: every sub-patch the CPU
/// would average is clear glass (`WiperSystem::is_clear`, exact), so that
/// their mean-removed light is exactly zero and the PSF is level 0 with
/// the clean pupil's Airy tail. The levels' weights beyond level 0 sum to
/// the one rise the passes weight the tail by.
fn unstreaked_and_clear(wipers: &WiperSystem, center_m: [f64; 2], ms: &MultiScale) -> bool {
    let [w, h] = wipers.glass_size_m();
    let squares: Vec<([f64; 2], f64)> = ms
        .sub_patch_squares(center_m)
        .into_iter()
        .map(|(c, size)| ([c[0].clamp(0.0, w), c[1].clamp(0.0, h)], size))
        .collect();
    // One square around them all first (a blade that misses it, or left
    // nothing in it, misses or left nothing in any part of it), then each:
    // a PSF has 16 a band of angles, each a few arctangents to check.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (c, size) in &squares {
        for k in 0..2 {
            lo[k] = lo[k].min(c[k] - 0.5 * size);
            hi[k] = hi[k].max(c[k] + 0.5 * size);
        }
    }
    let around = ([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])], (hi[0] - lo[0]).max(hi[1] - lo[1]));
    wipers.is_clear(around.0, around.1, ms.sub_n) || squares.iter().all(|&(c, size)| wipers.is_clear(c, size, ms.sub_n))
}

/// Plans `item`, refusing by name what [`gpu_directions`] refuses and
/// settings or views out of range.
pub(super) fn prepare<'a>(item: &MsItem<'a>) -> Result<Prepared<'a>, String> {
    let ms = item.ms.validate().map_err(|e| e.to_string())?;
    let view = item.seen.view.validate().map_err(|e| e.to_string())?;
    let colour = item.seen.colour;
    if colour.is_some_and(|c| c.is_empty() || c.len() > MAX_WAVELENGTHS) {
        return Err(format!("{} wavelengths: a colour PSF takes 1 to {MAX_WAVELENGTHS}", colour.map_or(0, <[_]>::len)));
    }
    let max_index = (ms.out_n / 2 + 1) as f64;
    let lambdas: Vec<[f32; 4]> = colour
        .unwrap_or(&[])
        .iter()
        .flat_map(|(l, w)| {
            let s = ms.wavelength_m / l;
            let hi = exact_part(s, s, max_index);
            [[hi as f32, (s - hi) as f32, s as f32, 0.0], [w[0] as f32, w[1] as f32, w[2] as f32, 0.0]]
        })
        .collect();
    let wipers = item.wipers;
    let (dirs, needs_sub) = directions(wipers, item.center_m, &ms)?;
    let [w, h] = wipers.glass_size_m();
    let clamp = |c: [f64; 2]| [c[0].clamp(0.0, w), c[1].clamp(0.0, h)];
    let center = clamp(item.center_m);
    let edges = ms.level_edges_rad();
    let level0 = wipers.micro_patch_layout(center, ms.pupil_m, ms.core_n).map_err(|e| e.to_string())?;
    let mut params = ms_params(&ms, &edges, view);
    params.wavelengths = (lambdas.len() / 2) as u32;
    if let Some(eye) = item.seen.eye {
        add_eye(&mut params, &ms, view, eye, colour);
    }
    // The row groups as the CPU's `multiscale_psf` takes its streak levels:
    // from the pupil's footprint one group over every angle beyond level 0;
    // for the focused observer one a band, each of its sets from the glass
    // d·θ_mid away along its direction on its side (each set's centre
    // clamped to the glass, as the CPU's sampler clamps it).
    let mut groups = Vec::new();
    if !dirs.is_empty() {
        let footprint = ms.observer_distance_m == 0.0;
        let bands: Vec<usize> = if footprint { vec![edges.len() - 1] } else { (1..edges.len()).collect() };
        for l in bands {
            let inner = if footprint { 0 } else { l - 1 };
            let outer = if footprint { ms.reach_rad } else { edges[l] };
            let sampling = ms.streak_row_sampling(outer);
            let (dx, m, dy) = sampling;
            let theta_mid = (BLEND_START * edges[inner] * outer).sqrt();
            let mut sets = Vec::new();
            let mut layouts = Vec::new();
            for &along in &dirs {
                let sides: &[f64] = if footprint { &[0.0] } else { &[1.0, -1.0] };
                for &side in sides {
                    let offset = side * ms.observer_distance_m * theta_mid;
                    let c = if footprint {
                        center
                    } else {
                        clamp([item.center_m[0] + offset * along[0], item.center_m[1] + offset * along[1]])
                    };
                    let grid = SampleGrid {
                        center: c,
                        along,
                        pitch_along_m: dx,
                        n_along: m,
                        pitch_across_m: dy,
                        rows: ms.line_rows,
                    };
                    layouts.push(wipers.patch_layout(&grid, PatchSampling::Tent).map_err(|e| e.to_string())?);
                    sets.push((along, side));
                }
            }
            let band = RowBand {
                sets: &sets,
                sampling,
                band_rad: [edges[inner], outer],
                last: l + 1 == edges.len() || footprint,
            };
            let (group_params, row_half) = row_params(&params, &ms, &band);
            groups.push(PreparedGroup { params: group_params, row_half, layouts });
        }
    }
    let mut shape_groups = [(0, 0); MAX_ROW_GROUPS];
    for (g, group) in shape_groups.iter_mut().zip(&groups) {
        *g = (group.params.m as usize, group.layouts.len());
    }
    let sub = if needs_sub { Some(prepare_sub(wipers, item.center_m, &ms)?) } else { None };
    let k = if groups.is_empty() { 0 } else { ms.line_rows };
    let sub_shape = sub.as_ref().map_or(SubShape::default(), |s| s.shape);
    let shape = Shape { n0: ms.core_n, out_n: ms.out_n, k, groups: shape_groups, sub: sub_shape };
    let params = groups.first().map_or(params, |g| g.params);
    Ok(Prepared { wipers, shape, params, groups, lambdas, wavelength_m: ms.wavelength_m, level0, sub })
}
