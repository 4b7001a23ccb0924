//! [`GlareBaker`]: PSFs already on the GPU (an intensity buffer, any
//! scale) baked into their [`GlareAtlas`] slots on the GPU, as the CPU
//! bakes a PSF's texture: the core removed, a single window tapered, the
//! samples over their peak, f16, the whole 2×2-mean mip chain, and the
//! slot's scale (the peak × the caller's factor). Nothing goes through the
//! CPU but the passes' parameters (48 bytes a pass, in a 256-byte uniform
//! slot).
//!
//! Per PSF: one peak pass, one level-0 pass, one pass for each four mip
//! levels above the 16² one and one for each level left over, and one pass
//! for the last four levels (8² to 1²) together: 4 dispatches at 256², 5 at
//! 512² and at 64², a pass a level below a side of 16.

use super::glare_atlas::{AtlasSlot, GlareAtlas};
use super::kernels::{GpuKernels, Kernel};
use super::param_stage::ParamStage;
use super::params::{BakePass, GlareBake};
use super::work::GpuWork;
use std::collections::HashMap;

/// One PSF to bake.
#[derive(Debug, Clone, Copy)]
pub struct BakeJob<'a> {
    /// The buffer holding its intensity (f32, row-major, index ⌊n/2⌋ the
    /// source's direction, any positive scale).
    pub intensity: &'a wgpu::Buffer,
    /// Its first sample in that buffer.
    pub offset: u32,
    /// Samples per side (a power of two: the slot's side).
    pub n: u32,
    /// Values a sample: 1 (an intensity, drawn grey) or 3 (linear RGB,
    /// one after another; the peak is the largest of any channel).
    pub channels: u32,
    /// Half-width of the core left out, samples (2 for a single window,
    /// 0 for a multi-scale PSF).
    pub core_half_width: u32,
    /// Whether the radial cos² taper is applied (single windows).
    pub taper: bool,
    /// The slot's scale per unit of the peak intensity: what turns the
    /// peak (in the buffer's units) into τ × the peak's share of the light.
    pub scale_per_peak: f32,
    /// Where it goes.
    pub slot: AtlasSlot,
}

/// Levels one `glare_mip4` pass makes, from a level of side 16 or more:
/// as many storage textures as every adapter binds at once.
const FOUR_LEVELS: u32 = 4;

/// One mip pass: the first level it makes and how many (1 or
/// [`FOUR_LEVELS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct MipPass {
    first: u32,
    levels: u32,
}

/// A side-`n` PSF's mip passes after level 0, in order: four levels a pass
/// while four or more lie above the 16² level, one a pass for those left
/// above it, then the last four (8² to 1²) from the 16² level in one; one a
/// level below a side of 16.
fn mip_passes(n: u32) -> impl Iterator<Item = MipPass> {
    let levels = n.trailing_zeros();
    let tail = n >= 1 << FOUR_LEVELS;
    let above = if tail { levels - FOUR_LEVELS } else { levels };
    let fours = if tail { above / FOUR_LEVELS } else { 0 };
    let four = |first| MipPass { first, levels: FOUR_LEVELS };
    (0..fours)
        .map(move |f| four(FOUR_LEVELS * f + 1))
        .chain((FOUR_LEVELS * fours + 1..=above).map(|first| MipPass { first, levels: 1 }))
        .chain(tail.then(|| four(above + 1)))
}

/// The uniform slots a group of side-`n` PSFs uses: level 0's (the peak
/// pass shares it), then one a mip pass.
fn param_slots(n: u32) -> u64 {
    1 + mip_passes(n).count() as u64
}

/// Level `level`'s first texel in a side-`n` PSF's scratch (one value a
/// texel): level 0's at 0, then every level after the one above it.
fn level_offset(n: u32, level: u32) -> u32 {
    (0..level).map(|k| (n >> k) * (n >> k)).sum()
}

/// Values one PSF's scratch holds: its whole mip chain in f32.
fn scratch_values(n: u32, channels: u32) -> u64 {
    channels as u64 * (0..=n.trailing_zeros()).map(|k| ((n >> k) as u64).pow(2)).sum::<u64>()
}

/// Uniform slots are this far apart (wgpu's default
/// `min_uniform_buffer_offset_alignment`).
const SLOT_BYTES: u64 = 256;

/// The most scratch one group of PSFs takes (each PSF its own mip chain);
/// a larger group is baked in parts, one after another.
const SCRATCH_BYTES: u64 = 64 << 20;

/// What one of the bake's bind groups binds besides the baker's own
/// buffers (the pass uniforms, the PSFs, the peaks, the scratch): the pass,
/// its uniform slot, its samples, and its atlas page (texture and scales)
/// with the mip level written. Buffers and textures compare by identity,
/// so a grown page (a new texture) makes new groups.
#[derive(PartialEq, Eq, Hash)]
struct GroupKey {
    kernel: Kernel,
    slot: u64,
    level: u32,
    intensity: wgpu::Buffer,
    page: Option<(wgpu::Texture, wgpu::Buffer)>,
}

/// The most bind groups kept. A group of 256² PSFs bakes with four and
/// of 1024² with six, each at its own uniform slots; a frame has a few
/// groups. The cache starts over before a bake that would pass the limit,
/// so that groups of replaced pages do not keep them alive for long.
const MAX_GROUPS: usize = 1024;

/// The bake's pipelines and scratch buffers on one device.
pub struct GlareBaker {
    kernels: GpuKernels,
    params: wgpu::Buffer,
    params_slots: u64,
    jobs: wgpu::Buffer,
    jobs_len: u64,
    peaks: wgpu::Buffer,
    peaks_len: u64,
    scratch: wgpu::Buffer,
    scratch_len: u64,
    /// Bind groups made before, for a bake of the same slots, samples and
    /// page (a frame's PSFs bind the same ones as the last frame's): a
    /// group and its texture views cost the CPU more than the dispatch.
    groups: HashMap<GroupKey, wgpu::BindGroup>,
    /// Bind groups made so far (kept ones reused are not counted).
    groups_made: u64,
}

/// PSFs baked by the same passes: jobs `first..first + count` of a bake,
/// which share their side, channels, samples and page.
struct Group {
    first: usize,
    count: usize,
    /// Its first uniform slot.
    slot: u64,
}

impl GlareBaker {
    /// A baker on `kernels`' device (pipelines compiled on first use).
    pub fn new(kernels: &GpuKernels) -> Self {
        let storage = wgpu::BufferUsages::STORAGE;
        let mut baker = Self {
            kernels: kernels.clone(),
            params: kernels.buffer(16, wgpu::BufferUsages::UNIFORM, "windshield:glare_bake:params"),
            params_slots: 0,
            jobs: kernels.buffer(16, storage, "windshield:glare_bake:jobs"),
            jobs_len: 0,
            peaks: kernels.buffer(16, storage, "windshield:glare_bake:peaks"),
            peaks_len: 0,
            scratch: kernels.buffer(16, storage, "windshield:glare_bake:scratch"),
            scratch_len: 0,
            groups: HashMap::new(),
            groups_made: 0,
        };
        baker.reserve(1, 1, 1);
        baker
    }

    /// Bind groups this baker has made (for tests: a batch baked again
    /// into the same slots makes none).
    pub fn bind_groups_made(&self) -> u64 {
        self.groups_made
    }

    fn reserve(&mut self, params_slots: u64, jobs: u64, scratch: u64) {
        if params_slots > self.params_slots || jobs > self.jobs_len || scratch > self.scratch_len {
            // The groups bind the buffers about to be replaced.
            self.groups.clear();
        }
        use wgpu::BufferUsages as U;
        if params_slots > self.params_slots {
            self.params_slots = params_slots.next_power_of_two();
            let bytes = (self.params_slots * SLOT_BYTES) as usize;
            self.params = self.kernels.buffer(bytes, U::UNIFORM | U::COPY_DST, "windshield:glare_bake:params");
        }
        if jobs > self.jobs_len {
            self.jobs_len = jobs.next_power_of_two();
            self.peaks_len = self.jobs_len;
            let (job_bytes, peak_bytes) = ((self.jobs_len * 32) as usize, (self.jobs_len * 4) as usize);
            self.jobs = self.kernels.buffer(job_bytes, U::STORAGE | U::COPY_DST, "windshield:glare_bake:jobs");
            self.peaks = self.kernels.buffer(peak_bytes, U::STORAGE | U::COPY_DST, "windshield:glare_bake:peaks");
        }
        if scratch > self.scratch_len {
            self.scratch_len = scratch;
            self.scratch = self.kernels.buffer((4 * scratch) as usize, U::STORAGE, "windshield:glare_bake:scratch");
        }
    }

    /// Records the bake of every job into `encoder`, the passes'
    /// parameters through `stage` (submit with [`ParamStage::submit`] to
    /// run them). Jobs of one side, channel count, intensity buffer and
    /// atlas page that follow one another are baked by the same passes (a
    /// frame's PSFs: 4 dispatches for all of them at 256², see the module
    /// docs). Refuses,
    /// before recording anything, a job whose side is not its slot's
    /// page's, whose samples overrun its buffer, or whose scale factor is
    /// not finite and ≥ 0.
    pub fn encode(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        atlas: &GlareAtlas,
        jobs: &[BakeJob<'_>],
    ) -> Result<GpuWork, String> {
        for (i, j) in jobs.iter().enumerate() {
            check_job(i, j, atlas)?;
        }
        if jobs.is_empty() {
            return Ok(GpuWork::default());
        }
        let limit = self.kernels.device().limits().max_storage_buffer_binding_size.min(SCRATCH_BYTES) / 4;
        let groups = group_jobs(jobs, limit);
        let slots_total: u64 = groups.iter().map(|g| param_slots(jobs[g.first].n)).sum();
        let scratch =
            groups.iter().map(|g| g.count as u64 * scratch_values(jobs[g.first].n, jobs[g.first].channels)).max();
        self.reserve(slots_total, jobs.len() as u64, scratch.unwrap_or(1));
        let (params, records) = pass_params(jobs, &groups);
        let mut upload = stage.write(encoder, &self.params, 0, &params)?;
        upload += stage.write(encoder, &self.jobs, 0, bytemuck::cast_slice(&records))?;
        encoder.clear_buffer(&self.peaks, 0, Some(4 * jobs.len() as u64));
        // Every group this bake may add (a group's peak pass and one a
        // uniform slot), counted before it adds them.
        if self.groups.len() + slots_total as usize + groups.len() > MAX_GROUPS {
            self.groups.clear();
        }
        // Nothing clears the map from here on, so its growth is what was made.
        let kept = self.groups.len();
        let mut dispatches = 0u32;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("windshield:glare_bake"),
            timestamp_writes: None,
        });
        for g in &groups {
            dispatches += self.record_group(&mut pass, atlas, &jobs[g.first], g);
        }
        drop(pass);
        self.groups_made += (self.groups.len() - kept) as u64;
        Ok(GpuWork { readbacks: 0, upload_bytes: upload, dispatches })
    }

    /// Records one group's passes (`job` its first) into `pass`; returns
    /// the dispatches.
    fn record_group(&mut self, pass: &mut wgpu::ComputePass<'_>, atlas: &GlareAtlas, job: &BakeJob, g: &Group) -> u32 {
        let (Some((_, scales, _)), Some(texture)) = (atlas.page(job.slot.page), atlas.texture(job.slot.page)) else {
            return 0;
        };
        let z = g.count as u32;
        let device = self.kernels.device();
        let (params, jobs, peaks, scratch) = (&self.params, &self.jobs, &self.peaks, &self.scratch);
        let uniform = |slot: u64| {
            wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: params,
                offset: slot * SLOT_BYTES,
                size: wgpu::BufferSize::new(size_of::<BakePass>() as u64),
            })
        };
        let view = |level: u32| {
            texture.create_view(&wgpu::TextureViewDescriptor {
                label: Some("windshield:glare_bake:level"),
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                base_mip_level: level,
                mip_level_count: Some(1),
                ..Default::default()
            })
        };
        let samples =
            || wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: job.intensity, offset: 0, size: None });
        let kernels = &self.kernels;
        // A group binds the pass's uniform (0) and the PSFs (18) besides
        // the kernel's own bindings.
        let bind = |kernel: Kernel, slot: u64, own: &[wgpu::BindGroupEntry<'_>]| {
            let mut entries = vec![
                wgpu::BindGroupEntry { binding: 0, resource: uniform(slot) },
                wgpu::BindGroupEntry { binding: 18, resource: jobs.as_entire_binding() },
            ];
            entries.extend_from_slice(own);
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("windshield:glare_bake"),
                layout: &kernels.compute(kernel).get_bind_group_layout(0),
                entries: &entries,
            })
        };
        let groups = &mut self.groups;
        let mut cached = |kernel: Kernel, slot: u64, level: u32, page: bool, make: &dyn Fn() -> wgpu::BindGroup| {
            let key = GroupKey {
                kernel,
                slot,
                level,
                intensity: job.intensity.clone(),
                page: page.then(|| (texture.clone(), scales.clone())),
            };
            groups.entry(key).or_insert_with(make).clone()
        };
        let peak = cached(Kernel::GlarePeak, g.slot, 0, false, &|| {
            bind(Kernel::GlarePeak, g.slot, &[entry(1, samples()), entry(2, peaks.as_entire_binding())])
        });
        pass.set_pipeline(kernels.compute(Kernel::GlarePeak));
        pass.set_bind_group(0, &peak, &[]);
        pass.dispatch_workgroups(64, 1, z);
        let level0 = cached(Kernel::GlareLevel0, g.slot, 0, true, &|| {
            let out = view(0);
            bind(
                Kernel::GlareLevel0,
                g.slot,
                &[
                    entry(3, peaks.as_entire_binding()),
                    entry(4, scratch.as_entire_binding()),
                    entry(5, scales.as_entire_binding()),
                    entry(6, wgpu::BindingResource::TextureView(&out)),
                    entry(7, samples()),
                ],
            )
        });
        pass.set_pipeline(kernels.compute(Kernel::GlareLevel0));
        pass.set_bind_group(0, &level0, &[]);
        pass.dispatch_workgroups(job.n.div_ceil(16), job.n.div_ceil(16), z);
        let mut mips = 0;
        for (k, m) in mip_passes(job.n).enumerate() {
            let slot = g.slot + 1 + k as u64;
            let side = job.n >> m.first;
            if m.levels == 1 {
                let mip = cached(Kernel::GlareMip, slot, m.first, true, &|| {
                    let out = view(m.first);
                    bind(
                        Kernel::GlareMip,
                        slot,
                        &[entry(10, scratch.as_entire_binding()), entry(11, wgpu::BindingResource::TextureView(&out))],
                    )
                });
                pass.set_pipeline(kernels.compute(Kernel::GlareMip));
                pass.set_bind_group(0, &mip, &[]);
                pass.dispatch_workgroups(side.div_ceil(16), side.div_ceil(16), z);
            } else {
                let four = cached(Kernel::GlareMip4, slot, m.first, true, &|| {
                    let outs: Vec<wgpu::TextureView> = (m.first..m.first + FOUR_LEVELS).map(view).collect();
                    let mut own = vec![entry(10, scratch.as_entire_binding())];
                    own.extend(
                        outs.iter()
                            .zip(13..)
                            .map(|(out, binding)| entry(binding, wgpu::BindingResource::TextureView(out))),
                    );
                    bind(Kernel::GlareMip4, slot, &own)
                });
                // A workgroup makes 8² texels of the first level.
                pass.set_pipeline(kernels.compute(Kernel::GlareMip4));
                pass.set_bind_group(0, &four, &[]);
                pass.dispatch_workgroups(side / 8, side / 8, z);
            }
            mips += 1;
        }
        2 + mips
    }
}

fn entry(binding: u32, resource: wgpu::BindingResource<'_>) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource }
}

/// Refuses job `i` by name where its side is not its slot's page's, its
/// channels are not 1 or 3, its samples overrun its buffer or its scale
/// factor is not finite and ≥ 0.
fn check_job(i: usize, j: &BakeJob, atlas: &GlareAtlas) -> Result<(), String> {
    let side = atlas.side(j.slot.page).ok_or_else(|| format!("glare bake: job {i}: no atlas page {}", j.slot.page))?;
    if side != j.n {
        return Err(format!("glare bake: job {i}: n = {} but its slot's page holds side {side}", j.n));
    }
    if j.channels != 1 && j.channels != 3 {
        return Err(format!("glare bake: job {i}: channels = {} is invalid: must be 1 or 3", j.channels));
    }
    let values = j.channels as u64 * (j.n as u64).pow(2);
    let need = 4 * (j.offset as u64 + values);
    if need > j.intensity.size() {
        return Err(format!(
            "glare bake: job {i}: values {}..{} overrun a buffer of {} bytes",
            j.offset,
            j.offset as u64 + values,
            j.intensity.size()
        ));
    }
    if !(j.scale_per_peak.is_finite() && j.scale_per_peak >= 0.0) {
        return Err(format!("glare bake: job {i}: scale_per_peak {} must be finite and ≥ 0", j.scale_per_peak));
    }
    Ok(())
}

/// The jobs in groups of neighbours that share their side, channels,
/// samples and page, each at most `max_scratch` values of scratch (and
/// 65535 PSFs, a dispatch's z), with their uniform slots.
fn group_jobs(jobs: &[BakeJob], max_scratch: u64) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    let mut slot = 0;
    for (i, j) in jobs.iter().enumerate() {
        let per = scratch_values(j.n, j.channels);
        if let Some(g) = groups.last_mut() {
            let first = &jobs[g.first];
            let same = first.n == j.n
                && first.channels == j.channels
                && first.intensity == j.intensity
                && first.slot.page == j.slot.page;
            if same && (g.count as u64 + 1) * per <= max_scratch.max(per) && g.count < 65_535 {
                g.count += 1;
                continue;
            }
        }
        groups.push(Group { first: i, count: 1, slot });
        slot += param_slots(j.n);
    }
    groups
}

/// Every group's pass uniforms (one slot each) and every job's record.
fn pass_params(jobs: &[BakeJob], groups: &[Group]) -> (Vec<u8>, Vec<GlareBake>) {
    let slots: u64 = groups.iter().map(|g| param_slots(jobs[g.first].n)).sum();
    let mut params = vec![0u8; (slots * SLOT_BYTES) as usize];
    for g in groups {
        let j = &jobs[g.first];
        let base = BakePass {
            n: j.n,
            first_job: g.first as u32,
            scratch_stride: scratch_values(j.n, j.channels) as u32,
            ..Default::default()
        };
        let mut write = |at: u64, p: BakePass| {
            let at = ((g.slot + at) * SLOT_BYTES) as usize;
            params[at..at + size_of::<BakePass>()].copy_from_slice(bytemuck::bytes_of(&p));
        };
        write(0, base);
        // Each pass reads the level above its first and writes its last to
        // scratch (the first's side its n).
        for (k, m) in mip_passes(j.n).enumerate() {
            let (src, dst) = (level_offset(j.n, m.first - 1), level_offset(j.n, m.first + m.levels - 1));
            write(1 + k as u64, BakePass { n: j.n >> m.first, src, dst, ..base });
        }
    }
    let records = jobs
        .iter()
        .enumerate()
        .map(|(i, j)| GlareBake {
            n: j.n,
            offset: j.offset,
            core_half_width: j.core_half_width,
            taper: u32::from(j.taper),
            layer: j.slot.layer,
            peak_index: i as u32,
            scale_per_peak: j.scale_per_peak,
            channels: j.channels,
        })
        .collect();
    (params, records)
}
