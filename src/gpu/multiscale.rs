//! [`GpuMultiScale`]: the multi-scale far-field PSF
//! (`windshield_optics::multiscale`) on the GPU, from the wiper state to
//! the glare seen through the raked glass, with nothing read back: the
//! residue patches come from [`GpuResidue`], level 0's transform from
//! and the sub-patches' from [`GpuFft2`](super::GpuFft2), the streak rows'
//! from [`GpuLineFft`](super::GpuLineFft), and `multiscale.wgsl` and
//! `multiscale_sub.wgsl` do the rest (their headers list the passes).
//!
//! What it computes is the CPU's definition: level 0 and, on streaked
//! glass, the streak rows, on unstreaked glass the averaged sub-patches
//! (`multiscale_sub.wgsl`; where every one is clear glass their
//! mean-removed light is zero, and level 0 draws alone), the mean field
//! removed or the clean pupil's Airy tail kept, the tent undone, the
//! levels' weights, nothing beyond the reach;
//! from the pupil's footprint (`observer_distance_m` = 0) one row group
//! over every angle beyond level 0, for the focused observer one group a
//! band of angles, each with its own row length, its sets taken from the
//! glass its band's light leaves on each side of the source and their own
//! mean removed; in colour the base wavelength's grid rescaled per
//! wavelength into X, Y, Z (the optics crate's `spectral::rescale`); then
//! the foreshortening, the eye's own glare where asked for, and in colour
//! linear Rec.709. What it refuses, by name, so that the caller keeps the
//! CPU's PSF: a row count with a prime factor above 5, a focused observer
//! in more bands than [`MAX_ROW_GROUPS`], and sub-patches in more levels
//! than `MAX_SUB_LEVELS` (12).
//!
//! The CPU does the bookkeeping ([`super::multiscale_item`]): the streak
//! directions, the grids and their layouts, the rows' chords, and the
//! uniforms. A frame's PSFs of one shape run in one batch's passes, each
//! reading its own uniform, its residue patches and pupil pass included
//! ([`GpuResidue::encode_patches`], [`GpuResidue::encode_pupils`]): what a
//! PSF records alone is its uniforms' copies.

use super::bind_cache::BindCache;
use super::kernels::{GpuKernels, Kernel, record_in};
pub use super::multiscale_item::{MAX_ROW_GROUPS, MAX_WAVELENGTHS, MsItem, Seen, gpu_directions};
use super::multiscale_item::{Prepared, Shape, prepare};
use super::multiscale_plan::{Plan, STATS, make_plan};
use super::multiscale_sub::{SubTargets, record_sub, write_sub_params};
use super::param_stage::ParamStage;
use super::params::MsParams;
use super::pending_edge::EdgeCopies;
use super::readback::{f32s, read_back};
use super::residue::{GpuResidue, PatchJob, PupilJob};
use super::work::GpuWork;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::MultiScale;
use windshield_optics::wiper::WiperSystem;

/// Most PSFs one batch's passes run.
pub const MAX_MS_BATCH: usize = 16;

/// Bytes a plan's per-PSF buffers may take over its whole batch: where PSFs
/// are large a batch holds fewer (a 1024² level 0 with 2 × 64 rows of 4608
/// samples is about 19 MB a PSF).
const PLAN_BYTES: usize = 96 << 20;

/// Shapes whose buffers are kept (sources widened to twice the reach
/// alternate with the others).
const PLANS: usize = 2;

/// One PSF's scalars, read back by [`GpuMultiScale::read_blocking`].
#[derive(Debug, Clone, PartialEq)]
pub struct GpuGlare {
    /// Samples per side.
    pub n: usize,
    /// The glare on the glass's angular grid, sr⁻¹, core excluded (the
    /// optics crate's `GlareGrid::psf_sr`).
    pub glass_sr: Vec<f32>,
    /// The glare seen along the ray (foreshortened), sr⁻¹ per sample of
    /// the view's pitch (in colour its Y).
    pub view_sr: Vec<f32>,
    /// In colour, the glare seen along the ray in linear Rec.709, three
    /// values a sample (empty when monochrome).
    pub rgb_view_sr: Vec<f32>,
    /// The light the pupil's patch passes, the core's share, the glare's.
    pub transmitted_fraction: f32,
    pub core_fraction: f32,
    pub glare_fraction: f32,
    /// The brightest glare in the outer tenth of the reach over the brightest.
    pub edge_over_peak: f32,
}

/// One PSF of a recorded chunk.
#[derive(Debug, Clone, Copy)]
pub struct MsRecorded {
    /// Its index among the batch's items.
    pub item: usize,
    /// Its place in the chunk: its glare along the ray starts at sample
    /// `slot·out_n²` of [`MsChunk::view`] (in colour, value
    /// `3·slot·out_n²` of [`MsChunk::rgb_view`]).
    pub slot: usize,
    /// Whether it is in colour (its bake takes the linear RGB).
    pub colour: bool,
}

/// PSFs of one shape recorded by the same passes, handed to
/// [`GpuMultiScale::encode_batch`]'s caller before the next chunk's passes
/// reuse the buffers: whatever reads them (the bake, an edge copy) is
/// recorded then.
pub struct MsChunk<'a> {
    /// Samples per side of the drawn grid.
    pub out_n: usize,
    /// Every PSF's glare seen along the ray ([`GpuGlare::view_sr`]), f32.
    pub view: &'a wgpu::Buffer,
    /// In colour, every PSF's linear Rec.709 ([`GpuGlare::rgb_view_sr`]).
    pub rgb_view: &'a wgpu::Buffer,
    stats: &'a wgpu::Buffer,
    /// The chunk's PSFs, in their items' order.
    pub psfs: Vec<MsRecorded>,
}

impl MsChunk<'_> {
    /// First sample of `psf`'s glare along the ray in [`MsChunk::view`].
    pub fn view_offset(&self, psf: &MsRecorded) -> u32 {
        (psf.slot * self.out_n * self.out_n) as u32
    }

    /// Records into `encoder` the copy of `psf`'s
    /// [`PendingEdge`](super::PendingEdge) values among `copies`, and
    /// returns its index there (None where `copies` is full); start their
    /// readback once `encoder` is submitted ([`EdgeCopies::start`]).
    pub fn edge_copy(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        psf: &MsRecorded,
        copies: &mut EdgeCopies,
    ) -> Option<usize> {
        // Slots 6 … 9: the edge over the peak, then the view's brightest.
        copies.record(encoder, self.stats, ((psf.slot * STATS + 6) * 4) as u64)
    }
}

/// The multi-scale PSF's pipelines and buffers on one device.
pub struct GpuMultiScale {
    kernels: GpuKernels,
    /// The plans of the [`PLANS`] shapes used last, the last used at the end.
    plans: Vec<Plan>,
    /// The last PSF recorded: its shape, slot and whether in colour.
    last: Option<(Shape, usize, bool)>,
    /// The passes' bind groups, made once for the plans kept (see
    /// [`BindCache`]); forgotten when a plan is dropped.
    binds: BindCache,
}

impl GpuMultiScale {
    /// The PSF's kernels on `kernels`' device; buffers are made for the
    /// first batch's sizes and kept while they hold.
    pub fn new(kernels: &GpuKernels) -> Self {
        Self { kernels: kernels.clone(), plans: Vec::new(), last: None, binds: BindCache::default() }
    }

    fn last_plan(&self) -> Option<(&Plan, usize, bool)> {
        let (shape, slot, colour) = self.last?;
        self.plans.iter().find(|p| p.shape == shape).map(|p| (p, slot, colour))
    }

    /// The buffer holding the last PSF's glare seen along the ray
    /// ([`GpuGlare::view_sr`]), `out_n`² f32 row-major from sample
    /// 0 (a PSF recorded alone; in a batch see [`MsChunk`]).
    pub fn view_buffer(&self) -> Option<&wgpu::Buffer> {
        self.last_plan().map(|(p, _, _)| &p.view)
    }

    /// In colour, the buffer holding the last PSF's glare seen along the
    /// ray in linear Rec.709 ([`GpuGlare::rgb_view_sr`]), 3·`out_n`² f32.
    pub fn rgb_view_buffer(&self) -> Option<&wgpu::Buffer> {
        self.last_plan().filter(|(_, _, colour)| *colour).map(|(p, _, _)| &p.rgb_view)
    }

    /// The buffer of the PSFs' scalars, 16 f32 a PSF (4 the glare's share,
    /// 5 the core's, 6 the edge over the peak, 7 the light passed, 9 the
    /// brightest sample seen along the ray, sr⁻¹).
    pub fn stats_buffer(&self) -> Option<&wgpu::Buffer> {
        self.last_plan().map(|(p, _, _)| &p.stats)
    }

    /// The most PSFs of `shape` one chunk holds on this device.
    fn most_per_chunk(&self, shape: &Shape) -> usize {
        let limit = self.kernels.device().limits().max_storage_buffer_binding_size as usize;
        let by_bytes = PLAN_BYTES / shape.bytes_per_psf().max(1);
        let by_binding = limit / shape.largest_binding_per_psf().max(1);
        by_bytes.min(by_binding).clamp(1, MAX_MS_BATCH)
    }

    /// The index of a plan for `shape` holding at least `capacity` PSFs,
    /// made (and the oldest dropped) where none is kept.
    fn plan_for(&mut self, shape: Shape, capacity: usize) -> Result<usize, String> {
        if let Some(i) = self.plans.iter().position(|p| p.shape == shape) {
            let plan = self.plans.remove(i);
            if plan.capacity >= capacity {
                self.plans.push(plan);
                return Ok(self.plans.len() - 1);
            }
            // Replaced by a larger one below.
            self.binds.clear();
        }
        let plan = make_plan(&self.kernels, shape, capacity)?;
        if self.plans.len() >= PLANS {
            self.plans.remove(0);
            self.binds.clear();
        }
        self.plans.push(plan);
        Ok(self.plans.len() - 1)
    }
}

impl GpuMultiScale {
    /// Records and submits `ms`'s PSF at `center_m` of `wipers` as `seen`
    /// ([`GpuMultiScale::encode`] in an encoder of its own). Nothing is
    /// read back and nothing waits for the GPU; the result is in
    /// [`GpuMultiScale::view_buffer`] and [`GpuMultiScale::stats_buffer`]
    /// once the queue has run it.
    pub fn run(
        &mut self,
        queue: &wgpu::Queue,
        residue: &mut GpuResidue,
        wipers: &WiperSystem,
        center_m: [f64; 2],
        ms: &MultiScale,
        seen: &Seen,
    ) -> Result<GpuWork, String> {
        let mut stage = ParamStage::new(&self.kernels);
        let mut encoder = self
            .kernels
            .device()
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:multiscale") });
        let work = self.encode(queue, &mut stage, &mut encoder, residue, wipers, center_m, ms, seen)?;
        stage.submit(queue, [encoder.finish()]);
        Ok(work)
    }

    /// Records `ms`'s PSF at `center_m` of `wipers` as `seen`: a batch of
    /// one ([`GpuMultiScale::encode_batch`]), its output from sample 0 of
    /// [`GpuMultiScale::view_buffer`] and its scalars from slot 0 of
    /// [`GpuMultiScale::stats_buffer`] until the next PSF of its shape is
    /// recorded, so that whatever reads them is recorded before that.
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &mut self,
        queue: &wgpu::Queue,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        residue: &mut GpuResidue,
        wipers: &WiperSystem,
        center_m: [f64; 2],
        ms: &MultiScale,
        seen: &Seen,
    ) -> Result<GpuWork, String> {
        let item = MsItem { wipers, center_m, ms, seen: *seen };
        self.encode_batch(queue, stage, encoder, residue, &[item], |_, _, _| Ok(()))
            .pop()
            .unwrap_or_else(|| Err("no PSF was recorded".into()))
    }

    /// Records every item's PSF into `encoder` (in colour by the optics
    /// crate's `spectral::rescale`), its parameters through `stage`, its
    /// patches made by `residue` (shared with the device's other PSFs, so
    /// that the wiper state is uploaded once, through `queue`, when it
    /// changes). PSFs of one shape run in the same passes, up to
    /// [`MAX_MS_BATCH`] (fewer where they are large) a chunk; after each
    /// chunk `after` is called to record what reads its outputs (the
    /// bake), since the next chunk of that shape reuses them.
    ///
    /// Returns each item's work, or why it was refused (before anything of
    /// it was recorded: what [`gpu_directions`] refuses) or failed (the
    /// whole chunk, with `after`'s error). A chunk's shared passes are
    /// counted in its first PSF's work, so that the sums are the batch's.
    pub fn encode_batch(
        &mut self,
        queue: &wgpu::Queue,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        residue: &mut GpuResidue,
        items: &[MsItem],
        mut after: impl FnMut(&mut ParamStage, &mut wgpu::CommandEncoder, &MsChunk) -> Result<(), String>,
    ) -> Vec<Result<GpuWork, String>> {
        let mut results: Vec<Result<GpuWork, String>> = Vec::with_capacity(items.len());
        let mut prepared = Vec::new();
        for (i, item) in items.iter().enumerate() {
            match prepare(item) {
                Ok(p) => {
                    results.push(Ok(GpuWork::default()));
                    prepared.push((i, p));
                }
                Err(e) => results.push(Err(e)),
            }
        }
        // The shapes in the order they first appear, each's PSFs in order.
        let mut shapes: Vec<Shape> = Vec::new();
        for (_, p) in &prepared {
            if !shapes.contains(&p.shape) {
                shapes.push(p.shape);
            }
        }
        for shape in shapes {
            let of_shape: Vec<&(usize, Prepared)> = prepared.iter().filter(|(_, p)| p.shape == shape).collect();
            let most = self.most_per_chunk(&shape);
            let capacity = of_shape.len().next_power_of_two().min(most);
            for chunk in of_shape.chunks(most) {
                let outcome = self
                    .plan_for(shape, capacity)
                    .and_then(|plan| self.record_chunk(queue, stage, encoder, residue, plan, chunk, &mut after));
                match outcome {
                    Ok(works) => {
                        for ((i, _), w) in chunk.iter().zip(works) {
                            results[*i] = Ok(w);
                        }
                    }
                    Err(e) => {
                        for (i, _) in chunk {
                            results[*i] = Err(e.clone());
                        }
                    }
                }
            }
        }
        results
    }

    /// Records one chunk of PSFs of one shape into `self.plans[plan]`.
    #[allow(clippy::too_many_arguments)]
    fn record_chunk(
        &mut self,
        queue: &wgpu::Queue,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        residue: &mut GpuResidue,
        plan: usize,
        chunk: &[&(usize, Prepared)],
        after: &mut impl FnMut(&mut ParamStage, &mut wgpu::CommandEncoder, &MsChunk) -> Result<(), String>,
    ) -> Result<Vec<GpuWork>, String> {
        let plan = &self.plans[plan];
        let shape = plan.shape;
        let Shape { n0, out_n, k, .. } = shape;
        let count = chunk.len();
        let capacity = plan.capacity;
        let mut works = vec![GpuWork::default(); count];
        // Each row group's uniforms, told where the group's rows and half
        // chords start in the batch's tables.
        let group_params = |g: usize, own: &MsParams| MsParams {
            patch_base: plan.groups.get(g).map_or(0, |gp| gp.patch_base) as u32,
            half_base: (g * capacity * k) as u32,
            ..*own
        };
        // The chunk's wavelengths back to back in one write, each PSF told
        // where its own start.
        let mut lambdas: Vec<[f32; 4]> = Vec::new();
        let params: Vec<MsParams> = chunk
            .iter()
            .map(|(_, p)| {
                let params = MsParams { lambda_base: lambdas.len() as u32, ..group_params(0, &p.params) };
                lambdas.extend_from_slice(&p.lambdas);
                params
            })
            .collect();
        let mut shared = GpuWork {
            upload_bytes: stage.write(encoder, &plan.params, 0, bytemuck::cast_slice(&params))?,
            ..GpuWork::default()
        };
        for (g, gp) in plan.groups.iter().enumerate().skip(1) {
            let Some(buffer) = &gp.params else { continue };
            let own: Vec<MsParams> = chunk
                .iter()
                .zip(&params)
                .map(|((_, p), first)| MsParams {
                    lambda_base: first.lambda_base,
                    ..group_params(g, &p.groups[g].params)
                })
                .collect();
            shared.upload_bytes += stage.write(encoder, buffer, 0, bytemuck::cast_slice(&own))?;
        }
        if k > 0 {
            // Group after group, each a `capacity·k` block.
            let mut row_half = vec![[0.0f32; 2]; plan.groups.len() * capacity * k];
            for (slot, (_, p)) in chunk.iter().enumerate() {
                for (g, group) in p.groups.iter().enumerate() {
                    let at = (g * capacity + slot) * k;
                    row_half[at..at + k].copy_from_slice(&group.row_half);
                }
            }
            shared.upload_bytes += stage.write(encoder, &plan.row_half, 0, bytemuck::cast_slice(&row_half))?;
        }
        // Every PSF's patches by the same two passes: level 0 after all
        // the rows, each group's sets in their blocks; then level 0 times
        // the pupil into each's slot of the transform's buffer.
        let sets_in_all: usize = shape.row_groups().map(|(_, sets)| sets).sum();
        let mut jobs = Vec::with_capacity(count * (1 + sets_in_all));
        shared.upload_bytes += stage.write(encoder, &plan.lambdas, 0, bytemuck::cast_slice(&lambdas))?;
        for (slot, (_, p)) in chunk.iter().enumerate() {
            let job = |layout, out_offset| PatchJob {
                wipers: p.wipers,
                layout,
                film: None,
                wavelength_m: p.wavelength_m,
                out_offset,
            };
            jobs.push(job(&p.level0, plan.level0_patch_at(slot)));
            for ((group, gp), (m, sets)) in p.groups.iter().zip(&plan.groups).zip(shape.row_groups()) {
                for (d, layout) in group.layouts.iter().enumerate() {
                    jobs.push(job(layout, gp.patch_base + ((slot * sets + d) * k) * m));
                }
            }
            let sub_n2 = shape.sub.m * shape.sub.m;
            for (i, layout) in p.sub.iter().flat_map(|s| &s.layouts).enumerate() {
                jobs.push(job(layout, plan.sub_patch_at(slot) + i * sub_n2));
            }
        }
        shared += residue.encode_patches(queue, stage, encoder, &jobs, Some(&plan.patches))?;
        let pupils: Vec<PupilJob> = (0..count)
            .map(|slot| PupilJob { view: ObliqueView::NORMAL, source_offset: plan.level0_patch_at(slot), slot })
            .collect();
        shared += residue.encode_pupils(stage, encoder, n0, Some(&plan.patches), &pupils, plan.fft0.data())?;
        // The sub-patch levels' uniforms, before the one pass below opens.
        let subs: Vec<_> = chunk.iter().filter_map(|(_, p)| p.sub.as_ref()).collect();
        if let Some(sub) = &plan.sub {
            let patch_base = plan.sub_patch_at(0);
            shared.upload_bytes += write_sub_params(stage, encoder, sub, shape.sub, &subs, patch_base)?;
        }
        let kernels = &self.kernels;
        let binds = &mut self.binds;
        let mut bind = |kernel: Kernel, buffers: &[(u32, &wgpu::Buffer)]| {
            (kernels.compute(kernel), binds.get(kernels, kernel, "windshield:multiscale", buffers))
        };
        let b = count as u32;
        let groups = |samples: usize| (samples as u32).div_ceil(256);
        let data0 = plan.fft0.data();
        // Every dispatch from here to the sums in one compute pass: none
        // needs a copy in between, and each sees the writes of those before.
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("windshield:multiscale"),
            timestamp_writes: None,
        });
        let mut passes =
            vec![(bind(Kernel::MsPupilStats, &[(0, &plan.params), (1, data0), (2, &plan.stats)]), [1, 1, b])];
        if chunk.iter().any(|(_, p)| p.params.remove_mean != 0) {
            passes.push((
                bind(Kernel::MsPupilSubtract, &[(0, &plan.params), (1, data0), (2, &plan.stats)]),
                [groups(n0 * n0), 1, b],
            ));
        }
        record_in(&mut pass, &passes);
        plan.fft0.encode_batch_in(&mut pass, count);
        let energy0 =
            bind(Kernel::MsLevel0Energy, &[(0, &plan.params), (1, data0), (2, &plan.stats), (6, &plan.energy0)]);
        record_in(&mut pass, &[(energy0, [groups(n0 * n0), 1, b])]);
        shared.dispatches += passes.len() as u32 + plan.fft0.dispatches() + 1;

        // Each row group: loaded with their chords (after each set's own
        // mean, off the footprint), transformed, their shares; level 0 and
        // the first group's gathered together (level 0 alone where no group
        // holds the angles beyond), each further group added after them.
        let side = (out_n as u32).div_ceil(16);
        for g in 0..plan.groups.len().max(1) {
            let group = plan.groups.get(g).zip(shape.row_groups().nth(g));
            let params = group.and_then(|(gp, _)| gp.params.as_ref()).unwrap_or(&plan.params);
            let mut passes = Vec::new();
            if let Some((gp, (m, sets))) = group {
                let rows_groups = [groups(m), k as u32, b * sets as u32];
                let mut loads = Vec::new();
                if chunk.iter().any(|(_, p)| p.groups[g].params.set_mean != 0) {
                    let buffers = [(0, params), (3, &plan.patches), (5, &plan.row_half), (15, &plan.set_means)];
                    loads.push((bind(Kernel::MsRowsMean, &buffers), [1, 1, b * sets as u32]));
                }
                let buffers = [
                    (0, params),
                    (2, &plan.stats),
                    (3, &plan.patches),
                    (4, &plan.rows_a),
                    (5, &plan.row_half),
                    (15, &plan.set_means),
                ];
                loads.push((bind(Kernel::MsRowsLoad, &buffers), rows_groups));
                record_in(&mut pass, &loads);
                gp.along.encode_batches_in(&mut pass, count);
                gp.across.encode_batches_in(&mut pass, count * sets);
                shared.dispatches += loads.len() as u32 + gp.along.dispatches() + gp.across.dispatches();
                let buffers = [(0, params), (7, &plan.energy_rows), (11, gp.spectrum(plan))];
                passes.push((bind(Kernel::MsRowsEnergy, &buffers), rows_groups));
            }
            let gather = if g == 0 {
                let buffers =
                    [(0, params), (2, &plan.stats), (6, &plan.energy0), (7, &plan.energy_rows), (8, &plan.glass)];
                bind(Kernel::MsGather, &buffers)
            } else {
                bind(Kernel::MsGatherRows, &[(0, params), (7, &plan.energy_rows), (8, &plan.glass)])
            };
            passes.push((gather, [side, side, b]));
            shared.dispatches += passes.len() as u32;
            record_in(&mut pass, &passes);
        }

        // Unstreaked glass with residue: the sub-patch levels added.
        if let Some(sub) = &plan.sub {
            let targets = SubTargets { patches: &plan.patches, glass: &plan.glass };
            shared.dispatches += record_sub(&mut bind, &mut pass, sub, shape.sub, subs.len(), &targets);
        }

        // The colour, the sums, the view.
        let mut passes = Vec::new();
        if chunk.iter().any(|(_, p)| !p.lambdas.is_empty()) {
            passes.push((
                bind(
                    Kernel::MsRescale,
                    &[(0, &plan.params), (8, &plan.glass), (12, &plan.lambdas), (13, &plan.xyz_glass)],
                ),
                [side, side, b],
            ));
        }
        passes.push((
            bind(
                Kernel::MsForeshorten,
                &[
                    (0, &plan.params),
                    (2, &plan.stats),
                    (8, &plan.glass),
                    (9, &plan.view),
                    (13, &plan.xyz_glass),
                    (14, &plan.rgb_view),
                ],
            ),
            [side, side, b],
        ));
        let sums = bind(
            Kernel::MsSums,
            &[(0, &plan.params), (2, &plan.stats), (8, &plan.glass), (9, &plan.view), (14, &plan.rgb_view)],
        );
        passes.push((sums, [1, 1, b]));
        record_in(&mut pass, &passes);
        shared.dispatches += passes.len() as u32;
        drop(pass);
        works[0] += shared;

        let psfs: Vec<MsRecorded> = chunk
            .iter()
            .enumerate()
            .map(|(slot, (item, p))| MsRecorded { item: *item, slot, colour: !p.lambdas.is_empty() })
            .collect();
        let last = psfs.last().map(|r| (shape, r.slot, r.colour));
        let out = MsChunk { out_n, view: &plan.view, rgb_view: &plan.rgb_view, stats: &plan.stats, psfs };
        after(stage, encoder, &out)?;
        self.last = last;
        Ok(works)
    }

    /// The last PSF recorded, blocking on its readback once the queue has
    /// run it (for tests and benchmarks: the plugin bakes it on the GPU
    /// instead).
    pub fn read_blocking(&self, queue: &wgpu::Queue) -> Result<GpuGlare, String> {
        let (plan, slot, colour) = self.last_plan().ok_or("no PSF has been run")?;
        let n = plan.shape.out_n;
        let grid = (n * n * 4) as u64;
        let at = slot as u64 * grid;
        let rgb = if colour { 3 * grid } else { 0 };
        let device = self.kernels.device();
        let readback = self.kernels.buffer(
            (2 * grid + rgb) as usize + STATS * 4,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            "windshield:multiscale:readback",
        );
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&plan.glass, at, &readback, 0, grid);
        encoder.copy_buffer_to_buffer(&plan.view, at, &readback, grid, grid);
        if rgb > 0 {
            encoder.copy_buffer_to_buffer(&plan.rgb_view, 3 * at, &readback, 2 * grid, rgb);
        }
        let stats_at = (slot * STATS * 4) as u64;
        encoder.copy_buffer_to_buffer(&plan.stats, stats_at, &readback, 2 * grid + rgb, (STATS * 4) as u64);
        queue.submit([encoder.finish()]);
        let all = f32s(&read_back(device, &readback)?);
        let rgb_len = if colour { 3 * n * n } else { 0 };
        let stats = &all[2 * n * n + rgb_len..];
        Ok(GpuGlare {
            n,
            glass_sr: all[..n * n].to_vec(),
            view_sr: all[n * n..2 * n * n].to_vec(),
            rgb_view_sr: all[2 * n * n..2 * n * n + rgb_len].to_vec(),
            transmitted_fraction: stats[7],
            core_fraction: stats[5],
            glare_fraction: stats[4],
            edge_over_peak: stats[6],
        })
    }
}
