//! A 2-D FFT on the GPU: WGSL radix-2 Stockham passes over rows then
//! columns (`fft.wgsl`, embedded), twiddles from an f64 table uploaded once.
//!
//! [`GpuFft2`] runs on any `wgpu::Device` (Bevy's `RenderDevice` wraps one),
//! blocking for its readback: it is what the parity tests and the CPU
//! fallback compare against rustfft. Conventions as the optics crate's
//! `fft2`: forward `e^{−2πi kn/N}`, unnormalised, natural order.

use wgpu::util::DeviceExt;

/// The shader source.
pub const FFT_WGSL: &str = include_str!("fft.wgsl");
/// Largest N the shader holds in workgroup memory (2 × N × 8 bytes ≤ 16 KiB,
/// WebGPU's guaranteed `maxComputeWorkgroupStorageSize`).
pub const MAX_N: usize = 1024;

/// `exp(−2πi·m/N)` for m in 0 … N/2 − 1, computed in f64, rounded once.
pub fn twiddles(n: usize) -> Vec<[f32; 2]> {
    (0..n / 2)
        .map(|m| {
            let a = -2.0 * std::f64::consts::PI * m as f64 / n as f64;
            [a.cos() as f32, a.sin() as f32]
        })
        .collect()
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Params {
    n: u32,
    log2_n: u32,
    line_stride: u32,
    elem_stride: u32,
    inverse: u32,
    pad: [u32; 3],
}

impl Params {
    fn bytes(&self) -> Vec<u8> {
        [self.n, self.log2_n, self.line_stride, self.elem_stride, self.inverse, 0, 0, 0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()
    }
}

/// A planned N×N GPU FFT with its buffers.
pub struct GpuFft2 {
    n: usize,
    pipeline: wgpu::ComputePipeline,
    data: wgpu::Buffer,
    readback: wgpu::Buffer,
    rows: wgpu::BindGroup,
    columns: wgpu::BindGroup,
}

impl GpuFft2 {
    /// Plans an N×N transform (N a power of two, 2 … [`MAX_N`]) with the
    /// given twiddle table (normally [`twiddles`]`(n)`; tests pass others).
    pub fn new(device: &wgpu::Device, n: usize, twiddle_table: &[[f32; 2]]) -> Result<Self, String> {
        if !(2..=MAX_N).contains(&n) || !n.is_power_of_two() {
            return Err(format!("n = {n} is invalid for the GPU FFT: must be a power of two between 2 and {MAX_N}"));
        }
        if twiddle_table.len() != n / 2 {
            return Err(format!("twiddle table has {} entries, expected {}", twiddle_table.len(), n / 2));
        }
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("windshield:fft:shader"),
            source: wgpu::ShaderSource::Wgsl(FFT_WGSL.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("windshield:fft:lines"),
            layout: None,
            module: &module,
            entry_point: Some("fft_lines"),
            compilation_options: Default::default(),
            cache: None,
        });
        let bytes = (n * n * 8) as u64;
        let data = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:fft:data"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:fft:readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let tw_bytes: Vec<u8> = twiddle_table.iter().flat_map(|t| t.iter().flat_map(|v| v.to_le_bytes())).collect();
        let tw = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("windshield:fft:twiddles"),
            contents: &tw_bytes,
            usage: wgpu::BufferUsages::STORAGE,
        });
        let log2_n = n.trailing_zeros();
        let bind = |line_stride: usize, elem_stride: usize, label: &str| {
            let p = Params {
                n: n as u32,
                log2_n,
                line_stride: line_stride as u32,
                elem_stride: elem_stride as u32,
                inverse: 0,
                pad: [0; 3],
            };
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &p.bytes(),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: data.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: tw.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: uniform.as_entire_binding() },
                ],
            })
        };
        let rows = bind(n, 1, "windshield:fft:rows");
        let columns = bind(1, n, "windshield:fft:columns");
        Ok(Self { n, pipeline, data, readback, rows, columns })
    }

    /// Forward 2-D transform of `input` (N², row-major), blocking on the
    /// readback.
    pub fn forward_blocking(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        input: &[[f32; 2]],
    ) -> Result<Vec<[f32; 2]>, String> {
        let n = self.n;
        if input.len() != n * n {
            return Err(format!("input has {} samples, expected {}", input.len(), n * n));
        }
        let bytes: Vec<u8> = input.iter().flat_map(|c| c.iter().flat_map(|v| v.to_le_bytes())).collect();
        queue.write_buffer(&self.data, 0, &bytes);
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:fft") });
        for (group, label) in [(&self.rows, "windshield:fft:rows_pass"), (&self.columns, "windshield:fft:columns_pass")]
        {
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(n as u32, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&self.data, 0, &self.readback, 0, (n * n * 8) as u64);
        queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("GPU poll failed: {e}"))?;
        rx.recv().map_err(|e| e.to_string())?.map_err(|e| format!("readback failed: {e}"))?;
        let out = {
            let view = slice.get_mapped_range();
            view.chunks_exact(8)
                .map(|c| {
                    [f32::from_le_bytes(c[..4].try_into().unwrap()), f32::from_le_bytes(c[4..].try_into().unwrap())]
                })
                .collect()
        };
        self.readback.unmap();
        Ok(out)
    }
}
