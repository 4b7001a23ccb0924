//! A 2-D FFT on the GPU: WGSL radix-2 Stockham passes over rows then
//! columns (`fft.wgsl`; `fft_global.wgsl` for N beyond workgroup memory),
//! twiddles from an f64 table uploaded once.
//!
//! [`GpuFft2`] runs on any `wgpu::Device` (Bevy's `RenderDevice` wraps
//! one). Conventions as the optics crate's `fft2`: forward `e^{−2πi kn/N}`,
//! unnormalised, natural order, row-major, `vec2<f32>` per sample.

use super::kernels::{GpuKernels, Kernel};
use super::params::{FftParams, StageParams};
use super::readback::read_back;
use super::timestamps::Timestamps;
use wgpu::util::DeviceExt;

/// Largest N the workgroup-memory kernel holds (2 × N × 8 bytes ≤ 16 KiB,
/// WebGPU's guaranteed `maxComputeWorkgroupStorageSize`).
pub const MAX_WORKGROUP_N: usize = 1024;
/// Most transforms one plan batches (a frame's PSFs, or their sub-patches):
/// a dispatch spans the batch along one axis, and WebGPU guarantees 65 535
/// workgroups a dimension (`maxComputeWorkgroupsPerDimension`). The
/// device's largest storage binding usually binds fewer.
pub const MAX_BATCH: usize = 65_535;
/// Largest N planned: above [`MAX_WORKGROUP_N`] every radix-2 stage is
/// its own dispatch over global memory (2 log2 N dispatches, ping-pong).
pub const MAX_N: usize = 2048;

/// `exp(−2πi·m/N)` for m in 0 … N/2 − 1, computed in f64, rounded once.
pub fn twiddles(n: usize) -> Vec<[f32; 2]> {
    (0..n / 2)
        .map(|m| {
            let a = -2.0 * std::f64::consts::PI * m as f64 / n as f64;
            [a.cos() as f32, a.sin() as f32]
        })
        .collect()
}

/// How the lines are transformed.
enum Lines {
    /// One workgroup per line, all stages in workgroup memory.
    Workgroup { pipeline: wgpu::ComputePipeline, rows: wgpu::BindGroup, columns: wgpu::BindGroup },
    /// One dispatch per stage over every line; 2·log2 N stages (even), so
    /// the result ends in the data buffer. Kept alive: the scratch buffer.
    Global { pipeline: wgpu::ComputePipeline, stages: Vec<wgpu::BindGroup>, _scratch: wgpu::Buffer },
}

/// A planned N×N GPU FFT with its buffers: `batch` transforms side by
/// side (transform b at samples b·N² …), done by the same dispatches.
pub struct GpuFft2 {
    kernels: GpuKernels,
    n: usize,
    batch: usize,
    lines: Lines,
    data: wgpu::Buffer,
    /// For [`GpuFft2::forward_blocking`]; None for transforms that stay on
    /// the GPU ([`GpuFft2::new_resident`]).
    readback: Option<wgpu::Buffer>,
}

impl GpuFft2 {
    /// Plans an N×N transform (N a power of two, 2 … [`MAX_N`]) with the
    /// given twiddle table (normally [`twiddles`]`(n)`; tests pass others).
    pub fn new(kernels: &GpuKernels, n: usize, twiddle_table: &[[f32; 2]]) -> Result<Self, String> {
        Self::plan(kernels, n, 1, twiddle_table, true)
    }

    /// As [`GpuFft2::new`] with [`twiddles`]`(n)` and no readback buffer:
    /// for transforms whose input and output stay on the GPU (the glare
    /// convolution), written and read through [`GpuFft2::data`].
    pub fn new_resident(kernels: &GpuKernels, n: usize) -> Result<Self, String> {
        Self::plan(kernels, n, 1, &twiddles(n), false)
    }

    /// Plans `batch` N×N transforms in one buffer (1 … [`MAX_BATCH`], and
    /// at most the device's largest storage binding).
    pub fn new_batched(
        kernels: &GpuKernels,
        n: usize,
        batch: usize,
        twiddle_table: &[[f32; 2]],
    ) -> Result<Self, String> {
        check_batch(kernels, n, batch)?;
        Self::plan(kernels, n, batch, twiddle_table, true)
    }

    /// As [`GpuFft2::new_batched`] with [`twiddles`]`(n)` and no readback
    /// buffer (as [`GpuFft2::new_resident`]): a batch of PSFs' transforms
    /// that stay on the GPU.
    pub fn new_batched_resident(kernels: &GpuKernels, n: usize, batch: usize) -> Result<Self, String> {
        check_batch(kernels, n, batch)?;
        Self::plan(kernels, n, batch, &twiddles(n), false)
    }

    /// How many transforms it holds.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The N² complex f32 buffer transformed in place (row-major, `vec2`).
    pub fn data(&self) -> &wgpu::Buffer {
        &self.data
    }

    /// Samples per side.
    pub fn n(&self) -> usize {
        self.n
    }

    fn plan(
        kernels: &GpuKernels,
        n: usize,
        batch: usize,
        twiddle_table: &[[f32; 2]],
        readback: bool,
    ) -> Result<Self, String> {
        if !(2..=MAX_N).contains(&n) || !n.is_power_of_two() {
            return Err(format!("n = {n} is invalid for the GPU FFT: must be a power of two between 2 and {MAX_N}"));
        }
        if twiddle_table.len() != n / 2 {
            return Err(format!("twiddle table has {} entries, expected {}", twiddle_table.len(), n / 2));
        }
        use wgpu::BufferUsages as U;
        let bytes = batch * n * n * 8;
        let data = kernels.buffer(bytes, U::STORAGE | U::COPY_DST | U::COPY_SRC, "windshield:fft:data");
        let readback = readback.then(|| kernels.buffer(bytes, U::MAP_READ | U::COPY_DST, "windshield:fft:readback"));
        let tw = kernels.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("windshield:fft:twiddles"),
            contents: bytemuck::cast_slice(twiddle_table),
            usage: U::STORAGE,
        });
        let lines = if n <= MAX_WORKGROUP_N {
            Self::plan_workgroup(kernels, n, &data, &tw)
        } else {
            Self::plan_global(kernels, n, batch, &data, &tw)
        };
        Ok(Self { kernels: kernels.clone(), n, batch, lines, data, readback })
    }

    fn uniform(kernels: &GpuKernels, bytes: &[u8], label: &str) -> wgpu::Buffer {
        kernels.device().create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        })
    }

    fn plan_workgroup(kernels: &GpuKernels, n: usize, data: &wgpu::Buffer, tw: &wgpu::Buffer) -> Lines {
        let pipeline = kernels.compute(Kernel::FftLines).clone();
        let layout = pipeline.get_bind_group_layout(0);
        let bind = |line_stride: usize, elem_stride: usize, label: &str| {
            let p = FftParams {
                n: n as u32,
                log2_n: n.trailing_zeros(),
                line_stride: line_stride as u32,
                elem_stride: elem_stride as u32,
                inverse: 0,
                batch_stride: (n * n) as u32,
                ..Default::default()
            };
            let uniform = Self::uniform(kernels, bytemuck::bytes_of(&p), label);
            kernels.bind_buffers(&layout, label, &[(0, data), (1, tw), (2, &uniform)])
        };
        let rows = bind(n, 1, "windshield:fft:rows");
        let columns = bind(1, n, "windshield:fft:columns");
        Lines::Workgroup { pipeline, rows, columns }
    }

    fn plan_global(kernels: &GpuKernels, n: usize, batch: usize, data: &wgpu::Buffer, tw: &wgpu::Buffer) -> Lines {
        let pipeline = kernels.compute(Kernel::FftStage).clone();
        let layout = pipeline.get_bind_group_layout(0);
        let scratch = kernels.buffer(batch * n * n * 8, wgpu::BufferUsages::STORAGE, "windshield:fft:scratch");
        let log2_n = n.trailing_zeros() as usize;
        let mut stages = Vec::with_capacity(2 * log2_n);
        for (line_stride, elem_stride) in [(n, 1), (1, n)] {
            for s in 0..log2_n {
                let (src, dst) = if stages.len() % 2 == 0 { (data, &scratch) } else { (&scratch, data) };
                let p = StageParams {
                    n: n as u32,
                    p: 1 << s,
                    line_stride: line_stride as u32,
                    elem_stride: elem_stride as u32,
                    batch_stride: (n * n) as u32,
                    ..Default::default()
                };
                let uniform = Self::uniform(kernels, bytemuck::bytes_of(&p), "windshield:fft:stage_params");
                stages.push(kernels.bind_buffers(
                    &layout,
                    "windshield:fft:stage",
                    &[(0, src), (1, dst), (2, tw), (3, &uniform)],
                ));
            }
        }
        Lines::Global { pipeline, stages, _scratch: scratch }
    }

    /// Records the row and column passes over the data buffer.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        self.encode_batch(encoder, None, self.batch);
    }

    /// Compute dispatches one [`GpuFft2::encode_batch`] records: one per
    /// direction in workgroup memory, one per stage in global memory.
    pub(crate) fn dispatches(&self) -> u32 {
        match &self.lines {
            Lines::Workgroup { .. } => 2,
            Lines::Global { stages, .. } => stages.len() as u32,
        }
    }

    /// As [`GpuFft2::encode`] for the first `count` transforms of the batch
    /// only (clamped to 1 … batch), timing the rows into pair `first_pair`
    /// of `timestamps` and the columns into the next.
    pub(crate) fn encode_batch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<(&Timestamps, u32)>,
        count: usize,
    ) {
        for (i, label) in ["windshield:fft:rows_pass", "windshield:fft:columns_pass"].into_iter().enumerate() {
            let timestamp_writes = timestamps.map(|(t, first)| t.compute_writes(first + i as u32));
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes });
            self.dispatch_direction(&mut pass, i, count);
        }
    }

    /// As [`GpuFft2::encode_batch`], untimed, into a pass the caller has
    /// open (the rows, then the columns): a caller with several passes'
    /// work in a row records them all in one.
    pub(crate) fn encode_batch_in(&self, pass: &mut wgpu::ComputePass, count: usize) {
        for i in 0..2 {
            self.dispatch_direction(pass, i, count);
        }
    }

    /// The rows' (`direction` 0) or the columns' (1) dispatches.
    fn dispatch_direction(&self, pass: &mut wgpu::ComputePass, direction: usize, count: usize) {
        let count = count.clamp(1, self.batch) as u32;
        match &self.lines {
            Lines::Workgroup { pipeline, rows, columns } => {
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, if direction == 0 { rows } else { columns }, &[]);
                pass.dispatch_workgroups(self.n as u32, count, 1);
            }
            Lines::Global { pipeline, stages, .. } => {
                // Dispatches in one pass are ordered, each seeing the
                // previous one's writes (WebGPU's usage scopes).
                pass.set_pipeline(pipeline);
                let half = stages.len() / 2;
                for group in &stages[direction * half..(direction + 1) * half] {
                    pass.set_bind_group(0, group, &[]);
                    pass.dispatch_workgroups((self.n as u32 / 2).div_ceil(256), self.n as u32, count);
                }
            }
        }
    }

    /// Forward 2-D transforms of `input` (batch × N², row-major, one
    /// transform after the other), blocking on the readback.
    pub fn forward_blocking(&self, queue: &wgpu::Queue, input: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, String> {
        let n = self.n;
        if input.len() != self.batch * n * n {
            return Err(format!("input has {} samples, expected {}", input.len(), self.batch * n * n));
        }
        let readback = self.readback.as_ref().ok_or("this FFT plan has no readback buffer (new_resident)")?;
        let device = self.kernels.device();
        queue.write_buffer(&self.data, 0, bytemuck::cast_slice(input));
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:fft") });
        self.encode(&mut encoder);
        encoder.copy_buffer_to_buffer(&self.data, 0, readback, 0, (self.batch * n * n * 8) as u64);
        queue.submit([encoder.finish()]);
        Ok(bytemuck::pod_collect_to_vec(&read_back(device, readback)?))
    }
}

/// Refuses a batch outside 1 … [`MAX_BATCH`] or larger than the device's
/// largest storage binding, by name.
fn check_batch(kernels: &GpuKernels, n: usize, batch: usize) -> Result<(), String> {
    if !(1..=MAX_BATCH).contains(&batch) {
        return Err(format!("batch = {batch} is invalid: must be between 1 and {MAX_BATCH}"));
    }
    let bytes = (batch * n * n * 8) as u64;
    let limit = kernels.device().limits().max_storage_buffer_binding_size;
    if bytes > limit {
        return Err(format!(
            "batch = {batch} of {n}² needs a {bytes}-byte buffer, above the device's max_storage_buffer_binding_size {limit}"
        ));
    }
    Ok(())
}
