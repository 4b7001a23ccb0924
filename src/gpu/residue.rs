//! The residue patch on the GPU (`residue.wgsl`): the transmittance of a
//! square of glass evaluated from the wiper state, as the optics crate's
//! `WiperSystem::micro_patch` computes it on the CPU, so that a PSF's mask
//! never has to cross the bus.
//!
//! What crosses it, and when:
//! - each blade's 1 µm cell means (2.4 MB for a 0.6 m blade), once per
//!   blade: [`GpuResidue::sync`] compares the shared tables, so a clone of
//!   the system (a PSF job's snapshot) uploads nothing;
//! - each wiper's chatter terms (16 bytes a completed stroke, about 70 of
//!   them), when a stroke ends;
//! - per patch, one [`ResidueParams`] (608 bytes), and for a PSF's mask
//!   (the patch times the pupil, foreshortened: [`GpuResidue::encode_pupil_mask`])
//!   one [`MaskParams`] (48 bytes).
//!
//! f32 holds 24 bits, and a sample's radius (about 0.5 m, the profile read
//! at a fraction of its 1 µm cells) needs about 40. So nothing here is sent
//! as a large number: the centre's cell coordinate goes as an integer and a
//! fraction; a sample's offset along the centre's direction is its index
//! times a step split into a part whose products with every index are exact
//! in f32 and a remainder below 2⁻²² of it; the bow of the arc, the angle
//! and the table coordinates are small numbers computed relative to the
//! centre. The profile's tent filter sums cell means outwards from the
//! sample's own cell, so its terms stay near H²/2, not near the 10⁵-cell
//! running integrals the CPU's f64 tables hold.

use super::bind_cache::BindCache;
use super::kernels::{GpuKernels, Kernel};
use super::param_stage::ParamStage;
use super::params::{MaskParams, ResidueParams, ResidueWiper};
use super::readback::read_back;
use super::timestamps::{MaskPass, MaskTimes, Timestamps};
use super::work::GpuWork;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::blade::{BladeProfile, PROFILE_STEP_M};
use windshield_optics::wiper::patch::Film;
use windshield_optics::wiper::patch_layout::{ChatterTerm, PatchLayout, PatchWiper, TABLE_POINTS};

/// Most wipers a patch has (the optics crate's limit).
pub const MAX_WIPERS: usize = 4;

/// Residue patches on one device: the wiper state it holds and the buffers
/// of the last patch's size.
pub struct GpuResidue {
    kernels: GpuKernels,
    params: wgpu::Buffer,
    mask_params: wgpu::Buffer,
    /// The cell means of every blade, one after another, and the blades
    /// they were made from (kept, so that `shares_tables_with` can never
    /// compare against a freed table).
    blades: Option<(wgpu::Buffer, Vec<BladeProfile>, Vec<u32>)>,
    /// Every wiper's chatter terms, one after another, what they were, and
    /// the history revision they were made from.
    chatter: Option<(wgpu::Buffer, Vec<Vec<ChatterTerm>>, u64)>,
    tables: wgpu::Buffer,
    /// The last patch's samples (vec2<f32> each) with the buffer's
    /// capacity in samples, and a readback copy.
    out: Option<(wgpu::Buffer, usize)>,
    /// The last patch's samples per row and rows.
    last_grid: Option<(usize, usize)>,
    readback: Option<(wgpu::Buffer, usize)>,
    /// Each pass's timestamps, where asked for and the device has them.
    timer: Option<Timestamps>,
    /// The passes' bind groups (see [`BindCache`]), forgotten when a buffer
    /// they bind is replaced.
    binds: BindCache,
}

impl GpuResidue {
    /// Residue patches on `kernels`' device; nothing is uploaded until the
    /// first [`GpuResidue::sync`].
    pub fn new(kernels: &GpuKernels) -> Self {
        use wgpu::BufferUsages as U;
        Self {
            params: kernels.buffer(
                std::mem::size_of::<ResidueParams>(),
                U::UNIFORM | U::COPY_DST,
                "windshield:residue:params",
            ),
            mask_params: kernels.buffer(
                std::mem::size_of::<MaskParams>(),
                U::UNIFORM | U::COPY_DST,
                "windshield:residue:mask_params",
            ),
            tables: kernels.buffer(MAX_WIPERS * 2 * TABLE_POINTS * 4, U::STORAGE, "windshield:residue:tables"),
            kernels: kernels.clone(),
            blades: None,
            chatter: None,
            out: None,
            last_grid: None,
            readback: None,
            timer: None,
            binds: BindCache::default(),
        }
    }

    /// Times the passes with GPU timestamps from now on, where the device
    /// was created with `Features::TIMESTAMP_QUERY`; returns whether it was.
    /// Reading them is a readback of its own ([`GpuResidue::read_times_blocking`]),
    /// so the plugin, which counts readbacks, leaves this off.
    pub fn enable_timestamps(&mut self, queue: &wgpu::Queue) -> bool {
        let pairs = MaskPass::ALL.len() as u32;
        self.timer = Timestamps::new(self.kernels.device(), queue, pairs, "windshield:residue:timestamps");
        self.timer.is_some()
    }

    /// Records the resolve of the timestamps written so far into `encoder`
    /// (a no-op when timing is off).
    pub fn resolve_timestamps(&self, encoder: &mut wgpu::CommandEncoder) {
        if let Some(t) = &self.timer {
            t.resolve(encoder);
        }
    }

    /// Each pass's GPU time, once the submission holding
    /// [`GpuResidue::resolve_timestamps`] is done (blocks); None when timing is off.
    pub fn read_times_blocking(&self) -> Result<Option<MaskTimes>, String> {
        match &self.timer {
            Some(t) => Ok(Some(MaskTimes::from_spans(&t.pair_spans_blocking(self.kernels.device())?))),
            None => Ok(None),
        }
    }

    /// Uploads what changed in `wipers` since the last call: the blades'
    /// cell means for a new blade, the chatter terms when a stroke has
    /// ended. Returns the bytes written (0 for an unchanged state).
    pub fn sync(&mut self, queue: &wgpu::Queue, wipers: &WiperSystem) -> Result<u64, String> {
        use wgpu::BufferUsages as U;
        let mut bytes = 0u64;
        let same_blades = self.blades.as_ref().is_some_and(|(_, kept, _)| {
            kept.len() == wipers.wipers().len()
                && kept.iter().zip(wipers.wipers()).all(|(k, w)| k.shares_tables_with(&w.blade))
        });
        if !same_blades {
            let mut cells: Vec<f32> = Vec::new();
            let mut offsets = Vec::new();
            for w in wipers.wipers() {
                offsets.push(cells.len() as u32);
                cells.extend(w.blade.cell_means().map(|c| c as f32));
            }
            let size = std::mem::size_of_val(cells.as_slice());
            let limit = self.kernels.device().limits().max_storage_buffer_binding_size as usize;
            if size > limit {
                return Err(format!(
                    "blade profiles of {size} bytes exceed the device's storage binding limit {limit}"
                ));
            }
            let buffer = self.kernels.buffer(size, U::STORAGE | U::COPY_DST, "windshield:residue:blade_cells");
            self.binds.clear();
            queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&cells));
            bytes += size as u64;
            self.blades = Some((buffer, wipers.wipers().iter().map(|w| w.blade.clone()).collect(), offsets));
        }
        // The same history as last time (a clone of the same system, no
        // stroke since): the same terms, not rebuilt.
        let revision = wipers.history_revision();
        if let Some((_, _, kept)) = &self.chatter
            && *kept == revision
        {
            return Ok(bytes);
        }
        let terms: Vec<Vec<ChatterTerm>> = (0..wipers.wipers().len()).map(|w| wipers.chatter_terms(w)).collect();
        if let Some((_, old, kept)) = &mut self.chatter
            && *old == terms
        {
            *kept = revision;
        } else {
            let words: Vec<[u32; 4]> = terms
                .iter()
                .flatten()
                .map(|t| [t.seed as u32, (t.seed >> 32) as u32, (t.weight as f32).to_bits(), 0])
                .collect();
            // A new buffer, never the old one rewritten: patches already
            // recorded into an encoder not yet submitted read the old terms
            // (a write to the queue lands before the whole submission). A
            // binding is never empty: a system that has not wiped yet has no
            // terms, and one unused word stands in.
            let size = (words.len().max(1) * 16) as u64;
            self.binds.clear();
            let buffer = self.kernels.buffer(size as usize, U::STORAGE | U::COPY_DST, "windshield:residue:chatter");
            if !words.is_empty() {
                queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&words));
                bytes += (words.len() * 16) as u64;
            }
            self.chatter = Some((buffer, terms, revision));
        }
        Ok(bytes)
    }

    /// The buffer the last [`GpuResidue::encode`] writes: `n_along × rows`
    /// complex samples (vec2<f32>, real then imaginary), row-major.
    pub fn output(&self) -> Option<&wgpu::Buffer> {
        self.out.as_ref().map(|(b, _)| b)
    }

    /// Records the two passes that compute `layout`'s transmittance (with
    /// `film`'s phase at `wavelength_m`, if any) into [`GpuResidue::output`],
    /// from the state of the last [`GpuResidue::sync`], which must be of the
    /// system `layout` was made from. Returns the work recorded (one small
    /// upload, two dispatches, no readback). The patch's parameters go
    /// through `stage`, so that several patches share one submission
    /// ([`ParamStage::submit`]); the output buffer is the last patch's, so
    /// a patch's readers must be recorded before the next patch.
    pub fn encode(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        layout: &PatchLayout,
        film: Option<Film>,
        wavelength_m: f64,
    ) -> Result<GpuWork, String> {
        self.encode_into(stage, encoder, layout, film, wavelength_m, None)
    }

    /// As [`GpuResidue::encode`], the samples written from sample `offset`
    /// of `target` (a batch's buffer of patches, STORAGE) where one is
    /// given; [`GpuResidue::output`] and the pupil pass then keep the last
    /// patch encoded without a target.
    pub fn encode_into(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        layout: &PatchLayout,
        film: Option<Film>,
        wavelength_m: f64,
        target: Option<(&wgpu::Buffer, usize)>,
    ) -> Result<GpuWork, String> {
        let (Some((blade_buffer, blades, offsets)), Some((chatter_buffer, terms, _))) = (&self.blades, &self.chatter)
        else {
            return Err("the residue patch needs a synced wiper state (GpuResidue::sync) first".into());
        };
        if layout.wipers.len() != blades.len() || layout.wipers.len() > MAX_WIPERS {
            return Err(format!(
                "layout has {} wipers, the synced state {} (at most {MAX_WIPERS})",
                layout.wipers.len(),
                blades.len()
            ));
        }
        let mut params = residue_params(layout, film, wavelength_m, offsets, terms)?;
        let grid = &layout.grid;
        let samples = grid.n_along * grid.rows;
        if let Some((buffer, offset)) = target {
            let end = ((offset + samples) * 8) as u64;
            if end > buffer.size() || offset > u32::MAX as usize {
                return Err(format!(
                    "patch samples {offset}..{} overrun a target of {} bytes",
                    offset + samples,
                    buffer.size()
                ));
            }
            params.out_offset = offset as u32;
        }
        let limit = self.kernels.device().limits().max_storage_buffer_binding_size as usize;
        if samples * 8 > limit || grid.n_along.div_ceil(16) > 65_535 || grid.rows.div_ceil(16) > 65_535 {
            return Err(format!(
                "grid of {} × {} samples exceeds the device's limits ({limit} bytes a binding)",
                grid.n_along, grid.rows
            ));
        }
        use wgpu::BufferUsages as U;
        if target.is_none() && self.out.as_ref().is_none_or(|(_, cap)| *cap < samples) {
            let b = self.kernels.buffer(samples * 8, U::STORAGE | U::COPY_SRC, "windshield:residue:patch");
            self.out = Some((b, samples));
            self.binds.clear();
        }
        let out = match target {
            Some((buffer, _)) => buffer,
            None => &self.out.as_ref().expect("made above").0,
        };
        stage.write(encoder, &self.params, 0, bytemuck::bytes_of(&params))?;
        let k = &self.kernels;
        let (tables, samples_pass) = (k.compute(Kernel::ResidueTables), k.compute(Kernel::ResidueSamples));
        let g_tables = self.binds.get(
            k,
            Kernel::ResidueTables,
            "windshield:residue:tables",
            &[(0, &self.params), (2, chatter_buffer), (3, &self.tables)],
        );
        let g_samples = self.binds.get(
            k,
            Kernel::ResidueSamples,
            "windshield:residue:samples",
            &[(0, &self.params), (1, blade_buffer), (3, &self.tables), (4, out)],
        );
        let wipers = layout.wipers.len() as u32;
        self.pass(encoder, MaskPass::Tables, tables, &g_tables, [TABLE_POINTS.div_ceil(64) as u32, wipers]);
        let groups = [grid.n_along.div_ceil(16) as u32, grid.rows.div_ceil(16) as u32];
        self.pass(encoder, MaskPass::Samples, samples_pass, &g_samples, groups);
        if target.is_none() {
            self.last_grid = Some((grid.n_along, grid.rows));
        }
        Ok(GpuWork { readbacks: 0, upload_bytes: std::mem::size_of::<ResidueParams>() as u64, dispatches: 2 })
    }

    /// Records one compute pass of `pipeline` over `groups` workgroups,
    /// timed as `timed` where timing is on.
    fn pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timed: MaskPass,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        groups: [u32; 2],
    ) {
        let label = match timed {
            MaskPass::Tables => "windshield:residue:tables_pass",
            MaskPass::Samples => "windshield:residue:samples_pass",
            MaskPass::Pupil => "windshield:residue:pupil_pass",
        };
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: self.timer.as_ref().map(|t| t.compute_writes(timed.pair())),
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], 1);
    }

    /// Records the pass that makes the last patch (an `n`×`n` micro patch)
    /// a PSF's mask: times the inscribed disc, 2×2 supersampled, and seen
    /// along `view` (the optics crate's `masks::disc(n, n, 2)`, then
    /// `glass::oblique::foreshorten`), written at sample `slot·n²` of
    /// `target` (a [`super::GpuPsf::mask_buffer`]), its parameters through
    /// `stage` as [`GpuResidue::encode`]'s.
    pub fn encode_pupil_mask(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        n: usize,
        view: ObliqueView,
        target: &wgpu::Buffer,
        slot: usize,
    ) -> Result<GpuWork, String> {
        let view = view.validate().map_err(|e| e.to_string())?;
        let (Some((out, _)), Some(last)) = (&self.out, self.last_grid) else {
            return Err("no patch has been encoded yet (GpuResidue::encode)".into());
        };
        if last != (n, n) || !(2..=2048).contains(&n) {
            return Err(format!(
                "n = {n} is invalid: must be 2 to 2048 and the side of the last patch ({} × {})",
                last.0, last.1
            ));
        }
        let end = ((slot + 1) * n * n * 8) as u64;
        if end > target.size() {
            return Err(format!("slot {slot} of {n}² masks ends at byte {end}, past the target's {}", target.size()));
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
        let params = MaskParams {
            n: n as u32,
            offset: (slot * n * n) as u32,
            a_hi: a_hi as f32,
            a_lo: (a - a_hi) as f32,
            b_hi: b_hi as f32,
            b_lo: (b - b_hi) as f32,
            d_hi: d_hi as f32,
            d_lo: (d - d_hi) as f32,
            ..MaskParams::default()
        };
        stage.write(encoder, &self.mask_params, 0, bytemuck::bytes_of(&params))?;
        let k = &self.kernels;
        let pipeline = k.compute(Kernel::PupilForeshorten);
        let group = self.binds.get(
            k,
            Kernel::PupilForeshorten,
            "windshield:residue:pupil",
            &[(4, out), (5, target), (6, &self.mask_params)],
        );
        let groups = n.div_ceil(16) as u32;
        self.pass(encoder, MaskPass::Pupil, pipeline, &group, [groups, groups]);
        Ok(GpuWork { readbacks: 0, upload_bytes: std::mem::size_of::<MaskParams>() as u64, dispatches: 1 })
    }

    /// [`GpuResidue::sync`], [`GpuResidue::encode`] and a blocking readback
    /// of the samples: for tests and benchmarks, never a frame's thread.
    pub fn patch_blocking(
        &mut self,
        queue: &wgpu::Queue,
        wipers: &WiperSystem,
        layout: &PatchLayout,
        film: Option<Film>,
        wavelength_m: f64,
    ) -> Result<Vec<[f32; 2]>, String> {
        self.sync(queue, wipers)?;
        let device = self.kernels.device().clone();
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:residue") });
        let mut stage = ParamStage::new(&self.kernels);
        self.encode(&mut stage, &mut encoder, layout, film, wavelength_m)?;
        let samples = layout.grid.n_along * layout.grid.rows;
        if self.readback.as_ref().is_none_or(|(_, cap)| *cap != samples) {
            let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
            self.readback = Some((self.kernels.buffer(samples * 8, usage, "windshield:residue:readback"), samples));
        }
        let readback = &self.readback.as_ref().expect("made above").0;
        let out = self.output().expect("encoded above");
        encoder.copy_buffer_to_buffer(out, 0, readback, 0, (samples * 8) as u64);
        stage.submit(queue, [encoder.finish()]);
        let raw = read_back(&device, readback)?;
        Ok(bytemuck::pod_collect_to_vec(&raw))
    }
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

/// One wiper's uniform from its layout (see the module docs).
fn residue_wiper(layout: &PatchLayout, w: &PatchWiper, blade_offset: u32, chatter: (u32, u32)) -> ResidueWiper {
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
    let points = TABLE_POINTS;
    let inside = |k: usize| (0.0..=1.0).contains(&(w.table_lo + w.table_step * k as f64));
    let first = (0..points).find(|&k| inside(k));
    let last = (0..points).rev().find(|&k| inside(k));
    let (table_first, table_last) = match (first, last) {
        (Some(f), Some(l)) => (f as u32, l as u32),
        _ => (1, 0),
    };
    let chatter_lo = w.table_lo * w.chatter_cells_per_fraction;
    let s_c = w.center_fraction;
    let current = w.current;
    let current_seed = current.map_or(0, |c| c.seed);
    ResidueWiper {
        swept: 1,
        blade_offset,
        blade_cells: w.blade_cells as u32,
        chatter_offset: chatter.0,
        chatter_count: chatter.1,
        center_cell: center_cell as i32,
        table_first,
        table_last,
        chatter_cell_lo: chatter_lo.floor() as i32,
        has_current: current.is_some() as u32,
        current_outward: current.is_some_and(|c| c.outward) as u32,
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

/// The patch's uniform, with the film checked as the CPU checks it.
fn residue_params(
    layout: &PatchLayout,
    film: Option<Film>,
    wavelength_m: f64,
    blade_offsets: &[u32],
    terms: &[Vec<ChatterTerm>],
) -> Result<ResidueParams, String> {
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
    let g = &layout.grid;
    let h = layout.filter_half_width_m / PROFILE_STEP_M;
    let mut params = ResidueParams {
        n_along: g.n_along as u32,
        rows: g.rows as u32,
        wipers: layout.wipers.len() as u32,
        film: film.is_some() as u32,
        half_width_cells: h as f32,
        inv_h2: (1.0 / (h * h)) as f32,
        film_turns: film.map_or(0.0, |f| (f.index - 1.0) * f.thickness_m / wavelength_m) as f32,
        ..ResidueParams::default()
    };
    let mut chatter_offset = 0u32;
    for (i, w) in layout.wipers.iter().enumerate() {
        let count = terms[i].len() as u32;
        params.wiper[i] = residue_wiper(layout, w, blade_offsets[i], (chatter_offset, count));
        chatter_offset += count;
    }
    Ok(params)
}
