//! [`GlareViewPass`]: one view's per-source glare, drawn from the
//! [`GlareAtlas`] by one instanced draw per atlas page (one page per PSF
//! side: a scene at one quality setting draws once) and added into the
//! HDR target.
//!
//! Per frame the CPU writes the view's uniform (80 bytes) and its
//! instances (48 bytes a source) where they changed, and nothing else: the
//! PSFs' texels and brightness are already in the atlas. Nothing is read
//! back.

use super::glare_atlas::GlareAtlas;
use super::kernels::GpuKernels;
use super::params::{GlareInstance, GlareView};
use super::work::GpuWork;
use std::ops::Range;

/// The glare of one view, ready to record.
pub struct GlareViewPass {
    kernels: GpuKernels,
    pipeline: wgpu::RenderPipeline,
    format: wgpu::TextureFormat,
    sampler: wgpu::Sampler,
    uniform: wgpu::Buffer,
    instances: wgpu::Buffer,
    /// Instances the buffer holds.
    capacity: usize,
    /// Per atlas page: the generation and instance capacity it was made
    /// for, and its bind group.
    groups: Vec<Option<(u64, usize, wgpu::BindGroup)>>,
    /// What the next encode draws: (page, instances).
    draws: Vec<(usize, Range<u32>)>,
    /// What the buffers hold: a frame that changes nothing writes nothing.
    written: Option<(GlareView, Vec<GlareInstance>)>,
}

impl GlareViewPass {
    /// A view's pass writing into `format` (the view's HDR target).
    pub fn new(kernels: &GpuKernels, format: wgpu::TextureFormat) -> Result<Self, String> {
        let pipeline = kernels.glare_quads(format)?;
        let device = kernels.device();
        // Trilinear, clamped: each level is the 2×2 mean of the one above,
        // so a PSF drawn small keeps the light of streaks thinner than a
        // pixel.
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("windshield:glare_pass:sampler"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let uniform = kernels.buffer(
            size_of::<GlareView>(),
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            "windshield:glare_pass:view",
        );
        let capacity = 16;
        let instances = Self::instance_buffer(kernels, capacity);
        Ok(Self {
            kernels: kernels.clone(),
            pipeline,
            format,
            sampler,
            uniform,
            instances,
            capacity,
            groups: Vec::new(),
            draws: Vec::new(),
            written: None,
        })
    }

    fn instance_buffer(kernels: &GpuKernels, capacity: usize) -> wgpu::Buffer {
        kernels.buffer(
            capacity * size_of::<GlareInstance>(),
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            "windshield:glare_pass:instances",
        )
    }

    /// The target format its pipeline writes.
    pub fn target_format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Instances the next [`GlareViewPass::encode`] draws.
    pub fn instance_count(&self) -> u32 {
        self.draws.iter().map(|(_, r)| r.len() as u32).sum()
    }

    /// Draw calls the next [`GlareViewPass::encode`] records (0: it records
    /// no pass at all).
    pub fn draw_count(&self) -> usize {
        self.draws.len()
    }

    /// Writes this frame's view and instances: `instances` pairs each
    /// quad with its atlas page (any order: they are grouped by page
    /// here, stable within a page). Instances of a page the atlas does not
    /// have are dropped. Returns the bytes written: none when the view and
    /// the instances are those of the last frame (a static scene).
    pub fn prepare(
        &mut self,
        queue: &wgpu::Queue,
        atlas: &GlareAtlas,
        view: &GlareView,
        instances: &[(usize, GlareInstance)],
    ) -> GpuWork {
        self.draws.clear();
        let mut sorted: Vec<(usize, GlareInstance)> =
            instances.iter().copied().filter(|(page, _)| atlas.page(*page).is_some()).collect();
        sorted.sort_by_key(|(page, _)| *page);
        if sorted.is_empty() {
            return GpuWork::default();
        }
        if sorted.len() > self.capacity {
            self.capacity = sorted.len().next_power_of_two();
            self.instances = Self::instance_buffer(&self.kernels, self.capacity);
            self.written = None;
        }
        let mut start = 0;
        while start < sorted.len() {
            let page = sorted[start].0;
            let end = start + sorted[start..].iter().take_while(|(p, _)| *p == page).count();
            self.draws.push((page, start as u32..end as u32));
            start = end;
        }
        for &(page, _) in &self.draws {
            let Some((texture, scales, generation)) = atlas.page(page) else { continue };
            if self.groups.len() <= page {
                self.groups.resize_with(page + 1, || None);
            }
            let current = matches!(&self.groups[page], Some((g, c, _)) if *g == generation && *c == self.capacity);
            if !current {
                let group = self.kernels.device().create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("windshield:glare_pass:group"),
                    layout: &self.pipeline.get_bind_group_layout(0),
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: self.instances.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: scales.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(texture) },
                        wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                    ],
                });
                self.groups[page] = Some((generation, self.capacity, group));
            }
        }
        let data: Vec<GlareInstance> = sorted.into_iter().map(|(_, g)| g).collect();
        let mut uploaded = 0;
        let (last_view, last_data) = match &self.written {
            Some((v, d)) => (Some(v), Some(d)),
            None => (None, None),
        };
        if last_data != Some(&data) {
            let bytes: &[u8] = bytemuck::cast_slice(&data);
            queue.write_buffer(&self.instances, 0, bytes);
            uploaded += bytes.len();
        }
        if last_view != Some(view) {
            queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(view));
            uploaded += size_of::<GlareView>();
        }
        self.written = Some((*view, data));
        GpuWork { readbacks: 0, upload_bytes: uploaded as u64, dispatches: 0 }
    }

    /// Records the glare into `target` (`LoadOp::Load`: the frame is kept)
    /// within `viewport` (x, y, width, height in texels; `None`: the whole
    /// target). Records nothing when there is nothing to draw.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        viewport: Option<[f32; 4]>,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        if self.draws.is_empty() {
            return;
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("windshield:glare_pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        if let Some([x, y, w, h]) = viewport {
            pass.set_viewport(x, y, w, h, 0.0, 1.0);
        }
        pass.set_pipeline(&self.pipeline);
        for (page, range) in &self.draws {
            let Some(Some((_, _, group))) = self.groups.get(*page) else { continue };
            pass.set_bind_group(0, group, &[]);
            pass.draw(0..6, range.clone());
        }
    }
}
