//! The residue pass's uniform (`residue.wgsl`'s `ResidueBatch`) from the
//! optics crate's `PatchLayout`s: per batch, where each wiper's synced
//! data lie (`ResidueBlade`); per patch, its grid (`ResidueParams`) and
//! each wiper's part (`ResidueWiper`), each large number split so that
//! f32 holds it (see `residue.rs`'s module docs).

use super::params::{
    MaskParams, RESIDUE_HAS_CURRENT, RESIDUE_OUTWARD, RESIDUE_SWEPT, ResidueBlade, ResidueParams, ResidueWiper,
};
use std::mem::size_of;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::wiper::blade::PROFILE_STEP_M;
use windshield_optics::wiper::patch::Film;
use windshield_optics::wiper::patch_layout::{ChatterTerm, PatchLayout, PatchWiper};

/// Most wipers a patch has (the optics crate's limit, and the uniform's
/// array of wipers).
pub const MAX_WIPERS: usize = 4;

/// Patches (or masks) one dispatch runs: their uniforms are one uniform
/// block (`residue.wgsl`; [`BATCH_BYTES`], within the 64 KiB every device
/// binds). A storage array of any length measured slower on lavapipe,
/// which loaded every parameter per invocation: the 256² patch's samples
/// pass took 27.7 ms against 14.8 ms, the pupil pass 3.9 against 1.4
/// (`benches/gpu_psf.rs`, the same hour).
pub const UNIFORM_BATCH: usize = 64;

/// Byte offset of the patches' [`ResidueParams`] in the residue uniform
/// (after each wiper's [`ResidueBlade`]).
pub const BATCH_PATCHES_OFFSET: usize = MAX_WIPERS * size_of::<ResidueBlade>();

/// Byte offset of the patches' [`ResidueWiper`]s in the residue uniform:
/// patch `p`'s wiper `w` is entry `p·wipers + w`, so a batch of
/// two-wiper patches sends two entries a patch, not [`MAX_WIPERS`].
pub const BATCH_WIPERS_OFFSET: usize = BATCH_PATCHES_OFFSET + UNIFORM_BATCH * size_of::<ResidueParams>();

/// Bytes of the residue uniform.
pub const BATCH_BYTES: usize = BATCH_WIPERS_OFFSET + UNIFORM_BATCH * MAX_WIPERS * size_of::<ResidueWiper>();

/// One patch's part of the residue uniform: its grid, and its wipers'
/// parts (`wipers[..head.wipers]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct PatchUniform {
    pub head: ResidueParams,
    pub wipers: [ResidueWiper; MAX_WIPERS],
}

/// `x·2^q` rounded, over `2^q`, with `q` the largest for which `x·2^q·m`
/// stays below 2²² for every index `|m| ≤ max_index`: then index × the
/// result is exact in f32 (and a sum of two such products too).
pub(crate) fn exact_part(x: f64, other: f64, max_index: f64) -> f64 {
    let bound = (max_index * x.abs().max(other.abs())).max(1.0);
    let q = 22 - bound.log2().ceil() as i32;
    let scale = 2f64.powi(q);
    (x * scale).round() / scale
}

/// One wiper's part of a patch from its layout (see the module docs).
fn residue_wiper(layout: &PatchLayout, w: &PatchWiper) -> ResidueWiper {
    if w.misses {
        return ResidueWiper::default();
    }
    let g = &layout.grid;
    let (a, e) = (g.along, w.toward_center);
    let a_perp = [-a[1], a[0]];
    let dot = |u: [f64; 2], v: [f64; 2]| u[0] * v[0] + u[1] * v[1];
    let cross = |u: [f64; 2], v: [f64; 2]| u[0] * v[1] - u[1] * v[0];
    let (pa, pc) = (g.pitch_along_m / PROFILE_STEP_M, g.pitch_across_m / PROFILE_STEP_M);
    let (along_j, along_i) = (pa * dot(a, e), pc * dot(a_perp, e));
    let max_index = (g.n_along.max(g.rows) / 2 + 1) as f64;
    let (along_j_hi, along_i_hi) = (exact_part(along_j, along_i, max_index), exact_part(along_i, along_j, max_index));
    let center_cells = (w.center_radius_m - w.blade_inner_m) / PROFILE_STEP_M;
    let center_cell = center_cells.floor();
    let chatter_lo = w.table_lo * w.chatter_cells_per_fraction;
    let s_c = w.center_fraction;
    let current = w.current;
    let current_seed = current.map_or(0, |c| c.seed);
    let flags = RESIDUE_SWEPT
        | if current.is_some() { RESIDUE_HAS_CURRENT } else { 0 }
        | if current.is_some_and(|c| c.outward) { RESIDUE_OUTWARD } else { 0 };
    ResidueWiper {
        flags,
        center_cell: center_cell as i32,
        chatter_cell_lo: chatter_lo.floor() as i32,
        current_seed_lo: current_seed as u32,
        current_seed_hi: (current_seed >> 32) as u32,
        center_cell_frac: (center_cells - center_cell) as f32,
        along_j_hi: along_j_hi as f32,
        along_j_lo: (along_j - along_j_hi) as f32,
        along_i_hi: along_i_hi as f32,
        along_i_lo: (along_i - along_i_hi) as f32,
        across_j: (pa * cross(e, a)) as f32,
        across_i: (pc * cross(e, a_perp)) as f32,
        center_radius_cells: (w.center_radius_m / PROFILE_STEP_M) as f32,
        table_offset: ((s_c - w.table_lo) / w.table_step) as f32,
        table_per_fraction: (1.0 / w.table_step) as f32,
        inv_sweep: w.inv_sweep_per_rad as f32,
        fraction_min: (-s_c) as f32,
        fraction_max: (1.0 - s_c) as f32,
        reached: current.map_or(0.0, |c| c.reached - s_c) as f32,
        chatter_frac_lo: (chatter_lo - chatter_lo.floor()) as f32,
        chatter_step: (w.table_step * w.chatter_cells_per_fraction) as f32,
        current_deposit: current.map_or(0.0, |c| c.deposit) as f32,
        current_removal: current.map_or(0.0, |c| c.removal) as f32,
        ..ResidueWiper::default()
    }
}

/// Where each wiper's synced data lie: its blade's cells from
/// `blade_offsets[w]` (`blade_cells[w]` of them) and its chatter `terms[w]`,
/// one wiper's after another's.
pub(super) fn residue_blades(
    blade_offsets: &[u32],
    blade_cells: &[u32],
    terms: &[Vec<ChatterTerm>],
) -> [ResidueBlade; MAX_WIPERS] {
    let mut blades = [ResidueBlade::default(); MAX_WIPERS];
    let mut chatter_offset = 0u32;
    for (w, blade) in blades.iter_mut().enumerate().take(blade_offsets.len().min(terms.len())) {
        let count = terms[w].len() as u32;
        *blade = ResidueBlade {
            blade_offset: blade_offsets[w],
            blade_cells: blade_cells.get(w).copied().unwrap_or(0),
            chatter_offset,
            chatter_count: count,
        };
        chatter_offset += count;
    }
    blades
}

/// The patch's part of the uniform, with the film checked as the CPU
/// checks it, against `blades` (the synced state's: every wiper the layout
/// sweeps must have the blade the state holds).
pub(super) fn residue_params(
    layout: &PatchLayout,
    film: Option<Film>,
    wavelength_m: f64,
    blades: &[ResidueBlade; MAX_WIPERS],
) -> Result<PatchUniform, String> {
    if !(wavelength_m.is_finite() && wavelength_m > 0.0) {
        return Err(format!("wavelength_m = {wavelength_m} is invalid: must be finite and greater than 0"));
    }
    if let Some(f) = film {
        if !(0.0..=1e-5).contains(&f.thickness_m) {
            return Err(format!("film_thickness_m = {} is invalid: must be between 0 and 10 µm", f.thickness_m));
        }
        if !(1.0..=2.0).contains(&f.index) {
            return Err(format!("film_index = {} is invalid: must be between 1 and 2", f.index));
        }
    }
    if layout.wipers.len() > MAX_WIPERS {
        return Err(format!("layout has {} wipers: at most {MAX_WIPERS}", layout.wipers.len()));
    }
    let g = &layout.grid;
    let h = layout.filter_half_width_m / PROFILE_STEP_M;
    let head = ResidueParams {
        n_along: g.n_along as u32,
        rows: g.rows as u32,
        wipers: layout.wipers.len() as u32,
        film: film.is_some() as u32,
        half_width_cells: h as f32,
        inv_h2: (1.0 / (h * h)) as f32,
        film_turns: film.map_or(0.0, |f| (f.index - 1.0) * f.thickness_m / wavelength_m) as f32,
        out_offset: 0,
    };
    let mut wipers = [ResidueWiper::default(); MAX_WIPERS];
    for (i, w) in layout.wipers.iter().enumerate() {
        if !w.misses && w.blade_cells != blades[i].blade_cells as usize {
            return Err(format!(
                "wiper {i}'s layout has a blade of {} cells, the synced state {}: the layout is of another system",
                w.blade_cells, blades[i].blade_cells
            ));
        }
        wipers[i] = residue_wiper(layout, w);
    }
    Ok(PatchUniform { head, wipers })
}

/// The pupil pass's uniform for an `n`×`n` patch read from sample
/// `source_offset`, seen along `view`, written at sample `slot·n²`.
pub(super) fn mask_params(
    n: usize,
    view: ObliqueView,
    source_offset: usize,
    slot: usize,
) -> Result<MaskParams, String> {
    let view = view.validate().map_err(|e| e.to_string())?;
    if slot * n * n > u32::MAX as usize || source_offset > u32::MAX as usize {
        return Err(format!("slot {slot} or source sample {source_offset} of {n}² masks overruns a 32-bit index"));
    }
    // Output offset (x, y) reads the source at (x·a + y·b, x·b + y·d)
    // from the centre: the plane of incidence's component stretched by
    // 1/cos θ (glass::oblique::foreshorten, multiplied out).
    let (sa, ca) = view.azimuth_rad.sin_cos();
    let stretch = 1.0 / view.incidence_rad.cos();
    let (a, b, d) = (stretch * ca * ca + sa * sa, (stretch - 1.0) * sa * ca, stretch * sa * sa + ca * ca);
    let max_index = (n / 2 + 1) as f64;
    let largest = a.abs().max(b.abs()).max(d.abs());
    let (a_hi, b_hi, d_hi) =
        (exact_part(a, largest, max_index), exact_part(b, largest, max_index), exact_part(d, largest, max_index));
    Ok(MaskParams {
        n: n as u32,
        offset: (slot * n * n) as u32,
        source_offset: source_offset as u32,
        a_hi: a_hi as f32,
        a_lo: (a - a_hi) as f32,
        b_hi: b_hi as f32,
        b_lo: (b - b_hi) as f32,
        d_hi: d_hi as f32,
        d_lo: (d - d_hi) as f32,
        ..MaskParams::default()
    })
}
