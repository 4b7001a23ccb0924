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
//! - per dispatch of patches, where each wiper's cells and terms lie (16
//!   bytes a wiper); per patch, its grid (32 bytes) and each wiper's part
//!   (96 bytes: 224 bytes for the product's two wipers); and for a PSF's
//!   mask (the patch times the pupil, foreshortened:
//!   [`GpuResidue::encode_pupil_mask`]) one [`MaskParams`] (48 bytes).
//!
//! A frame's patches of every PSF run in the same two passes
//! ([`GpuResidue::encode_patches`]) and its masks in one
//! ([`GpuResidue::encode_pupils`]): workgroup z names the patch, whose
//! grid and wipers are elements of one uniform block ([`UNIFORM_BATCH`]
//! patches a dispatch).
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
use super::params::{MaskParams, ResidueBlade, ResidueWiper};
use super::readback::read_back;
pub use super::residue_params::{BATCH_BYTES, BATCH_PATCHES_OFFSET, BATCH_WIPERS_OFFSET, MAX_WIPERS, UNIFORM_BATCH};
use super::residue_params::{PatchUniform, mask_params, residue_blades, residue_params};
use super::timestamps::{MaskPass, MaskTimes, Timestamps};
use super::work::GpuWork;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::blade::BladeProfile;
use windshield_optics::wiper::patch::Film;
use windshield_optics::wiper::patch_layout::{ChatterTerm, PatchLayout, TABLE_POINTS};

/// Samples one workgroup of the samples pass evaluates (`residue.wgsl`).
const SAMPLES_PER_GROUP: usize = 256;

/// The most workgroups along one dimension of a dispatch (wgpu's default
/// limit).
const MAX_GROUPS: usize = 65_535;

/// Bytes of one patch's accumulation tables: per wiper, 257 values over
/// the completed strokes and 257 with the stroke in progress.
const TABLE_BYTES: usize = MAX_WIPERS * 2 * TABLE_POINTS * 4;

/// One patch of [`GpuResidue::encode_patches`]: the system its layout was
/// made from, the layout, the film and wavelength of its phase, and its
/// first sample in the target.
#[derive(Debug, Clone, Copy)]
pub struct PatchJob<'a> {
    pub wipers: &'a WiperSystem,
    pub layout: &'a PatchLayout,
    pub film: Option<Film>,
    pub wavelength_m: f64,
    pub out_offset: usize,
}

/// One mask of [`GpuResidue::encode_pupils`]: the direction it is seen
/// from, its patch's first sample in the source, and its slot in the target.
#[derive(Debug, Clone, Copy)]
pub struct PupilJob {
    pub view: ObliqueView,
    pub source_offset: usize,
    pub slot: usize,
}

/// Residue patches on one device: the wiper state it holds and the buffers
/// of the largest batch so far.
pub struct GpuResidue {
    kernels: GpuKernels,
    /// The patches' uniform blocks ([`BATCH_BYTES`], [`UNIFORM_BATCH`]
    /// patches a block), as many as the largest batch so far needed.
    params: Vec<wgpu::Buffer>,
    /// The masks' uniforms, likewise.
    mask_params: Vec<wgpu::Buffer>,
    /// The cell means of every blade, one after another, the blades they
    /// were made from (kept, so that `shares_tables_with` can never compare
    /// against a freed table), and each blade's first cell and cells.
    blades: Option<(wgpu::Buffer, Vec<BladeProfile>, Vec<u32>, Vec<u32>)>,
    /// Every wiper's chatter terms, one after another, what they were, and
    /// the history revision they were made from.
    chatter: Option<(wgpu::Buffer, Vec<Vec<ChatterTerm>>, u64)>,
    /// The accumulation tables of one dispatch's patches ([`TABLE_BYTES`] a
    /// patch).
    tables: wgpu::Buffer,
    /// The own patch buffer (vec2<f32> a sample) with its capacity in
    /// samples.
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
            params: Vec::new(),
            mask_params: Vec::new(),
            tables: kernels.buffer(UNIFORM_BATCH * TABLE_BYTES, U::STORAGE, "windshield:residue:tables"),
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
        if !self.holds_blades_of(wipers) {
            let mut cells: Vec<f32> = Vec::new();
            let (mut offsets, mut counts) = (Vec::new(), Vec::new());
            for w in wipers.wipers() {
                offsets.push(cells.len() as u32);
                cells.extend(w.blade.cell_means().map(|c| c as f32));
                counts.push(cells.len() as u32 - offsets.last().copied().unwrap_or(0));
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
            self.blades = Some((buffer, wipers.wipers().iter().map(|w| w.blade.clone()).collect(), offsets, counts));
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

    /// Whether [`GpuResidue::sync`] with `wipers` would find the state it
    /// holds (the same blades, the same stroke history): patches of such
    /// systems run in the same passes.
    fn holds_state_of(&self, wipers: &WiperSystem) -> bool {
        self.holds_blades_of(wipers)
            && self.chatter.as_ref().is_some_and(|(_, _, kept)| *kept == wipers.history_revision())
    }

    /// Whether the uploaded cell means are `wipers`' blades' (their tables
    /// shared: the same blades, or a clone's).
    fn holds_blades_of(&self, wipers: &WiperSystem) -> bool {
        self.blades.as_ref().is_some_and(|(_, kept, _, _)| {
            kept.len() == wipers.wipers().len()
                && kept.iter().zip(wipers.wipers()).all(|(k, w)| k.shares_tables_with(&w.blade))
        })
    }

    /// Records `layout`'s transmittance (with `film`'s phase at
    /// `wavelength_m`, if any) into [`GpuResidue::output`], from the state
    /// of the last [`GpuResidue::sync`], which must be of the system
    /// `layout` was made from: a batch of one. Returns the work recorded
    /// (one small upload, two dispatches, no readback). The patch's
    /// parameters go through `stage`, so that several patches share one
    /// submission ([`ParamStage::submit`]); the output buffer is the last
    /// patch's, so a patch's readers must be recorded before the next patch.
    pub fn encode(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        layout: &PatchLayout,
        film: Option<Film>,
        wavelength_m: f64,
    ) -> Result<GpuWork, String> {
        let params = self.params_of(layout, film, wavelength_m, 0)?;
        let work = self.record_patches(stage, encoder, &[params], None)?;
        self.last_grid = Some((layout.grid.n_along, layout.grid.rows));
        Ok(work)
    }

    /// Records every job's patch into `target` (a buffer of STORAGE usage;
    /// None: this residue's own, grown to fit, which
    /// [`GpuResidue::encode_pupils`] reads with None as its source), each
    /// from sample `out_offset`. Each job's wiper state is synced through
    /// `queue` first; consecutive jobs of one state (one system, or clones
    /// of it with the same strokes: a frame's PSF jobs) run in the same two
    /// passes, workgroup z the patch, so that a frame's patches cost two
    /// dispatches, not two each. Returns the work recorded: the state's
    /// uploads, 64 bytes a dispatch and a patch's 32 bytes and 96 a wiper
    /// (224 for two wipers), two dispatches a state.
    pub fn encode_patches(
        &mut self,
        queue: &wgpu::Queue,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        jobs: &[PatchJob],
        target: Option<&wgpu::Buffer>,
    ) -> Result<GpuWork, String> {
        // Refused before anything is recorded, not after a run of them.
        if let Some(buffer) = target {
            for job in jobs {
                let end = job.out_offset + job.layout.grid.n_along * job.layout.grid.rows;
                if (end * 8) as u64 > buffer.size() {
                    return Err(format!(
                        "patch samples {}..{end} overrun a target of {} bytes",
                        job.out_offset,
                        buffer.size()
                    ));
                }
            }
        }
        let mut work = GpuWork::default();
        let mut pending: Vec<PatchUniform> = Vec::with_capacity(jobs.len());
        for job in jobs {
            if !self.holds_state_of(job.wipers) {
                // The patches so far read the state they were made from.
                if !pending.is_empty() {
                    work += self.record_patches(stage, encoder, &pending, target)?;
                    pending.clear();
                }
                work.upload_bytes += self.sync(queue, job.wipers)?;
            }
            pending.push(self.params_of(job.layout, job.film, job.wavelength_m, job.out_offset)?);
        }
        if !pending.is_empty() {
            work += self.record_patches(stage, encoder, &pending, target)?;
        }
        Ok(work)
    }

    /// Where each wiper's synced data lie, for the uniform of every batch
    /// of patches made against the synced state.
    fn synced_blades(&self) -> Result<[ResidueBlade; MAX_WIPERS], String> {
        let (Some((_, _, offsets, counts)), Some((_, terms, _))) = (&self.blades, &self.chatter) else {
            return Err("the residue patch needs a synced wiper state (GpuResidue::sync) first".into());
        };
        Ok(residue_blades(offsets, counts, terms))
    }

    /// `layout`'s part of the uniform against the synced state, its samples
    /// from `out_offset`.
    fn params_of(
        &self,
        layout: &PatchLayout,
        film: Option<Film>,
        wavelength_m: f64,
        out_offset: usize,
    ) -> Result<PatchUniform, String> {
        let Some((_, blades, _, _)) = &self.blades else {
            return Err("the residue patch needs a synced wiper state (GpuResidue::sync) first".into());
        };
        if layout.wipers.len() != blades.len() || layout.wipers.len() > MAX_WIPERS {
            return Err(format!(
                "layout has {} wipers, the synced state {} (at most {MAX_WIPERS})",
                layout.wipers.len(),
                blades.len()
            ));
        }
        let grid = &layout.grid;
        let samples = grid.n_along * grid.rows;
        let limit = self.kernels.device().limits().max_storage_buffer_binding_size as usize;
        if samples * 8 > limit || samples.div_ceil(SAMPLES_PER_GROUP) > MAX_GROUPS {
            return Err(format!(
                "grid of {} × {} samples exceeds the device's limits ({limit} bytes a binding)",
                grid.n_along, grid.rows
            ));
        }
        if out_offset > u32::MAX as usize - samples {
            return Err(format!("patch samples from {out_offset} overrun a 32-bit index"));
        }
        let mut params = residue_params(layout, film, wavelength_m, &self.synced_blades()?)?;
        params.head.out_offset = out_offset as u32;
        Ok(params)
    }

    /// Records the tables and samples passes of `patches` (uniforms made
    /// against the synced state) into `target`, or this residue's own
    /// buffer grown to fit.
    fn record_patches(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        patches: &[PatchUniform],
        target: Option<&wgpu::Buffer>,
    ) -> Result<GpuWork, String> {
        use wgpu::BufferUsages as U;
        let end = patches.iter().map(|p| p.head.out_offset as usize + (p.head.n_along * p.head.rows) as usize);
        let end = end.max().unwrap_or(0);
        // A target's own size was checked by encode_patches, before anything
        // was recorded.
        let limit = self.kernels.device().limits().max_storage_buffer_binding_size as u64;
        if (end * 8) as u64 > limit {
            return Err(format!("patch samples 0..{end} exceed the device's storage binding limit {limit}"));
        }
        if target.is_none() && self.out.as_ref().is_none_or(|(_, cap)| *cap < end) {
            let b = self.kernels.buffer(end * 8, U::STORAGE | U::COPY_SRC, "windshield:residue:patch");
            self.out = Some((b, end));
            self.binds.clear();
        }
        let chunks = patches.len().div_ceil(UNIFORM_BATCH);
        grow_uniforms(&self.kernels, &mut self.params, chunks, BATCH_BYTES, "windshield:residue:params");
        let blades = self.synced_blades()?;
        let (Some((blade_buffer, _, _, _)), Some((chatter_buffer, _, _))) = (&self.blades, &self.chatter) else {
            return Err("the residue patch needs a synced wiper state (GpuResidue::sync) first".into());
        };
        let out = match target {
            Some(buffer) => buffer,
            None => &self.out.as_ref().expect("made above").0,
        };
        let mut work = GpuWork::default();
        for (chunk, params) in patches.chunks(UNIFORM_BATCH).zip(&self.params) {
            // Every patch of a batch has the state's wipers (params_of), so
            // patch p's parts are entries p·wipers … of the wiper array.
            let wipers = chunk[0].head.wipers as usize;
            if chunk.iter().any(|p| p.head.wipers as usize != wipers) {
                return Err("a batch of residue patches of different wiper counts".into());
            }
            let mut head: Vec<u8> = bytemuck::cast_slice(&blades).to_vec();
            head.extend(chunk.iter().flat_map(|p| bytemuck::bytes_of(&p.head).iter().copied()));
            let parts: Vec<ResidueWiper> = chunk.iter().flat_map(|p| p.wipers[..wipers].iter().copied()).collect();
            work.upload_bytes += stage.write(encoder, params, 0, &head)?;
            work.upload_bytes +=
                stage.write(encoder, params, BATCH_WIPERS_OFFSET as u64, bytemuck::cast_slice(&parts))?;
            let k = &self.kernels;
            let (tables, samples_pass) = (k.compute(Kernel::ResidueTables), k.compute(Kernel::ResidueSamples));
            let g_tables = self.binds.get(
                k,
                Kernel::ResidueTables,
                "windshield:residue:tables",
                &[(0, params), (2, chatter_buffer), (3, &self.tables)],
            );
            let g_samples = self.binds.get(
                k,
                Kernel::ResidueSamples,
                "windshield:residue:samples",
                &[(0, params), (1, blade_buffer), (3, &self.tables), (4, out)],
            );
            let count = chunk.len() as u32;
            let table_groups = [TABLE_POINTS.div_ceil(64) as u32, wipers as u32, count];
            self.pass(encoder, MaskPass::Tables, tables, &g_tables, table_groups);
            let most = chunk.iter().map(|p| (p.head.n_along * p.head.rows) as usize).max().unwrap_or(0);
            let groups = most.div_ceil(SAMPLES_PER_GROUP) as u32;
            self.pass(encoder, MaskPass::Samples, samples_pass, &g_samples, [groups, 1, count]);
            work.dispatches += 2;
        }
        Ok(work)
    }

    /// Records one compute pass of `pipeline` over `groups` workgroups,
    /// timed as `timed` where timing is on.
    fn pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timed: MaskPass,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        groups: [u32; 3],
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
        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
    }

    /// Records the pass that makes the last patch (an `n`×`n` micro patch)
    /// a PSF's mask: times the inscribed disc, 2×2 supersampled, and seen
    /// along `view` (the optics crate's `masks::disc(n, n, 2)`, then
    /// `glass::oblique::foreshorten`), written at sample `slot·n²` of
    /// `target` (a [`super::GpuPsf::mask_buffer`]), its parameters through
    /// `stage` as [`GpuResidue::encode`]'s: [`GpuResidue::encode_pupils`]
    /// of one job, reading the last patch [`GpuResidue::encode`] wrote.
    pub fn encode_pupil_mask(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        n: usize,
        view: ObliqueView,
        target: &wgpu::Buffer,
        slot: usize,
    ) -> Result<GpuWork, String> {
        let Some(last) = self.last_grid else {
            return Err("no patch has been encoded yet (GpuResidue::encode)".into());
        };
        if last != (n, n) {
            return Err(format!(
                "n = {n} is invalid: must be 2 to 2048 and the side of the last patch ({} × {})",
                last.0, last.1
            ));
        }
        self.encode_pupils(stage, encoder, n, None, &[PupilJob { view, source_offset: 0, slot }], target)
    }

    /// Records the pass that makes each job's `n`×`n` patch, read from
    /// sample `source_offset` of `source` (None: this residue's own buffer,
    /// as [`GpuResidue::encode_patches`] with no target wrote it), a PSF's
    /// mask: times the inscribed disc, 2×2 supersampled, and seen along the
    /// job's view (the optics crate's `masks::disc(n, n, 2)`, then
    /// `glass::oblique::foreshorten`), written at sample `slot·n²` of
    /// `target` (a [`super::GpuPsf::mask_buffer`]). One dispatch for all
    /// of them (workgroup z the job), 48 bytes of parameters a job.
    pub fn encode_pupils(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        n: usize,
        source: Option<&wgpu::Buffer>,
        jobs: &[PupilJob],
        target: &wgpu::Buffer,
    ) -> Result<GpuWork, String> {
        if !(2..=2048).contains(&n) {
            return Err(format!("n = {n} is invalid: must be 2 to 2048"));
        }
        let source = match source {
            Some(b) => b,
            None => match &self.out {
                Some((b, _)) => b,
                None => return Err("no patch has been encoded yet (GpuResidue::encode_patches)".into()),
            },
        };
        let mut params = Vec::with_capacity(jobs.len());
        for job in jobs {
            let end = ((job.slot + 1) * n * n * 8) as u64;
            if end > target.size() {
                return Err(format!(
                    "slot {} of {n}² masks ends at byte {end}, past the target's {}",
                    job.slot,
                    target.size()
                ));
            }
            let read_end = ((job.source_offset + n * n) * 8) as u64;
            if read_end > source.size() {
                return Err(format!(
                    "the patch at sample {} of {n}² samples ends at byte {read_end}, past the source's {}",
                    job.source_offset,
                    source.size()
                ));
            }
            params.push(mask_params(n, job.view, job.source_offset, job.slot)?);
        }
        let chunks = params.len().div_ceil(UNIFORM_BATCH);
        let bytes = UNIFORM_BATCH * std::mem::size_of::<MaskParams>();
        grow_uniforms(&self.kernels, &mut self.mask_params, chunks, bytes, "windshield:residue:mask_params");
        let mut work = GpuWork::default();
        for (chunk, uniforms) in params.chunks(UNIFORM_BATCH).zip(&self.mask_params) {
            stage.write(encoder, uniforms, 0, bytemuck::cast_slice(chunk))?;
            let k = &self.kernels;
            let pipeline = k.compute(Kernel::PupilForeshorten);
            let group = self.binds.get(
                k,
                Kernel::PupilForeshorten,
                "windshield:residue:pupil",
                &[(4, source), (5, target), (6, uniforms)],
            );
            let groups = n.div_ceil(16) as u32;
            self.pass(encoder, MaskPass::Pupil, pipeline, &group, [groups, groups, chunk.len() as u32]);
            work.upload_bytes += std::mem::size_of_val(chunk) as u64;
            work.dispatches += 1;
        }
        Ok(work)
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

/// Grows `buffers` to `count` uniform buffers of `bytes` each (one a
/// dispatch of a batch), kept for the next batch.
fn grow_uniforms(kernels: &GpuKernels, buffers: &mut Vec<wgpu::Buffer>, count: usize, bytes: usize, label: &str) {
    use wgpu::BufferUsages as U;
    while buffers.len() < count {
        buffers.push(kernels.buffer(bytes, U::UNIFORM | U::COPY_DST, label));
    }
}
