//! Convolution glare on the GPU: the HDR frame convolved with one glare
//! kernel by FFT (`convolution.wgsl` and the transforms of
//! [`super::fft`]). [`GlareConvolver`] runs on any `wgpu::Device` and
//! records into any encoder: the plugin's `Core3d` system records it into
//! Bevy's frame, the parity tests into their own and read the f32 result
//! back ([`GlareConvolver::read_result_blocking`]).
//!
//! Conventions: grid cell (x, y) is texel block (x·s … x·s + s − 1, y·s …)
//! of the viewport, rows top to bottom as in the texture; the kernel is
//! given in wrap-around order (offset (dx, dy) at `((dy mod N)·N + dx mod N)`),
//! its three channels summing to the fraction of a cell's light spread
//! into the others. The result is the circular convolution, so N must
//! exceed the view's cells plus the kernel's radius ([`plan_grid`]).

use super::fft::{GpuFft2, MAX_N};
use super::kernels::{GpuKernels, Kernel};
use super::params::ConvParams;
use super::readback::{f32s, read_back};
use super::timestamps::{ConvolutionPass, Timestamps};
use super::work::GpuWork;

/// Smallest FFT side planned.
pub const MIN_N: usize = 64;

/// The grid a view is convolved on: FFT side `n` and `downsample` texels
/// per cell along each axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvolutionGrid {
    /// FFT side (power of two, [`MIN_N`] … `max_n`).
    pub n: usize,
    /// Texels per cell along each axis (a power of two).
    pub downsample: u32,
    /// Cells the view covers, (ceil(w/s), ceil(h/s)).
    pub cells: [u32; 2],
}

/// The finest grid for a `view` of (w, h) texels and a kernel reaching
/// `kernel_radius_texels` that fits `max_n` without wrap-around (a cell's
/// glare must not reach the opposite edge: N ≥ cells + radius + 1). The
/// coarsest tried is 16 texels a cell; past that the kernel is cut.
pub fn plan_grid(view: [u32; 2], kernel_radius_texels: f32, max_n: usize) -> ConvolutionGrid {
    let max_n = max_n.clamp(MIN_N, MAX_N);
    let radius = if kernel_radius_texels.is_finite() { kernel_radius_texels.max(0.0) } else { 0.0 };
    let mut s = 1u32;
    loop {
        let cells = [view[0].max(1).div_ceil(s), view[1].max(1).div_ceil(s)];
        let r = (radius / s as f32).ceil() as usize;
        let need = (cells[0].max(cells[1]) as usize + r + 1).max(2 * r + 2);
        let n = need.next_power_of_two().max(MIN_N);
        if n <= max_n || s >= 16 {
            return ConvolutionGrid { n: n.min(max_n), downsample: s, cells };
        }
        s *= 2;
    }
}

/// What the per-frame uniform (`ConvParams`) carries besides the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvolutionParams {
    /// Viewport origin in target texels.
    pub origin: [u32; 2],
    /// Viewport size in texels.
    pub view: [u32; 2],
    /// Luminance (HDR units, Rec.709 weights) below which a cell makes no glare.
    pub threshold: f32,
    /// Most glare added to one texel (e.g. the f16 target's headroom);
    /// inputs are read up to f16's largest finite value.
    pub max_value: f32,
}

impl ConvolutionParams {
    fn uniform(&self, grid: &ConvolutionGrid) -> ConvParams {
        let n = grid.n as u32;
        ConvParams {
            n,
            downsample: grid.downsample,
            width: grid.cells[0],
            height: grid.cells[1],
            origin_x: self.origin[0],
            origin_y: self.origin[1],
            view_w: self.view[0],
            view_h: self.view[1],
            threshold: self.threshold,
            max_value: self.max_value,
            inv_n2: (1.0 / (n as f64 * n as f64)) as f32,
            _pad0: 0.0,
        }
    }
}

/// GPU time of the convolution's stages, seconds (timestamp queries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConvolutionTimes {
    /// HDR texels into the two fields.
    pub bright_s: f64,
    /// Both forward transforms.
    pub forward_fft_s: f64,
    /// Spectrum × kernel spectrum.
    pub multiply_s: f64,
    /// Both transforms back.
    pub inverse_fft_s: f64,
    /// The additive fullscreen pass.
    pub composite_s: f64,
}

impl ConvolutionTimes {
    /// All stages, seconds.
    pub fn total_s(&self) -> f64 {
        self.bright_s + self.forward_fft_s + self.multiply_s + self.inverse_fft_s + self.composite_s
    }
}

/// One view's convolution: pipelines, the two image fields and the two
/// kernel fields with their transforms.
pub struct GlareConvolver {
    kernels: GpuKernels,
    grid: ConvolutionGrid,
    image: [GpuFft2; 2],
    kernel: [GpuFft2; 2],
    params: wgpu::Buffer,
    bright_pipeline: wgpu::ComputePipeline,
    multiply_pipeline: wgpu::ComputePipeline,
    composite_pipeline: wgpu::RenderPipeline,
    multiply_groups: [wgpu::BindGroup; 2],
    composite_group: wgpu::BindGroup,
    target_format: wgpu::TextureFormat,
    timer: Option<Timestamps>,
}

impl GlareConvolver {
    /// Plans the convolution on `grid` for a target of `target_format`
    /// (filterable float, e.g. Bevy's Rgba16Float HDR target), with the
    /// shared pipelines of `kernels` (a new grid compiles no shader).
    pub fn new(
        kernels: &GpuKernels,
        grid: ConvolutionGrid,
        target_format: wgpu::TextureFormat,
    ) -> Result<Self, String> {
        let n = grid.n;
        if !(MIN_N..=MAX_N).contains(&n) || !n.is_power_of_two() {
            return Err(format!("grid n = {n} is invalid: must be a power of two between {MIN_N} and {MAX_N}"));
        }
        if !(1..=16).contains(&grid.downsample) || grid.cells.iter().any(|c| *c == 0 || *c as usize >= n) {
            return Err(format!("grid {grid:?} is invalid: 1-16 texels a cell, 1 to n - 1 cells a side"));
        }
        let fft = || GpuFft2::new_resident(kernels, n);
        let image = [fft()?, fft()?];
        let kernel = [fft()?, fft()?];
        let params = kernels.buffer(
            std::mem::size_of::<ConvParams>(),
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            "windshield:convolution:params",
        );
        let bright_pipeline = kernels.compute(Kernel::ConvolutionBright).clone();
        let multiply_pipeline = kernels.compute(Kernel::ConvolutionMultiply).clone();
        let composite_pipeline = kernels.composite(target_format)?;
        let multiply_layout = multiply_pipeline.get_bind_group_layout(0);
        let multiply_groups = [0, 1].map(|c| {
            kernels.bind_buffers(
                &multiply_layout,
                "windshield:convolution:multiply",
                &[(0, image[c].data()), (1, kernel[c].data()), (2, &params)],
            )
        });
        let composite_group = kernels.bind_buffers(
            &composite_pipeline.get_bind_group_layout(0),
            "windshield:convolution:composite",
            &[(0, image[0].data()), (1, image[1].data()), (2, &params)],
        );
        Ok(Self {
            kernels: kernels.clone(),
            grid,
            image,
            kernel,
            params,
            bright_pipeline,
            multiply_pipeline,
            composite_pipeline,
            multiply_groups,
            composite_group,
            target_format,
            timer: None,
        })
    }

    /// The grid it was planned for.
    pub fn grid(&self) -> ConvolutionGrid {
        self.grid
    }

    /// The target format its composite pipeline writes.
    pub fn target_format(&self) -> wgpu::TextureFormat {
        self.target_format
    }

    /// Uploads a kernel (`[R + iG, B + i0]` per cell, wrap-around order,
    /// N² each) and records its transforms into `encoder`.
    pub fn set_kernel(
        &self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        kernel: &[Vec<[f32; 2]>; 2],
    ) -> Result<(), String> {
        let n2 = self.grid.n * self.grid.n;
        for (c, k) in kernel.iter().enumerate() {
            if k.len() != n2 {
                return Err(format!("kernel channel {c} has {} cells, expected {n2}", k.len()));
            }
            if let Some(i) = k.iter().position(|z| !(z[0].is_finite() && z[1].is_finite())) {
                return Err(format!("kernel channel {c} cell {i} is not finite"));
            }
            queue.write_buffer(self.kernel[c].data(), 0, bytemuck::cast_slice(k));
        }
        encoder.push_debug_group("windshield:convolution:kernel_spectrum");
        for fft in &self.kernel {
            fft.encode(encoder);
        }
        encoder.pop_debug_group();
        Ok(())
    }

    /// What [`GlareConvolver::set_kernel`] asks: the kernel's bytes and
    /// its transforms' dispatches.
    pub fn kernel_work(&self) -> GpuWork {
        let n2 = self.grid.n * self.grid.n;
        GpuWork {
            readbacks: 0,
            upload_bytes: (self.kernel.len() * n2 * 8) as u64,
            dispatches: self.kernel.iter().map(GpuFft2::dispatches).sum(),
        }
    }

    /// What one frame asks: the uniform of [`GlareConvolver::set_params`]
    /// and the dispatches of [`GlareConvolver::encode`] (the bright pass,
    /// the forward and back transforms, the products; the composite is a
    /// draw).
    pub fn frame_work(&self) -> GpuWork {
        let transforms: u32 = self.image.iter().map(GpuFft2::dispatches).sum();
        GpuWork {
            readbacks: 0,
            upload_bytes: std::mem::size_of::<ConvParams>() as u64,
            dispatches: 1 + 2 * transforms + self.multiply_groups.len() as u32,
        }
    }

    /// Writes the per-frame uniform.
    pub fn set_params(&self, queue: &wgpu::Queue, params: &ConvolutionParams) {
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params.uniform(&self.grid)));
    }

    /// Times every stage with GPU timestamps from now on, where the device
    /// has `Features::TIMESTAMP_QUERY`; returns whether it has.
    pub fn enable_timestamps(&mut self, queue: &wgpu::Queue) -> bool {
        let device = self.kernels.device();
        self.timer = Timestamps::new(device, queue, ConvolutionPass::PAIRS, "windshield:convolution:timestamps");
        self.timer.is_some()
    }

    /// Records the whole convolution: reads `hdr` (the view's HDR texels),
    /// adds the glare into `target` (a view of the same texture or another
    /// of `target_format`; `LoadOp::Load`, so the frame is kept).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, hdr: &wgpu::TextureView, target: &wgpu::TextureView) {
        let ts = |pass: ConvolutionPass| self.timer.as_ref().map(|t| t.compute_writes(pass.pair()));
        let bright_group = self.kernels.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("windshield:convolution:bright"),
            layout: &self.bright_pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(hdr) },
                wgpu::BindGroupEntry { binding: 1, resource: self.image[0].data().as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.image[1].data().as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: self.params.as_entire_binding() },
            ],
        });
        let groups = (self.grid.n as u32).div_ceil(16);
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("windshield:convolution:bright_pass"),
                timestamp_writes: ts(ConvolutionPass::Bright),
            });
            pass.set_pipeline(&self.bright_pipeline);
            pass.set_bind_group(0, &bright_group, &[]);
            pass.dispatch_workgroups(groups, groups, 1);
        }
        let timer = self.timer.as_ref();
        for (i, fft) in self.image.iter().enumerate() {
            fft.encode_batch(encoder, timer.map(|t| (t, ConvolutionPass::Forward(i as u32).pair())), 1);
        }
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("windshield:convolution:multiply_pass"),
                timestamp_writes: ts(ConvolutionPass::Multiply),
            });
            pass.set_pipeline(&self.multiply_pipeline);
            for group in &self.multiply_groups {
                pass.set_bind_group(0, group, &[]);
                pass.dispatch_workgroups(groups, groups, 1);
            }
        }
        for (i, fft) in self.image.iter().enumerate() {
            fft.encode_batch(encoder, timer.map(|t| (t, ConvolutionPass::Back(i as u32).pair())), 1);
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("windshield:convolution:composite_pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: timer.map(|t| t.render_writes(ConvolutionPass::Composite.pair())),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.composite_pipeline);
            pass.set_bind_group(0, &self.composite_group, &[]);
            pass.draw(0..3, 0..1);
        }
        if let Some(t) = &self.timer {
            t.resolve(encoder);
        }
    }

    /// The stage times of the last submitted [`GlareConvolver::encode`],
    /// blocking until the GPU has finished it (benchmarks and tests).
    pub fn read_times_blocking(&self) -> Result<Option<ConvolutionTimes>, String> {
        let Some(t) = &self.timer else { return Ok(None) };
        let span = t.pair_spans_blocking(self.kernels.device())?;
        let at = |p: ConvolutionPass| span.get(p.pair() as usize).copied().unwrap_or(0.0);
        // A transform's rows and columns are two neighbouring pairs.
        let fft = |p: ConvolutionPass| at(p) + span.get(p.pair() as usize + 1).copied().unwrap_or(0.0);
        use ConvolutionPass as P;
        Ok(Some(ConvolutionTimes {
            bright_s: at(P::Bright),
            forward_fft_s: fft(P::Forward(0)) + fft(P::Forward(1)),
            multiply_s: at(P::Multiply),
            inverse_fft_s: fft(P::Back(0)) + fft(P::Back(1)),
            composite_s: at(P::Composite),
        }))
    }

    /// The convolved grid as linear RGB per cell (row-major, `cells` wide
    /// and high), f32 as the GPU holds it before the composite: blocks until
    /// the submitted work is done (tests).
    pub fn read_result_blocking(&self, queue: &wgpu::Queue) -> Result<Vec<[f32; 3]>, String> {
        let device = self.kernels.device();
        let n = self.grid.n;
        let bytes = (n * n * 8) as u64;
        let staging: Vec<wgpu::Buffer> = (0..2)
            .map(|_| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("windshield:convolution:result_readback"),
                    size: bytes,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            })
            .collect();
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("windshield:convolution:result_readback"),
        });
        for (fft, buffer) in self.image.iter().zip(&staging) {
            encoder.copy_buffer_to_buffer(fft.data(), 0, buffer, 0, bytes);
        }
        queue.submit([encoder.finish()]);
        let fields: Vec<Vec<f32>> =
            staging.iter().map(|b| read_back(device, b).map(|raw| f32s(&raw))).collect::<Result<_, _>>()?;
        let scale = 1.0 / (n as f64 * n as f64);
        let [w, h] = self.grid.cells.map(|c| c as usize);
        Ok((0..w * h)
            .map(|i| {
                let k = (i / w) * n + i % w;
                let v = |x: f32| (x as f64 * scale) as f32;
                [v(fields[0][2 * k]), v(-fields[0][2 * k + 1]), v(fields[1][2 * k])]
            })
            .collect())
    }
}
