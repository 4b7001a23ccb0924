//! A 2-D FFT on the GPU: WGSL radix-2 Stockham passes over rows then
//! columns (`fft.wgsl`, embedded), twiddles from an f64 table uploaded once.
//!
//! [`GpuFft2`] runs on any `wgpu::Device` (Bevy's `RenderDevice` wraps one),
//! blocking for its readback: it is what the parity tests and the CPU
//! fallback compare against rustfft. Conventions as the optics crate's
//! `fft2`: forward `e^{−2πi kn/N}`, unnormalised, natural order.

use bevy::reflect::Reflect;
use wgpu::util::DeviceExt;

/// The shader source.
pub const FFT_WGSL: &str = include_str!("fft.wgsl");
/// The global-memory stage kernel for N beyond workgroup memory.
pub const FFT_GLOBAL_WGSL: &str = include_str!("fft_global.wgsl");
/// Largest N the workgroup-memory kernel holds (2 × N × 8 bytes ≤ 16 KiB,
/// WebGPU's guaranteed `maxComputeWorkgroupStorageSize`).
pub const MAX_WORKGROUP_N: usize = 1024;
/// Most transforms one plan batches (the PSFs of a frame's sources).
pub const MAX_BATCH: usize = 64;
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
        [self.n, self.log2_n, self.line_stride, self.elem_stride, self.inverse, self.n * self.n, 0, 0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()
    }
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
    n: usize,
    batch: usize,
    lines: Lines,
    data: wgpu::Buffer,
    /// For [`GpuFft2::forward_blocking`]; None for transforms that stay on
    /// the GPU ([`GpuFft2::new_resident`]).
    readback: Option<wgpu::Buffer>,
}

impl GpuFft2 {
    /// As [`GpuFft2::new`] with [`twiddles`]`(n)` and no readback buffer:
    /// for transforms whose input and output stay on the GPU (the glare
    /// convolution), written and read through [`GpuFft2::data`].
    pub fn new_resident(device: &wgpu::Device, n: usize) -> Result<Self, String> {
        let mut fft = Self::new(device, n, &twiddles(n))?;
        fft.readback = None;
        Ok(fft)
    }

    /// Plans `batch` N×N transforms in one buffer (1 … [`MAX_BATCH`], and
    /// at most the device's largest storage binding).
    pub fn new_batched(
        device: &wgpu::Device,
        n: usize,
        batch: usize,
        twiddle_table: &[[f32; 2]],
    ) -> Result<Self, String> {
        if !(1..=MAX_BATCH).contains(&batch) {
            return Err(format!("batch = {batch} is invalid: must be between 1 and {MAX_BATCH}"));
        }
        let bytes = (batch * n * n * 8) as u64;
        let limit = device.limits().max_storage_buffer_binding_size;
        if bytes > limit {
            return Err(format!(
                "batch = {batch} of {n}² needs a {bytes}-byte buffer, above the device's max_storage_buffer_binding_size {limit}"
            ));
        }
        Self::plan(device, n, batch, twiddle_table)
    }

    /// How many transforms it holds.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The N² complex f32 buffer transformed in place (row-major, `vec2`).
    pub fn data(&self) -> &wgpu::Buffer {
        &self.data
    }

    /// Plans an N×N transform (N a power of two, 2 … [`MAX_N`]) with the
    /// given twiddle table (normally [`twiddles`]`(n)`; tests pass others).
    pub fn new(device: &wgpu::Device, n: usize, twiddle_table: &[[f32; 2]]) -> Result<Self, String> {
        Self::plan(device, n, 1, twiddle_table)
    }

    fn plan(device: &wgpu::Device, n: usize, batch: usize, twiddle_table: &[[f32; 2]]) -> Result<Self, String> {
        if !(2..=MAX_N).contains(&n) || !n.is_power_of_two() {
            return Err(format!("n = {n} is invalid for the GPU FFT: must be a power of two between 2 and {MAX_N}"));
        }
        if twiddle_table.len() != n / 2 {
            return Err(format!("twiddle table has {} entries, expected {}", twiddle_table.len(), n / 2));
        }
        let bytes = (batch * n * n * 8) as u64;
        let data = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:fft:data"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = Some(device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:fft:readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
        let tw_bytes: Vec<u8> = twiddle_table.iter().flat_map(|t| t.iter().flat_map(|v| v.to_le_bytes())).collect();
        let tw = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("windshield:fft:twiddles"),
            contents: &tw_bytes,
            usage: wgpu::BufferUsages::STORAGE,
        });
        let lines = if n <= MAX_WORKGROUP_N {
            Self::plan_workgroup(device, n, &data, &tw)
        } else {
            Self::plan_global(device, n, batch, &data, &tw)
        };
        Ok(Self { n, batch, lines, data, readback })
    }

    pub(crate) fn pipeline(device: &wgpu::Device, source: &str, entry: &str, label: &str) -> wgpu::ComputePipeline {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    fn plan_workgroup(device: &wgpu::Device, n: usize, data: &wgpu::Buffer, tw: &wgpu::Buffer) -> Lines {
        let pipeline = Self::pipeline(device, FFT_WGSL, "fft_lines", "windshield:fft:lines");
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
        Lines::Workgroup { pipeline, rows, columns }
    }

    fn plan_global(device: &wgpu::Device, n: usize, batch: usize, data: &wgpu::Buffer, tw: &wgpu::Buffer) -> Lines {
        let pipeline = Self::pipeline(device, FFT_GLOBAL_WGSL, "stockham_stage", "windshield:fft:stage");
        let scratch = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("windshield:fft:scratch"),
            size: (batch * n * n * 8) as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let log2_n = n.trailing_zeros() as usize;
        let mut stages = Vec::with_capacity(2 * log2_n);
        for (line_stride, elem_stride) in [(n, 1), (1, n)] {
            for s in 0..log2_n {
                let (src, dst) = if stages.len() % 2 == 0 { (data, &scratch) } else { (&scratch, data) };
                let words = [n as u32, 1u32 << s, line_stride as u32, elem_stride as u32, (n * n) as u32, 0, 0, 0];
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("windshield:fft:stage_params"),
                    contents: &words.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>(),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                stages.push(device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("windshield:fft:stage"),
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: src.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: dst.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: tw.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: uniform.as_entire_binding() },
                    ],
                }));
            }
        }
        Lines::Global { pipeline, stages, _scratch: scratch }
    }

    /// Records the row and column passes over the data buffer.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        self.encode_timed(encoder, None);
    }

    /// As [`GpuFft2::encode`], writing each pass's start and end into
    /// `timestamps` from index `first` (rows: first, first+1; columns:
    /// first+2, first+3).
    pub fn encode_timed(&self, encoder: &mut wgpu::CommandEncoder, timestamps: Option<(&wgpu::QuerySet, u32)>) {
        self.encode_batch(encoder, timestamps, self.batch);
    }

    /// As [`GpuFft2::encode_timed`] for the first `count` transforms of the
    /// batch only (clamped to 1 … batch).
    pub fn encode_batch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<(&wgpu::QuerySet, u32)>,
        count: usize,
    ) {
        let count = count.clamp(1, self.batch) as u32;
        for (i, label) in ["windshield:fft:rows_pass", "windshield:fft:columns_pass"].into_iter().enumerate() {
            let timestamp_writes = timestamps.map(|(set, first)| wgpu::ComputePassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(first + 2 * i as u32),
                end_of_pass_write_index: Some(first + 2 * i as u32 + 1),
            });
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes });
            match &self.lines {
                Lines::Workgroup { pipeline, rows, columns } => {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, if i == 0 { rows } else { columns }, &[]);
                    pass.dispatch_workgroups(self.n as u32, count, 1);
                }
                Lines::Global { pipeline, stages, .. } => {
                    // Dispatches in one pass are ordered, each seeing the
                    // previous one's writes (WebGPU's usage scopes).
                    pass.set_pipeline(pipeline);
                    let half = stages.len() / 2;
                    for group in &stages[i * half..(i + 1) * half] {
                        pass.set_bind_group(0, group, &[]);
                        pass.dispatch_workgroups((self.n as u32 / 2).div_ceil(256), self.n as u32, count);
                    }
                }
            }
        }
    }

    /// Samples per side.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Forward 2-D transforms of `input` (batch × N², row-major, one
    /// transform after the other), blocking on the readback.
    pub fn forward_blocking(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        input: &[[f32; 2]],
    ) -> Result<Vec<[f32; 2]>, String> {
        let n = self.n;
        if input.len() != self.batch * n * n {
            return Err(format!("input has {} samples, expected {}", input.len(), self.batch * n * n));
        }
        let readback = self.readback.as_ref().ok_or("this FFT plan has no readback buffer (new_resident)")?;
        let bytes: Vec<u8> = input.iter().flat_map(|c| c.iter().flat_map(|v| v.to_le_bytes())).collect();
        queue.write_buffer(&self.data, 0, &bytes);
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:fft") });
        self.encode(&mut encoder);
        encoder.copy_buffer_to_buffer(&self.data, 0, readback, 0, (self.batch * n * n * 8) as u64);
        queue.submit([encoder.finish()]);
        let raw = read_back(device, readback)?;
        Ok(raw
            .chunks_exact(8)
            .map(|c| [f32::from_le_bytes(c[..4].try_into().unwrap()), f32::from_le_bytes(c[4..].try_into().unwrap())])
            .collect())
    }
}

/// Blocks until `buffer` (mapped for reading) holds the GPU's results and
/// returns its bytes.
pub(crate) fn read_back(device: &wgpu::Device, buffer: &wgpu::Buffer) -> Result<Vec<u8>, String> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("GPU poll failed: {e}"))?;
    rx.recv().map_err(|e| e.to_string())?.map_err(|e| format!("readback failed: {e}"))?;
    let bytes = slice.get_mapped_range().to_vec();
    buffer.unmap();
    Ok(bytes)
}

/// Most wavelengths one spectral GPU PSF sums (the plugin's limit).
pub const MAX_WAVELENGTHS: usize = 64;

/// The spectral pass's pipeline and buffers.
struct SpectralBuffers {
    pipeline: wgpu::ComputePipeline,
    weights: wgpu::Buffer,
    xyz: wgpu::Buffer,
    readback: wgpu::Buffer,
}

impl SpectralBuffers {
    fn new(device: &wgpu::Device, n: usize) -> Self {
        let pipeline = GpuFft2::pipeline(device, FFT_WGSL, "spectral_accumulate", "windshield:psf:spectral");
        let buffer = |size: usize, usage, label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        Self {
            pipeline,
            weights: buffer(MAX_WAVELENGTHS * 32, U::STORAGE | U::COPY_DST, "windshield:psf:spectral_weights"),
            xyz: buffer(n * n * 16, U::STORAGE | U::COPY_SRC, "windshield:psf:xyz"),
            readback: buffer(n * n * 16, U::MAP_READ | U::COPY_DST, "windshield:psf:xyz_readback"),
        }
    }
}

/// Passes of one GPU PSF: chirp, FFT rows, FFT columns, intensity.
const PASSES: usize = 4;

/// GPU time of each pass of one PSF, seconds (from timestamp queries).
#[derive(Debug, Clone, Copy, PartialEq, Default, Reflect)]
pub struct PassTimes {
    /// Mask × chirp with the shift folded in.
    pub chirp_s: f64,
    /// FFT along rows.
    pub rows_s: f64,
    /// FFT along columns.
    pub columns_s: f64,
    /// Scaled |·|² with the shift folded in.
    pub intensity_s: f64,
}

impl PassTimes {
    /// All passes, seconds.
    pub fn total_s(&self) -> f64 {
        self.chirp_s + self.rows_s + self.columns_s + self.intensity_s
    }
}

impl std::ops::AddAssign for PassTimes {
    fn add_assign(&mut self, o: Self) {
        self.chirp_s += o.chirp_s;
        self.rows_s += o.rows_s;
        self.columns_s += o.columns_s;
        self.intensity_s += o.intensity_s;
    }
}

/// GPU timestamp queries written in begin/end pairs by the passes of one
/// submission, resolved into a readable buffer (shared by the PSF and the
/// convolution timers).
pub(crate) struct Timestamps {
    /// Pair k is written at indices 2k (begin) and 2k + 1 (end).
    pub(crate) set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    count: u32,
    period_ns: f64,
}

impl Timestamps {
    /// `count` timestamps, or None where the device lacks `TIMESTAMP_QUERY`.
    pub(crate) fn new(device: &wgpu::Device, queue: &wgpu::Queue, count: u32, label: &str) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some(label),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let buffer = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: count as u64 * 8,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let (resolve, readback) = (buffer(U::QUERY_RESOLVE | U::COPY_SRC), buffer(U::MAP_READ | U::COPY_DST));
        Some(Self { set, resolve, readback, count, period_ns: queue.get_timestamp_period() as f64 })
    }

    /// Records the resolve and the copy for [`Timestamps::pair_spans_blocking`].
    pub(crate) fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.set, 0..self.count, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, self.count as u64 * 8);
    }

    /// Seconds between each pair's begin and end, once the submission that
    /// resolved them is done (blocks).
    pub(crate) fn pair_spans_blocking(&self, device: &wgpu::Device) -> Result<Vec<f64>, String> {
        let ticks: Vec<u64> = read_back(device, &self.readback)?
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        Ok(ticks.chunks_exact(2).map(|p| p[1].saturating_sub(p[0]) as f64 * self.period_ns * 1e-9).collect())
    }
}

struct PassTimer {
    stamps: Timestamps,
    last: std::cell::Cell<Option<PassTimes>>,
}

/// The single-FFT Fresnel (or far-field) PSF on the GPU, the same
/// computation as `windshield_optics::Propagator` with `Method::Fresnel` /
/// `Method::Fraunhofer`: chirp (f64-reduced table), FFT, scaled |·|².
pub struct GpuPsf {
    fft: GpuFft2,
    timer: Option<PassTimer>,
    /// Made on the first spectral PSF (N² XYZ buffers are large).
    spectral: std::sync::OnceLock<SpectralBuffers>,
    chirp_pipeline: wgpu::ComputePipeline,
    intensity_pipeline: wgpu::ComputePipeline,
    mask: wgpu::Buffer,
    chirp: wgpu::Buffer,
    intensity: wgpu::Buffer,
    params: wgpu::Buffer,
    readback: wgpu::Buffer,
}

impl GpuPsf {
    /// Plans N×N PSFs (N a power of two, 2 … [`MAX_N`]).
    pub fn new(device: &wgpu::Device, n: usize) -> Result<Self, String> {
        Self::new_batched(device, n, 1)
    }

    /// Plans up to `batch` N×N PSFs computed together
    /// ([`GpuPsf::psf_batch_blocking`]): one dispatch per pass for all.
    pub fn new_batched(device: &wgpu::Device, n: usize, batch: usize) -> Result<Self, String> {
        let fft = GpuFft2::new_batched(device, n, batch, &twiddles(n))?;
        let pipeline = |entry: &str, label: &str| GpuFft2::pipeline(device, FFT_WGSL, entry, label);
        let chirp_pipeline = pipeline("chirp_and_shift", "windshield:psf:chirp");
        let intensity_pipeline = pipeline("shifted_intensity", "windshield:psf:intensity");
        let buffer = |size: usize, usage: wgpu::BufferUsages, label: &str| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        Ok(Self {
            mask: buffer(batch * n * n * 8, U::STORAGE | U::COPY_DST, "windshield:psf:mask"),
            chirp: buffer(n * 8, U::STORAGE | U::COPY_DST, "windshield:psf:chirp_table"),
            intensity: buffer(batch * n * n * 4, U::STORAGE | U::COPY_SRC, "windshield:psf:intensity"),
            params: buffer(16, U::UNIFORM | U::COPY_DST, "windshield:psf:params"),
            readback: buffer(batch * n * n * 4, U::MAP_READ | U::COPY_DST, "windshield:psf:readback"),
            fft,
            timer: None,
            spectral: std::sync::OnceLock::new(),
            chirp_pipeline,
            intensity_pipeline,
        })
    }

    /// Times every pass with GPU timestamps from now on, where the device
    /// was created with `Features::TIMESTAMP_QUERY`; returns whether it was.
    pub fn enable_timestamps(&mut self, device: &wgpu::Device, queue: &wgpu::Queue) -> bool {
        let stamps = Timestamps::new(device, queue, PASSES as u32 * 2, "windshield:psf:timestamps");
        self.timer = stamps.map(|stamps| PassTimer { stamps, last: std::cell::Cell::new(None) });
        self.timer.is_some()
    }

    /// GPU time of each pass of the last PSF, when timestamps are on.
    pub fn last_pass_times(&self) -> Option<PassTimes> {
        self.timer.as_ref().and_then(|t| t.last.get())
    }

    /// The PSF of `mask` (complex transmittance, centred grid of pitch
    /// `pitch_m`) at `wavelength_m`, `distance_m`; `with_chirp` false gives
    /// the far field. Intensity for a 1 W/m² plane wave, as the optics crate.
    pub fn psf_blocking(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mask: &[[f32; 2]],
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<f32>, String> {
        let mut psfs =
            self.psf_batch_blocking(device, queue, &[mask], pitch_m, wavelength_m, distance_m, with_chirp)?;
        Ok(psfs.swap_remove(0))
    }

    /// The PSFs of several masks on the same grid, wavelength and distance
    /// (a frame's sources), as [`GpuPsf::psf_blocking`] each, computed by
    /// one dispatch per pass: at most [`GpuPsf::batch`] masks.
    #[allow(clippy::too_many_arguments)]
    pub fn psf_batch_blocking(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        masks: &[&[[f32; 2]]],
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<Vec<f32>>, String> {
        let raw = self.run(device, queue, masks, pitch_m, wavelength_m, distance_m, with_chirp, None)?;
        let n2 = self.fft.n() * self.fft.n();
        let all: Vec<f32> = raw.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        Ok(all.chunks_exact(n2).map(|c| c.to_vec()).collect())
    }

    /// How many PSFs one call computes at most.
    pub fn batch(&self) -> usize {
        self.fft.batch()
    }

    /// The far-field spectral PSF of `mask` over `band` for `source`, CIE
    /// XYZ per sample on the common grid (the shortest wavelength's pitch),
    /// for a source of Y = 1: one transform at the band's centre, rescaled
    /// and summed per wavelength on the GPU — the optics crate's
    /// `spectral_psf(…, Method::Fraunhofer, SpectralMethod::Rescale)`.
    pub fn spectral_far_field_blocking(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mask: &[[f32; 2]],
        pitch_m: f64,
        distance_m: f64,
        band: &windshield_optics::spectral::Band,
        source: &windshield_optics::spectral::SourceSpectrum,
    ) -> Result<Vec<[f32; 3]>, String> {
        let weights = windshield_optics::spectral::xyz_weights(band, source);
        if weights.len() > MAX_WAVELENGTHS {
            return Err(format!("band has {} wavelengths, at most {MAX_WAVELENGTHS}", weights.len()));
        }
        let l_min = weights.iter().map(|w| w.0).fold(f64::INFINITY, f64::min);
        let lc = 0.5 * (band.start_m() + band.end_m());
        // Per wavelength, in f64: target index step over source index step
        // (λ_min/λc)·(λc/λ) = λ_min/λ, and the gain (λc/λ)².
        let rows: Vec<[f32; 8]> = weights
            .iter()
            .map(|&(l, w)| {
                let s = lc / l;
                [(l_min / l) as f32, (s * s) as f32, 0.0, 0.0, w[0] as f32, w[1] as f32, w[2] as f32, 0.0]
            })
            .collect();
        let raw = self.run(device, queue, &[mask], pitch_m, lc, distance_m, false, Some(&rows))?;
        Ok(raw
            .chunks_exact(16)
            .map(|c| {
                let f = |k: usize| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap());
                [f(0), f(1), f(2)]
            })
            .collect())
    }

    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        masks: &[&[[f32; 2]]],
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
        spectral: Option<&[[f32; 8]]>,
    ) -> Result<Vec<u8>, String> {
        let n = self.fft.n();
        if masks.is_empty() || masks.len() > self.fft.batch() {
            return Err(format!("{} masks given: this plan takes 1 to {}", masks.len(), self.fft.batch()));
        }
        for (b, mask) in masks.iter().enumerate() {
            let name = if masks.len() == 1 { "mask".to_string() } else { format!("masks[{b}]") };
            if mask.len() != n * n {
                return Err(format!("{name} has {} samples, expected {}", mask.len(), n * n));
            }
            // Refused before anything is uploaded: a NaN would spread through
            // every sample of the transform, a transmittance above 1 makes light.
            if let Some(i) =
                mask.iter().position(|t| !(t[0].is_finite() && t[1].is_finite() && t[0].hypot(t[1]) <= 1.0 + 1e-6))
            {
                return Err(format!(
                    "{name}[{i}] = {:?} is invalid: must be finite with magnitude at most 1 (a transmittance)",
                    mask[i]
                ));
            }
        }
        let count = masks.len();
        for (name, v) in [("pitch_m", pitch_m), ("wavelength_m", wavelength_m), ("distance_m", distance_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} is invalid: must be finite and greater than 0"));
            }
        }
        let alpha = if with_chirp { pitch_m * pitch_m / (wavelength_m * distance_m) } else { 0.0 };
        let mut table = Vec::new();
        windshield_optics::chirp::axis_chirp::<f32>(n, alpha, &mut table);
        let bytes =
            |v: &[[f32; 2]]| -> Vec<u8> { v.iter().flat_map(|c| c.iter().flat_map(|x| x.to_le_bytes())).collect() };
        for (b, mask) in masks.iter().enumerate() {
            queue.write_buffer(&self.mask, (b * n * n * 8) as u64, &bytes(mask));
        }
        queue.write_buffer(&self.chirp, 0, &bytes(&table.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>()));
        // (Δx²/(λd))² in f64, cast once.
        let scale = ((pitch_m * pitch_m / (wavelength_m * distance_m)).powi(2)) as f32;
        let mut p = (n as u32).to_le_bytes().to_vec();
        p.extend_from_slice(&scale.to_le_bytes());
        p.extend_from_slice(&(spectral.map_or(0, |w| w.len()) as u32).to_le_bytes());
        p.extend_from_slice(&[0; 4]);
        queue.write_buffer(&self.params, 0, &p);
        let group = |pipeline: &wgpu::ComputePipeline, index: u32, entries: &[wgpu::BindGroupEntry]| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("windshield:psf:bind"),
                layout: &pipeline.get_bind_group_layout(index),
                entries,
            })
        };
        let params_entry = [wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() }];
        let chirp0 = group(
            &self.chirp_pipeline,
            0,
            &[
                wgpu::BindGroupEntry { binding: 0, resource: self.fft.data.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: self.mask.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: self.chirp.as_entire_binding() },
            ],
        );
        let chirp1 = group(&self.chirp_pipeline, 1, &params_entry);
        let int0 = group(
            &self.intensity_pipeline,
            0,
            &[
                wgpu::BindGroupEntry { binding: 0, resource: self.fft.data.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: self.intensity.as_entire_binding() },
            ],
        );
        let int1 = group(&self.intensity_pipeline, 1, &params_entry);
        let groups = (n as u32).div_ceil(16);
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:psf") });
        let stamps = |first: u32| {
            self.timer.as_ref().map(|t| wgpu::ComputePassTimestampWrites {
                query_set: &t.stamps.set,
                beginning_of_pass_write_index: Some(first),
                end_of_pass_write_index: Some(first + 1),
            })
        };
        let pass2d =
            |encoder: &mut wgpu::CommandEncoder, label, pipeline, g0: &wgpu::BindGroup, g1: &wgpu::BindGroup, first| {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(label),
                    timestamp_writes: stamps(first),
                });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, g0, &[]);
                pass.set_bind_group(1, g1, &[]);
                pass.dispatch_workgroups(groups, groups, count as u32);
            };
        pass2d(&mut encoder, "windshield:psf:chirp_pass", &self.chirp_pipeline, &chirp0, &chirp1, 0);
        self.fft.encode_batch(&mut encoder, self.timer.as_ref().map(|t| (&t.stamps.set, 2)), count);
        pass2d(&mut encoder, "windshield:psf:intensity_pass", &self.intensity_pipeline, &int0, &int1, 6);
        let spectral_buffers = match spectral {
            Some(rows) => {
                let b = self.spectral.get_or_init(|| SpectralBuffers::new(device, n));
                let words: Vec<u8> = rows.iter().flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes())).collect();
                queue.write_buffer(&b.weights, 0, &words);
                let g0 = group(
                    &b.pipeline,
                    0,
                    &[
                        wgpu::BindGroupEntry { binding: 5, resource: self.intensity.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 6, resource: b.weights.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 7, resource: b.xyz.as_entire_binding() },
                    ],
                );
                let g1 = group(&b.pipeline, 1, &params_entry);
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("windshield:psf:spectral_pass"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&b.pipeline);
                pass.set_bind_group(0, &g0, &[]);
                pass.set_bind_group(1, &g1, &[]);
                pass.dispatch_workgroups(groups, groups, 1);
                drop(pass);
                encoder.copy_buffer_to_buffer(&b.xyz, 0, &b.readback, 0, (n * n * 16) as u64);
                Some(b)
            }
            None => {
                encoder.copy_buffer_to_buffer(&self.intensity, 0, &self.readback, 0, (count * n * n * 4) as u64);
                None
            }
        };
        if let Some(t) = &self.timer {
            t.stamps.resolve(&mut encoder);
        }
        queue.submit([encoder.finish()]);
        let mut raw = read_back(device, spectral_buffers.map_or(&self.readback, |b| &b.readback))?;
        if spectral_buffers.is_none() {
            raw.truncate(count * n * n * 4); // the PSFs asked for, not the whole batch
        }
        if let Some(t) = &self.timer {
            let span = t.stamps.pair_spans_blocking(device)?;
            t.last.set(Some(PassTimes { chirp_s: span[0], rows_s: span[1], columns_s: span[2], intensity_s: span[3] }));
        }
        Ok(raw)
    }
}
