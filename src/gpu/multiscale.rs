//! [`GpuMultiScale`]: the multi-scale far-field PSF
//! (`windshield_optics::multiscale`) on the GPU, from the wiper state to
//! the glare seen through the raked glass, with nothing read back: the
//! residue patches come from [`GpuResidue`], level 0's transform from
//! [`GpuFft2`], the streak rows' from [`GpuLineFft`], and `multiscale.wgsl`
//! does the rest (its header lists the passes).
//!
//! What it computes is the CPU's definition for the glare from the pupil's
//! footprint (`observer_distance_m` = 0) on streaked glass: level 0 and the
//! streak rows, the mean field removed or the clean pupil's Airy tail kept,
//! the tent undone, the levels' weights, nothing beyond the reach; in
//! colour the base wavelength's grid rescaled per wavelength into X, Y, Z
//! (the optics crate's `spectral::rescale`); then the foreshortening, the
//! eye's own glare where asked for, and in colour linear Rec.709. What it refuses, by name, so that the
//! caller keeps the CPU's PSF: the focused observer, glass whose residue
//! names no streak direction where the reach needs more than level 0 (the
//! CPU's averaged sub-patches), and a row count with a prime factor above 5.
//!
//! The CPU does the bookkeeping: the streak directions, the grids and their
//! layouts (a few hundred trigonometric calls), the rows' chords, and the
//! uniforms (about 1 KiB a PSF).

use super::bind_cache::BindCache;
use super::fft::GpuFft2;
use super::fft_mixed::{GpuLineFft, LineLayout, radices};
use super::kernels::{GpuKernels, Kernel};
use super::multiscale_params::{add_eye, ms_params};
use super::param_stage::ParamStage;
use super::params::MsParams;
use super::pending_edge::EdgeCopy;
use super::readback::{f32s, read_back};
use super::residue::{GpuResidue, MAX_WIPERS, exact_part};
use super::work::GpuWork;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::MultiScale;
use windshield_optics::straylight::Eye;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::{PatchSampling, SampleGrid};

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

/// Slots of the statistics buffer (`multiscale.wgsl` names them).
const STATS: usize = 16;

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

/// The sizes the buffers and plans were made for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Shape {
    n0: usize,
    out_n: usize,
    m: usize,
    k: usize,
    dirs: usize,
}

/// Buffers and plans of one [`Shape`].
struct Plan {
    shape: Shape,
    fft0: GpuFft2,
    rows_a: wgpu::Buffer,
    rows_b: wgpu::Buffer,
    row_fft: Option<GpuLineFft>,
    column_fft: Option<GpuLineFft>,
    row_half: wgpu::Buffer,
    energy0: wgpu::Buffer,
    energy_rows: wgpu::Buffer,
    glass: wgpu::Buffer,
    view: wgpu::Buffer,
    xyz_glass: wgpu::Buffer,
    rgb_view: wgpu::Buffer,
}

/// Most wavelengths a colour PSF rescales (`Windshield::spectral_samples`' limit).
pub const MAX_WAVELENGTHS: usize = 64;

/// The multi-scale PSF's pipelines, residue patches and buffers on one device.
pub struct GpuMultiScale {
    kernels: GpuKernels,
    params: wgpu::Buffer,
    stats: wgpu::Buffer,
    /// One uniform per direction naming it, for `ms_rows_load`.
    load_dirs: Vec<wgpu::Buffer>,
    /// In colour, each wavelength's shrink and X, Y, Z weights.
    lambdas: wgpu::Buffer,
    /// Whether the last PSF was in colour.
    colour: bool,
    /// The buffers and plans of the [`PLANS`] shapes used last, the last
    /// PSF's at the end (sources widened to twice the reach alternate with
    /// the others, and a plan is several MB of buffers and three FFT plans).
    plans: Vec<Plan>,
    /// The passes' bind groups, made once for the plans kept (see
    /// [`BindCache`]); forgotten when a plan is dropped.
    binds: BindCache,
}

/// Shapes whose buffers are kept.
const PLANS: usize = 2;

/// Whether the GPU computes `ms`'s PSF at `center_m` of `wipers` (see the
/// module docs), with the streak directions it would use.
pub fn gpu_directions(wipers: &WiperSystem, center_m: [f64; 2], ms: &MultiScale) -> Result<Vec<[f64; 2]>, String> {
    let ms = ms.validate().map_err(|e| e.to_string())?;
    let edges = ms.level_edges_rad();
    if edges.len() == 1 {
        return Ok(Vec::new());
    }
    if ms.observer_distance_m != 0.0 {
        return Err(format!(
            "observer_distance_m = {}: the focused observer's rows are not on the GPU",
            ms.observer_distance_m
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
        return Err("no blade streaked the glass here: its averaged sub-patches are not on the GPU".into());
    }
    if dirs.len() > MAX_WIPERS {
        return Err(format!("{} streak directions, the GPU takes {MAX_WIPERS}", dirs.len()));
    }
    Ok(dirs)
}

impl GpuMultiScale {
    /// The PSF's kernels on `kernels`' device; buffers are made for the
    /// first PSF's sizes and kept while they hold.
    pub fn new(kernels: &GpuKernels) -> Self {
        use wgpu::BufferUsages as U;
        let load_dirs = (0..MAX_WIPERS as u32)
            .map(|d| {
                use wgpu::util::DeviceExt;
                kernels.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("windshield:multiscale:load_dir"),
                    contents: bytemuck::cast_slice(&[d, 0, 0, 0]),
                    usage: U::UNIFORM,
                })
            })
            .collect();
        Self {
            kernels: kernels.clone(),
            params: kernels.buffer(
                std::mem::size_of::<MsParams>(),
                U::UNIFORM | U::COPY_DST,
                "windshield:multiscale:params",
            ),
            stats: kernels.buffer(STATS * 4, U::STORAGE | U::COPY_SRC, "windshield:multiscale:stats"),
            load_dirs,
            lambdas: kernels.buffer(MAX_WAVELENGTHS * 32, U::STORAGE | U::COPY_DST, "windshield:multiscale:lambdas"),
            colour: false,
            plans: Vec::new(),
            binds: BindCache::default(),
        }
    }

    /// The buffer holding the last PSF's glare seen along the ray
    /// ([`GpuGlare::view_sr`]), `out_n`² f32, row-major.
    pub fn view_buffer(&self) -> Option<&wgpu::Buffer> {
        self.plans.last().map(|p| &p.view)
    }

    /// In colour, the buffer holding the last PSF's glare seen along the ray
    /// in linear Rec.709 ([`GpuGlare::rgb_view_sr`]), 3·`out_n`² f32.
    pub fn rgb_view_buffer(&self) -> Option<&wgpu::Buffer> {
        self.plans.last().filter(|_| self.colour).map(|p| &p.rgb_view)
    }

    /// The buffer of the last PSF's scalars (f32: 4 the glare's share, 5
    /// the core's, 6 the edge over the peak, 7 the light passed, 9 the
    /// brightest sample seen along the ray, sr⁻¹).
    pub fn stats_buffer(&self) -> &wgpu::Buffer {
        &self.stats
    }

    fn plan_for(&mut self, shape: Shape) -> Result<&Plan, String> {
        if let Some(i) = self.plans.iter().position(|p| p.shape == shape) {
            let plan = self.plans.remove(i);
            self.plans.push(plan);
            return Ok(self.plans.last().expect("pushed"));
        }
        use wgpu::BufferUsages as U;
        let k = &self.kernels;
        let Shape { n0, out_n, m, k: rows, dirs } = shape;
        let row_samples = (m * rows * dirs).max(1);
        let limit = k.device().limits().max_storage_buffer_binding_size;
        if (row_samples * 8) as u64 > limit {
            return Err(format!(
                "{dirs} × {rows} rows of {m} samples exceed the device's storage binding limit {limit}"
            ));
        }
        let fft0 = GpuFft2::new_resident(k, n0)?;
        let rows_a = k.buffer(row_samples * 8, U::STORAGE, "windshield:multiscale:rows_a");
        let rows_b = k.buffer(row_samples * 8, U::STORAGE, "windshield:multiscale:rows_b");
        let (row_fft, column_fft) = if dirs == 0 {
            (None, None)
        } else {
            let along = GpuLineFft::new(k, LineLayout::rows(m, rows * dirs), &rows_a, &rows_b)?;
            let (first, second) = if along.ends_in_second() { (&rows_b, &rows_a) } else { (&rows_a, &rows_b) };
            // The columns of every direction's block of rows, a batch each.
            let layout =
                LineLayout { n: rows, lines: m, line_stride: 1, elem_stride: m, batches: dirs, batch_stride: m * rows };
            (Some(along), Some(GpuLineFft::new(k, layout, first, second)?))
        };
        let f32_buffer = |len: usize, label| k.buffer(len.max(1) * 4, U::STORAGE | U::COPY_SRC | U::COPY_DST, label);
        let plan = Plan {
            shape,
            fft0,
            rows_a,
            rows_b,
            row_fft,
            column_fft,
            row_half: k.buffer(rows.max(1) * 8, U::STORAGE | U::COPY_DST, "windshield:multiscale:row_half"),
            energy0: f32_buffer(n0 * n0, "windshield:multiscale:energy0"),
            energy_rows: f32_buffer(row_samples, "windshield:multiscale:energy_rows"),
            glass: f32_buffer(out_n * out_n, "windshield:multiscale:glass"),
            view: f32_buffer(out_n * out_n, "windshield:multiscale:view"),
            xyz_glass: f32_buffer(4 * out_n * out_n, "windshield:multiscale:xyz_glass"),
            rgb_view: f32_buffer(3 * out_n * out_n, "windshield:multiscale:rgb_view"),
        };
        if self.plans.len() >= PLANS {
            self.plans.remove(0);
            self.binds.clear();
        }
        self.plans.push(plan);
        Ok(self.plans.last().expect("pushed"))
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

    /// Records `ms`'s PSF at `center_m` of `wipers` as `seen` (in colour by
    /// the optics crate's `spectral::rescale`) into `encoder`, its
    /// parameters through `stage`, its patches made by `residue` (shared
    /// with the device's other PSFs, so that the wiper state is uploaded
    /// once, through `queue`, when it changes). Several PSFs go into one
    /// encoder and one [`ParamStage::submit`]: each reads its own
    /// parameters, and its output buffers ([`GpuMultiScale::view_buffer`],
    /// [`GpuMultiScale::stats_buffer`]) hold it until the next PSF's passes,
    /// so whatever reads them (the bake, [`GpuMultiScale::encode_edge_copy`])
    /// is recorded before the next PSF. Refuses, before recording
    /// anything, what [`gpu_directions`] refuses.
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
        let ms = ms.validate().map_err(|e| e.to_string())?;
        let view = seen.view.validate().map_err(|e| e.to_string())?;
        let colour = seen.colour;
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
        if colour.is_some_and(|c| c.is_empty() || c.len() > MAX_WAVELENGTHS) {
            return Err(format!("{} wavelengths: a colour PSF takes 1 to {MAX_WAVELENGTHS}", lambdas.len() / 2));
        }
        let dirs = gpu_directions(wipers, center_m, &ms)?;
        let [w, h] = wipers.glass_size_m();
        let center = [center_m[0].clamp(0.0, w), center_m[1].clamp(0.0, h)];
        let edges = ms.level_edges_rad();
        let (dx, m, dy) = if dirs.is_empty() { (1.0, 0, 1.0) } else { ms.streak_row_sampling(ms.reach_rad) };
        let k = if dirs.is_empty() { 0 } else { ms.line_rows };
        let level0 = wipers.micro_patch_layout(center, ms.pupil_m, ms.core_n).map_err(|e| e.to_string())?;
        let row_layouts = dirs
            .iter()
            .map(|&along| {
                let grid = SampleGrid { center, along, pitch_along_m: dx, n_along: m, pitch_across_m: dy, rows: k };
                wipers.patch_layout(&grid, PatchSampling::Tent).map_err(|e| e.to_string())
            })
            .collect::<Result<Vec<_>, _>>()?;
        let shape = Shape { n0: ms.core_n, out_n: ms.out_n, m, k, dirs: dirs.len() };
        let (mut params, row_half) = ms_params(&ms, &edges, &dirs, (dx, m, dy), view);
        params.wavelengths = (lambdas.len() / 2) as u32;
        if let Some(eye) = seen.eye {
            add_eye(&mut params, &ms, view, eye, colour);
        }
        let mut work = GpuWork { upload_bytes: residue.sync(queue, wipers)?, ..GpuWork::default() };
        self.plan_for(shape)?;
        let plan = self.plans.last().expect("planned above");
        work.upload_bytes += stage.write(encoder, &self.params, 0, bytemuck::bytes_of(&params))?;
        work.upload_bytes += stage.write(encoder, &plan.row_half, 0, bytemuck::cast_slice(&row_half))?;
        work.upload_bytes += stage.write(encoder, &self.lambdas, 0, bytemuck::cast_slice(&lambdas))?;
        self.colour = !lambdas.is_empty();
        let kernels = &self.kernels;
        let n0 = ms.core_n as u32;
        let groups = |count: usize| [(count as u32).div_ceil(256), 1, 1];
        let binds = &mut self.binds;
        let mut bind = |kernel: Kernel, buffers: &[(u32, &wgpu::Buffer)]| {
            (kernels.compute(kernel), binds.get(kernels, kernel, "windshield:multiscale", buffers))
        };

        // Level 0: the pupil's patch × disc, its statistics, the mean
        // field removed, its transform and each sample's share.
        work += residue.encode(stage, encoder, &level0, None, ms.wavelength_m)?;
        work += residue.encode_pupil_mask(stage, encoder, ms.core_n, ObliqueView::NORMAL, plan.fft0.data(), 0)?;
        let data0 = plan.fft0.data();
        let mut passes =
            vec![(bind(Kernel::MsPupilStats, &[(0, &self.params), (1, data0), (2, &self.stats)]), [1, 1, 1])];
        if params.remove_mean != 0 {
            passes.push((
                bind(Kernel::MsPupilSubtract, &[(0, &self.params), (1, data0), (2, &self.stats)]),
                groups((n0 * n0) as usize),
            ));
        }
        record(encoder, "windshield:multiscale:pupil", &passes);
        plan.fft0.encode(encoder);
        let energy0 =
            bind(Kernel::MsLevel0Energy, &[(0, &self.params), (1, data0), (2, &self.stats), (6, &plan.energy0)]);
        record(encoder, "windshield:multiscale:level0_energy", &[(energy0, groups((n0 * n0) as usize))]);
        work.dispatches += passes.len() as u32 + plan.fft0.dispatches() + 1;

        // Each direction's rows, loaded with their chords as they are made.
        for (d, layout) in row_layouts.iter().enumerate() {
            work += residue.encode(stage, encoder, layout, None, ms.wavelength_m)?;
            let patch = residue.output().ok_or("the residue rows were not made")?;
            let load = bind(
                Kernel::MsRowsLoad,
                &[
                    (0, &self.params),
                    (2, &self.stats),
                    (3, patch),
                    (4, &plan.rows_a),
                    (5, &plan.row_half),
                    (10, &self.load_dirs[d]),
                ],
            );
            record(encoder, "windshield:multiscale:rows_load", &[(load, [(m as u32).div_ceil(256), k as u32, 1])]);
            work.dispatches += 1;
        }

        // The rows' transforms and shares, the gather, the sums, the view.
        let mut passes = Vec::new();
        if let (Some(along), Some(columns)) = (&plan.row_fft, &plan.column_fft) {
            along.encode(encoder);
            columns.encode(encoder);
            work.dispatches += along.dispatches() + columns.dispatches();
            let after_rows = if along.ends_in_second() { &plan.rows_b } else { &plan.rows_a };
            let other = if along.ends_in_second() { &plan.rows_a } else { &plan.rows_b };
            let spectrum = if columns.ends_in_second() { other } else { after_rows };
            passes.push((
                bind(Kernel::MsRowsEnergy, &[(0, &self.params), (7, &plan.energy_rows), (11, spectrum)]),
                [(m as u32).div_ceil(256), k as u32, dirs.len() as u32],
            ));
        }
        let side = (ms.out_n as u32).div_ceil(16);
        passes.push((
            bind(
                Kernel::MsGather,
                &[(0, &self.params), (2, &self.stats), (6, &plan.energy0), (7, &plan.energy_rows), (8, &plan.glass)],
            ),
            [side, side, 1],
        ));
        if !lambdas.is_empty() {
            passes.push((
                bind(
                    Kernel::MsRescale,
                    &[(0, &self.params), (8, &plan.glass), (12, &self.lambdas), (13, &plan.xyz_glass)],
                ),
                [side, side, 1],
            ));
        }
        passes.push((
            bind(
                Kernel::MsForeshorten,
                &[
                    (0, &self.params),
                    (2, &self.stats),
                    (8, &plan.glass),
                    (9, &plan.view),
                    (13, &plan.xyz_glass),
                    (14, &plan.rgb_view),
                ],
            ),
            [side, side, 1],
        ));
        record(encoder, "windshield:multiscale:draw", &passes);
        work.dispatches += passes.len() as u32;
        let sums = bind(
            Kernel::MsSums,
            &[(0, &self.params), (2, &self.stats), (8, &plan.glass), (9, &plan.view), (14, &plan.rgb_view)],
        );
        record(encoder, "windshield:multiscale:sums", &[(sums, [1, 1, 1])]);
        work.dispatches += 1;
        Ok(work)
    }

    /// The last [`GpuMultiScale::run`]'s PSF, blocking on its readback (for
    /// tests and benchmarks: the plugin bakes it on the GPU instead).
    pub fn read_blocking(&self, queue: &wgpu::Queue) -> Result<GpuGlare, String> {
        let plan = self.plans.last().ok_or("no PSF has been run")?;
        let n = plan.shape.out_n;
        let grid = (n * n * 4) as u64;
        let rgb = if self.colour { 3 * grid } else { 0 };
        let device = self.kernels.device();
        let readback = self.kernels.buffer(
            (2 * grid + rgb) as usize + STATS * 4,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            "windshield:multiscale:readback",
        );
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&plan.glass, 0, &readback, 0, grid);
        encoder.copy_buffer_to_buffer(&plan.view, 0, &readback, grid, grid);
        if rgb > 0 {
            encoder.copy_buffer_to_buffer(&plan.rgb_view, 0, &readback, 2 * grid, rgb);
        }
        encoder.copy_buffer_to_buffer(&self.stats, 0, &readback, 2 * grid + rgb, (STATS * 4) as u64);
        queue.submit([encoder.finish()]);
        let all = f32s(&read_back(device, &readback)?);
        let rgb_len = if self.colour { 3 * n * n } else { 0 };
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

/// Records `passes` (pipeline, bind group, workgroups) in one compute pass.
fn record(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    passes: &[((&wgpu::ComputePipeline, wgpu::BindGroup), [u32; 3])],
) {
    let mut pass =
        encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: None });
    for ((pipeline, group), g) in passes {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(g[0], g[1], g[2]);
    }
}

impl GpuMultiScale {
    /// Records into `encoder` the copy of the last encoded PSF's
    /// [`PendingEdge`](super::PendingEdge) values; start its readback once `encoder` is
    /// submitted ([`EdgeCopy::start`]).
    pub fn encode_edge_copy(&self, encoder: &mut wgpu::CommandEncoder) -> EdgeCopy {
        // Slots 6 … 9: the edge over the peak, then the view's brightest.
        EdgeCopy::record(self.kernels.device(), encoder, &self.stats, 24)
    }
}
