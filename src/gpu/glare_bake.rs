//! [`GlareBaker`]: PSFs already on the GPU (an intensity buffer, any
//! scale) baked into their [`GlareAtlas`] slots on the GPU, as the CPU
//! bakes a PSF's texture: the core removed, a single window tapered, the
//! samples over their peak, f16, the whole 2×2-mean mip chain, and the
//! slot's scale (the peak × the caller's factor). Nothing goes through the
//! CPU but the passes' parameters (48 bytes a pass, in a 256-byte uniform
//! slot).
//!
//! Per PSF: one peak pass, one level-0 pass, one pass per further mip level
//! down to 16², and one pass for the last four levels (8² to 1²) together:
//! log₂ n − 1 dispatches (7 at 256²) for n ≥ 16, a pass a level below 16².

use super::glare_atlas::{AtlasSlot, GlareAtlas};
use super::kernels::{GpuKernels, Kernel};
use super::param_stage::ParamStage;
use super::params::GlareBake;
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

/// The last mip levels one dispatch makes together (8², 4², 2², 1²), from
/// the 16² level; as many storage textures as every adapter binds at once.
const TAIL_LEVELS: u32 = 4;

/// How a side-`n` PSF's mip levels after level 0 are dispatched: the
/// levels made one pass each (1 up to the returned count), and whether the
/// tail pass makes the last [`TAIL_LEVELS`].
fn mip_passes(n: u32) -> (u32, bool) {
    let levels = n.trailing_zeros() + 1;
    if n >= 1 << TAIL_LEVELS { (levels - 1 - TAIL_LEVELS, true) } else { (levels - 1, false) }
}

/// The uniform slots a side-`n` PSF's bake uses: level 0's (the peak pass
/// shares it), one a mip pass, one for the tail.
fn param_slots(n: u32) -> u64 {
    let (mips, tail) = mip_passes(n);
    1 + mips as u64 + u64::from(tail)
}

/// Uniform slots are this far apart (wgpu's default
/// `min_uniform_buffer_offset_alignment`).
const SLOT_BYTES: u64 = 256;

/// What one of the bake's bind groups binds besides the baker's own
/// buffers (the uniforms, the peaks, the scratch): the pass, the PSF's
/// first uniform slot, its samples, and its atlas page (texture and
/// scales) with the mip level written. Buffers and textures compare by
/// identity, so a grown page (a new texture) makes new groups.
#[derive(PartialEq, Eq, Hash)]
struct GroupKey {
    kernel: Kernel,
    slot: u64,
    level: u32,
    intensity: wgpu::Buffer,
    page: Option<(wgpu::Texture, wgpu::Buffer)>,
}

/// The most bind groups kept. A 256² PSF's bake takes seven and a 1024²'s
/// nine, each at its own uniform slots, so a frame's batch of 16 sources
/// bakes with 112: the cache holds a few such frames, and starts over
/// before a bake that would pass it, so that groups of replaced pages do
/// not keep them alive for long. (At 64 a batch of 16 cleared it every
/// frame and made all its groups anew: 44 % of the bake's recording.)
const MAX_GROUPS: usize = 1024;

/// The bake's pipelines and scratch buffers on one device.
pub struct GlareBaker {
    kernels: GpuKernels,
    params: wgpu::Buffer,
    params_slots: u64,
    peaks: wgpu::Buffer,
    peaks_len: u64,
    scratch: wgpu::Buffer,
    scratch_len: u64,
    /// Bind groups made before, for a bake of the same slots, samples and
    /// page (a frame's multi-scale PSFs all bind the same ones): a group
    /// and its texture views cost the CPU more than the dispatch.
    groups: HashMap<GroupKey, wgpu::BindGroup>,
    /// Bind groups made so far (kept ones reused are not counted).
    groups_made: u64,
}

impl GlareBaker {
    /// A baker on `kernels`' device (pipelines compiled on first use).
    pub fn new(kernels: &GpuKernels) -> Self {
        let mut baker = Self {
            kernels: kernels.clone(),
            params: kernels.buffer(16, wgpu::BufferUsages::UNIFORM, "windshield:glare_bake:params"),
            params_slots: 0,
            peaks: kernels.buffer(16, wgpu::BufferUsages::STORAGE, "windshield:glare_bake:peaks"),
            peaks_len: 0,
            scratch: kernels.buffer(16, wgpu::BufferUsages::STORAGE, "windshield:glare_bake:scratch"),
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

    fn reserve(&mut self, params_slots: u64, peaks: u64, scratch: u64) {
        if params_slots > self.params_slots || peaks > self.peaks_len || scratch > self.scratch_len {
            // The groups bind the buffers about to be replaced.
            self.groups.clear();
        }
        if params_slots > self.params_slots {
            self.params_slots = params_slots.next_power_of_two();
            self.params = self.kernels.buffer(
                (self.params_slots * SLOT_BYTES) as usize,
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                "windshield:glare_bake:params",
            );
        }
        if peaks > self.peaks_len {
            self.peaks_len = peaks.next_power_of_two();
            self.peaks = self.kernels.buffer(
                (4 * self.peaks_len) as usize,
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                "windshield:glare_bake:peaks",
            );
        }
        if scratch > self.scratch_len {
            self.scratch_len = scratch;
            self.scratch = self.kernels.buffer(
                (4 * scratch) as usize,
                wgpu::BufferUsages::STORAGE,
                "windshield:glare_bake:scratch",
            );
        }
    }

    /// Records the bake of every job into `encoder`, the passes'
    /// parameters through `stage` (submit with [`ParamStage::submit`] to
    /// run them). Refuses, before recording anything, a job whose side is not
    /// its slot's page's, whose samples overrun its buffer, or whose scale
    /// factor is not finite and ≥ 0.
    pub fn encode(
        &mut self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        atlas: &GlareAtlas,
        jobs: &[BakeJob<'_>],
    ) -> Result<GpuWork, String> {
        let mut slots_total = 0u64;
        let mut scratch = 0u64;
        for (i, j) in jobs.iter().enumerate() {
            let side =
                atlas.side(j.slot.page).ok_or_else(|| format!("glare bake: job {i}: no atlas page {}", j.slot.page))?;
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
            slots_total += param_slots(j.n);
            let texels: u64 = (0..=j.n.trailing_zeros()).map(|k| ((j.n >> k) as u64).pow(2)).sum();
            scratch = scratch.max(j.channels as u64 * texels);
        }
        if jobs.is_empty() {
            return Ok(GpuWork::default());
        }
        self.reserve(slots_total, jobs.len() as u64, scratch);
        // Every pass's parameters, one uniform slot each.
        let mut params = vec![0u8; (slots_total * SLOT_BYTES) as usize];
        let mut slot_of = Vec::with_capacity(jobs.len());
        let mut next = 0u64;
        for (i, j) in jobs.iter().enumerate() {
            let (mips, tail) = mip_passes(j.n);
            slot_of.push(next);
            let base = GlareBake {
                n: j.n,
                offset: j.offset,
                core_half_width: j.core_half_width,
                taper: u32::from(j.taper),
                layer: j.slot.layer,
                peak_index: i as u32,
                scale_per_peak: j.scale_per_peak,
                channels: j.channels,
                ..Default::default()
            };
            let mut write = |slot: u64, p: GlareBake| {
                let at = ((next + slot) * SLOT_BYTES) as usize;
                params[at..at + size_of::<GlareBake>()].copy_from_slice(bytemuck::bytes_of(&p));
            };
            write(0, base);
            // Each level's first texel in scratch: level 0's at 0, then
            // every level after the one above it.
            let mut dst = 0u32;
            for level in 1..=mips {
                let side = j.n >> level;
                let src = dst;
                dst += (side * 2) * (side * 2);
                write(level as u64, GlareBake { n: side, src, dst, ..base });
            }
            if tail {
                // The 16² level: the last one made by a pass of its own, or
                // level 0 itself at 16².
                write(1 + mips as u64, GlareBake { n: 1 << (TAIL_LEVELS - 1), src: dst, dst: 0, ..base });
            }
            next += param_slots(j.n);
        }
        stage.write(encoder, &self.params, 0, &params)?;
        encoder.clear_buffer(&self.peaks, 0, Some(4 * jobs.len() as u64));
        let uniform = |slot: u64| {
            wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.params,
                offset: slot * SLOT_BYTES,
                size: wgpu::BufferSize::new(size_of::<GlareBake>() as u64),
            })
        };
        let device = self.kernels.device();
        let groups = &mut self.groups;
        // Every group this bake may add (a job's peak pass and one a
        // uniform slot), counted before it adds them.
        if groups.len() + slots_total as usize + jobs.len() > MAX_GROUPS {
            groups.clear();
        }
        // Nothing clears the map from here on, so its growth is what was made.
        let kept = groups.len();
        let make = |pipeline: &wgpu::ComputePipeline, entries: &[wgpu::BindGroupEntry<'_>]| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("windshield:glare_bake"),
                layout: &pipeline.get_bind_group_layout(0),
                entries,
            })
        };
        let peak_pipeline = self.kernels.compute(Kernel::GlarePeak);
        let level0_pipeline = self.kernels.compute(Kernel::GlareLevel0);
        let mip_pipeline = self.kernels.compute(Kernel::GlareMip);
        let tail_pipeline = self.kernels.compute(Kernel::GlareMipTail);
        let (peaks, scratch) = (&self.peaks, &self.scratch);
        let mut dispatches = 0u32;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("windshield:glare_bake"),
            timestamp_writes: None,
        });
        for (i, j) in jobs.iter().enumerate() {
            let Some((_, scales, _)) = atlas.page(j.slot.page) else { continue };
            let Some(texture) = atlas.texture(j.slot.page) else { continue };
            let (mips, tail) = mip_passes(j.n);
            let view = |level: u32| {
                texture.create_view(&wgpu::TextureViewDescriptor {
                    label: Some("windshield:glare_bake:level"),
                    dimension: Some(wgpu::TextureViewDimension::D2Array),
                    base_mip_level: level,
                    mip_level_count: Some(1),
                    ..Default::default()
                })
            };
            let key = |kernel: Kernel, slot: u64, level: u32, page: bool| GroupKey {
                kernel,
                slot,
                level,
                intensity: j.intensity.clone(),
                page: page.then(|| (texture.clone(), scales.clone())),
            };
            let samples =
                || wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: j.intensity, offset: 0, size: None });
            let slot = slot_of[i];
            let g = groups
                .entry(key(Kernel::GlarePeak, slot, 0, false))
                .or_insert_with(|| {
                    make(
                        peak_pipeline,
                        &[
                            wgpu::BindGroupEntry { binding: 0, resource: uniform(slot) },
                            wgpu::BindGroupEntry { binding: 1, resource: samples() },
                            wgpu::BindGroupEntry { binding: 2, resource: peaks.as_entire_binding() },
                        ],
                    )
                })
                .clone();
            pass.set_pipeline(peak_pipeline);
            pass.set_bind_group(0, &g, &[]);
            pass.dispatch_workgroups(64, 1, 1);
            let g = groups
                .entry(key(Kernel::GlareLevel0, slot, 0, true))
                .or_insert_with(|| {
                    let level0 = view(0);
                    make(
                        level0_pipeline,
                        &[
                            wgpu::BindGroupEntry { binding: 3, resource: peaks.as_entire_binding() },
                            wgpu::BindGroupEntry { binding: 4, resource: scratch.as_entire_binding() },
                            wgpu::BindGroupEntry { binding: 5, resource: scales.as_entire_binding() },
                            wgpu::BindGroupEntry { binding: 6, resource: wgpu::BindingResource::TextureView(&level0) },
                            wgpu::BindGroupEntry { binding: 7, resource: samples() },
                            wgpu::BindGroupEntry { binding: 8, resource: uniform(slot) },
                        ],
                    )
                })
                .clone();
            pass.set_pipeline(level0_pipeline);
            pass.set_bind_group(0, &g, &[]);
            pass.dispatch_workgroups(j.n.div_ceil(16), j.n.div_ceil(16), 1);
            pass.set_pipeline(mip_pipeline);
            for level in 1..=mips {
                let side = j.n >> level;
                let g = groups
                    .entry(key(Kernel::GlareMip, slot, level, true))
                    .or_insert_with(|| {
                        let out = view(level);
                        make(
                            mip_pipeline,
                            &[
                                wgpu::BindGroupEntry { binding: 9, resource: uniform(slot + level as u64) },
                                wgpu::BindGroupEntry { binding: 10, resource: scratch.as_entire_binding() },
                                wgpu::BindGroupEntry {
                                    binding: 11,
                                    resource: wgpu::BindingResource::TextureView(&out),
                                },
                            ],
                        )
                    })
                    .clone();
                pass.set_bind_group(0, &g, &[]);
                pass.dispatch_workgroups(side.div_ceil(16), side.div_ceil(16), 1);
            }
            dispatches += 2 + mips;
            if tail {
                let g = groups
                    .entry(key(Kernel::GlareMipTail, slot, 1 + mips, true))
                    .or_insert_with(|| {
                        let outs: Vec<wgpu::TextureView> = (1 + mips..=mips + TAIL_LEVELS).map(view).collect();
                        let mut entries = vec![
                            wgpu::BindGroupEntry { binding: 12, resource: uniform(slot + 1 + mips as u64) },
                            wgpu::BindGroupEntry { binding: 13, resource: scratch.as_entire_binding() },
                        ];
                        entries.extend(outs.iter().zip(14..).map(|(out, binding)| wgpu::BindGroupEntry {
                            binding,
                            resource: wgpu::BindingResource::TextureView(out),
                        }));
                        make(tail_pipeline, &entries)
                    })
                    .clone();
                pass.set_pipeline(tail_pipeline);
                pass.set_bind_group(0, &g, &[]);
                pass.dispatch_workgroups(1, 1, 1);
                dispatches += 1;
            }
        }
        drop(pass);
        self.groups_made += (self.groups.len() - kept) as u64;
        Ok(GpuWork { readbacks: 0, upload_bytes: params.len() as u64, dispatches })
    }
}
