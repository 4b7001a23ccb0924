//! The windshield-wide mask on the GPU (`residue_mask.wgsl`): the texels of
//! a frame's changed rectangles evaluated from the wiper state in one
//! dispatch, straight into the mask's `R32Float` storage texture, as the
//! optics crate's `TextureLayout` describes them (its `amplitude_at` is the
//! reference; `tests/gpu_kernels/residue_mask.rs` holds the two together).
//!
//! What crosses the bus, and when:
//! - each blade's profile filtered at the texel footprint (26 and 22 KB
//!   for the default pair on the default 1024 × 512 mask), when the blades
//!   or the mask's size change;
//! - each wiper's chatter cells (two numbers a 1.5° cell: 1 080 and 952
//!   bytes for the default pair), when a stroke starts or ends;
//! - [`ResidueMaskParams`] (288 bytes) and 16 bytes a rectangle on every
//!   frame that changes texels: where the stroke in progress has reached,
//!   and the runs of swept tiles.
//!
//! Against the CPU's texels this is the whole of it: in the night drive at
//! its defaults the CPU-made mask uploaded 151 KB a frame (docs/SPEED.md).

use super::kernels::{GpuKernels, Kernel};
use super::residue::MAX_WIPERS;
use super::work::GpuWork;
use bytemuck::{Pod, Zeroable};
use std::sync::Arc;
use windshield_optics::wiper::texture_layout::{TextureLayout, TexturePass, TextureWiper};

/// Rectangles one dispatch evaluates (workgroup z; a frame's swept tiles
/// are tens); more are merged into their bounding rectangle (the
/// evaluation is a function of the state alone, so texels evaluated again
/// keep their value).
pub const MAX_MASK_RECTS: usize = 4096;

/// One wiper's numbers, as `residue_mask.wgsl`'s `MaskWiper`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MaskWiper {
    pub pivot_m: [f32; 2],
    pub park_angle_rad: f32,
    pub sweep_rad: f32,
    pub profile_start_m: f32,
    pub profile_end_m: f32,
    pub profile_per_m: f32,
    pub profile_offset: u32,
    pub profile_len: u32,
    pub cells_per_fraction: f32,
    pub cells: u32,
    pub coef_offset: u32,
    pub has_pass: u32,
    pub outward: u32,
    pub reached: f32,
    pub _pad0: u32,
}

/// A rectangle of texels: its first texel and its size.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct MaskRect {
    pub origin: [u32; 2],
    pub size: [u32; 2],
}

/// A dispatch's uniform, as `residue_mask.wgsl`'s `ResidueMaskParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ResidueMaskParams {
    pub pitch_m: [f32; 2],
    pub glass_height_m: f32,
    pub wipers: u32,
    pub rects: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
    pub wiper: [MaskWiper; MAX_WIPERS],
}

/// The tables on the GPU and the layout they were written from.
struct Tables {
    profiles: wgpu::Buffer,
    coefs: wgpu::Buffer,
    from: Arc<TextureLayout>,
}

/// The mask pass on one device: its uniform, the tables last written, and
/// the bind group of the last texture written (made again only for a new
/// texture or new tables: a bind group costs a descriptor set).
pub struct GpuResidueMask {
    kernels: GpuKernels,
    params: wgpu::Buffer,
    tables: Option<Tables>,
    bound: Option<(wgpu::Texture, wgpu::BindGroup)>,
    /// The frame's rectangles (16 bytes each), grown as needed.
    rects: wgpu::Buffer,
    /// The workgroups of the dispatch [`GpuResidueMask::prepare`] readied
    /// and [`GpuResidueMask::record`] has not recorded yet.
    ready: Option<[u32; 3]>,
}

impl GpuResidueMask {
    /// The pass on `kernels`' device (its pipeline compiled on first use).
    pub fn new(kernels: &GpuKernels) -> Self {
        let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let params = kernels.buffer(size_of::<ResidueMaskParams>(), usage, "windshield:residue_mask:params");
        let rects = Self::rect_buffer(kernels, 64);
        Self { kernels: kernels.clone(), params, tables: None, bound: None, rects, ready: None }
    }

    fn rect_buffer(kernels: &GpuKernels, rects: usize) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        kernels.buffer(rects * size_of::<MaskRect>(), usage, "windshield:residue_mask:rects")
    }

    /// Records the evaluation of `rects` (`[x0, y0, x1, y1)` texels) of
    /// `layout`'s texture, with the stroke in progress at `pass` (for a
    /// layout made earlier in the same stroke), into `target`, an `R32Float`
    /// texture of the layout's size made with `STORAGE_BINDING`. The tables are written
    /// where they differ from the last layout's. Refused, with nothing
    /// recorded, for more wipers than the pass holds or rectangles outside
    /// the texture.
    pub fn encode(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        layout: &Arc<TextureLayout>,
        pass: Option<TexturePass>,
        rects: &[[u32; 4]],
        target: &wgpu::Texture,
    ) -> Result<GpuWork, String> {
        let work = self.prepare(queue, layout, pass, rects, target)?;
        self.record(encoder);
        Ok(work)
    }

    /// Records the dispatch [`GpuResidueMask::prepare`] readied, if any,
    /// into `encoder` (a frame's, submitted after the queue writes that
    /// prepare made): one compute pass, one dispatch.
    pub fn record(&mut self, encoder: &mut wgpu::CommandEncoder) {
        let (Some(groups), Some((_, group))) = (self.ready.take(), &self.bound) else { return };
        let mut compute = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("windshield:residue_mask"),
            timestamp_writes: None,
        });
        compute.set_pipeline(self.kernels.compute(Kernel::ResidueMask));
        compute.set_bind_group(0, group, &[]);
        compute.dispatch_workgroups(groups[0], groups[1], groups[2]);
    }

    /// [`GpuResidueMask::encode`]'s writes, bind group and checks, the
    /// dispatch left for [`GpuResidueMask::record`]: every wgpu call that
    /// could fail validation is made here, after the checks that keep it
    /// from failing. A second prepare before the record replaces the first.
    pub fn prepare(
        &mut self,
        queue: &wgpu::Queue,
        layout: &Arc<TextureLayout>,
        pass: Option<TexturePass>,
        rects: &[[u32; 4]],
        target: &wgpu::Texture,
    ) -> Result<GpuWork, String> {
        self.ready = None;
        if layout.wipers.len() > MAX_WIPERS {
            return Err(format!("{} wipers: the GPU mask holds at most {MAX_WIPERS}", layout.wipers.len()));
        }
        let (w, h) = (layout.width as u32, layout.height as u32);
        if let Some(r) = rects.iter().find(|r| !(r[0] < r[2] && r[1] < r[3] && r[2] <= w && r[3] <= h)) {
            return Err(format!("mask rectangle {r:?} is empty or outside the {w}×{h} texture"));
        }
        if rects.is_empty() {
            return Ok(GpuWork::default());
        }
        let mut work = self.write_tables(queue, layout);
        let merged;
        let rects = if rects.len() > MAX_MASK_RECTS {
            let fold = |f: fn(u32, u32) -> u32, i: usize| rects.iter().map(|r| r[i]).reduce(f).unwrap_or(0);
            merged = [[fold(u32::min, 0), fold(u32::min, 1), fold(u32::max, 2), fold(u32::max, 3)]];
            &merged[..]
        } else {
            rects
        };
        let params = self.params_for(layout, pass, rects.len());
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let list: Vec<MaskRect> =
            rects.iter().map(|r| MaskRect { origin: [r[0], r[1]], size: [r[2] - r[0], r[3] - r[1]] }).collect();
        let bytes: &[u8] = bytemuck::cast_slice(&list);
        if self.rects.size() < bytes.len() as u64 {
            self.rects = Self::rect_buffer(&self.kernels, list.len().next_power_of_two());
            self.bound = None; // it bound the old buffer
        }
        queue.write_buffer(&self.rects, 0, bytes);
        work.upload_bytes += (size_of::<ResidueMaskParams>() + bytes.len()) as u64;
        let Some(tables) = &self.tables else { return Err("mask tables missing".into()) };
        let pipeline = self.kernels.compute(Kernel::ResidueMask);
        if self.bound.as_ref().is_none_or(|(texture, _)| texture != target) {
            let view = target.create_view(&Default::default());
            let group = self.kernels.device().create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("windshield:residue_mask"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: tables.profiles.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: tables.coefs.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) },
                    wgpu::BindGroupEntry { binding: 4, resource: self.rects.as_entire_binding() },
                ],
            });
            self.bound = Some((target.clone(), group));
        }
        let widest = rects.iter().map(|r| r[2] - r[0]).max().unwrap_or(0);
        let tallest = rects.iter().map(|r| r[3] - r[1]).max().unwrap_or(0);
        self.ready = Some([widest.div_ceil(8), tallest.div_ceil(8), rects.len() as u32]);
        work.dispatches += 1;
        Ok(work)
    }

    /// The uniform for `rects` rectangles of `layout`,
    /// the tables' offsets those [`GpuResidueMask::write_tables`] used.
    fn params_for(&self, layout: &TextureLayout, pass: Option<TexturePass>, rects: usize) -> ResidueMaskParams {
        let mut params = ResidueMaskParams {
            pitch_m: [
                (layout.glass_size_m[0] / layout.width as f64) as f32,
                (layout.glass_size_m[1] / layout.height as f64) as f32,
            ],
            glass_height_m: layout.glass_size_m[1] as f32,
            wipers: layout.wipers.len() as u32,
            rects: rects as u32,
            ..Default::default()
        };
        let (mut profile_offset, mut coef_offset) = (0u32, 0u32);
        for (slot, w) in params.wiper.iter_mut().zip(&layout.wipers) {
            *slot = MaskWiper {
                pivot_m: w.arm.pivot_m.map(|v| v as f32),
                park_angle_rad: w.arm.park_angle_rad as f32,
                sweep_rad: w.arm.sweep_rad as f32,
                profile_start_m: w.profile.start_m() as f32,
                profile_end_m: w.profile.end_m() as f32,
                profile_per_m: (1.0 / w.profile.step_m()) as f32,
                profile_offset,
                profile_len: w.profile.values().len() as u32,
                cells_per_fraction: w.cells_per_fraction as f32,
                cells: w.cells as u32,
                coef_offset,
                has_pass: pass.is_some() as u32,
                outward: pass.is_some_and(|p| p.outward) as u32,
                reached: pass.map_or(0.0, |p| p.reached as f32),
                _pad0: 0,
            };
            profile_offset += w.profile.values().len() as u32;
            coef_offset += w.coef.len() as u32;
        }
        params
    }

    /// Writes the profiles and the chatter cells where they differ from
    /// those on the GPU (the profiles change with the blades or the mask's
    /// size, the cells when a stroke starts or ends).
    fn write_tables(&mut self, queue: &wgpu::Queue, layout: &Arc<TextureLayout>) -> GpuWork {
        let mut work = GpuWork::default();
        if self.tables.as_ref().is_some_and(|t| Arc::ptr_eq(&t.from, layout)) {
            return work;
        }
        let profiles: Vec<f32> = layout.wipers.iter().flat_map(|w| w.profile.values().iter().copied()).collect();
        let coefs: Vec<[f32; 2]> =
            layout.wipers.iter().flat_map(|w| w.coef.iter().map(|c| c.map(|v| v as f32))).collect();
        let (profile_bytes, coef_bytes): (&[u8], &[u8]) =
            (bytemuck::cast_slice(&profiles), bytemuck::cast_slice(&coefs));
        let same = |a: &TextureLayout, f: fn(&TextureWiper, &TextureWiper) -> bool| {
            a.wipers.len() == layout.wipers.len() && a.wipers.iter().zip(&layout.wipers).all(|(x, y)| f(x, y))
        };
        let fits = |buffer: &wgpu::Buffer, bytes: &[u8]| buffer.size() as usize >= bytes.len();
        match &mut self.tables {
            Some(t) if fits(&t.profiles, profile_bytes) && fits(&t.coefs, coef_bytes) => {
                if !same(&t.from, |x, y| x.profile == y.profile) {
                    queue.write_buffer(&t.profiles, 0, profile_bytes);
                    work.upload_bytes += profile_bytes.len() as u64;
                }
                if !same(&t.from, |x, y| x.coef == y.coef) {
                    queue.write_buffer(&t.coefs, 0, coef_bytes);
                    work.upload_bytes += coef_bytes.len() as u64;
                }
                t.from = layout.clone();
            }
            _ => {
                let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
                let make = |bytes: &[u8], label| {
                    let buffer = self.kernels.buffer(bytes.len().max(16), storage, label);
                    queue.write_buffer(&buffer, 0, bytes);
                    buffer
                };
                let profiles = make(profile_bytes, "windshield:residue_mask:profiles");
                let coefs = make(coef_bytes, "windshield:residue_mask:coefs");
                work.upload_bytes += (profile_bytes.len() + coef_bytes.len()) as u64;
                self.tables = Some(Tables { profiles, coefs, from: layout.clone() });
                self.bound = None; // it bound the old buffers
            }
        }
        work
    }
}
