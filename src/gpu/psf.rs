//! The single-FFT Fresnel (or far-field) PSF on the GPU (`psf.wgsl` around
//! the transforms of [`super::fft`]): the same computation as
//! `windshield_optics::Propagator` with `Method::Fresnel` /
//! `Method::Fraunhofer`: chirp (f64-reduced table), FFT, scaled |·|²; and
//! the far-field spectral PSF, one transform rescaled and summed per
//! wavelength on the GPU.

use super::fft::{GpuFft2, twiddles};
use super::kernels::{GpuKernels, Kernel};
use super::param_stage::ParamStage;
use super::params::{PsfParams, SpectralWeight};
use super::readback::{f32s, read_back};
use super::timestamps::{PassTimes, PsfPass, Timestamps};
use super::work::GpuWork;

mod spectral;
pub use spectral::MAX_WAVELENGTHS;

/// The spectral pass's buffers (made on the first spectral PSF: N² XYZ
/// buffers are large).
struct SpectralBuffers {
    weights: wgpu::Buffer,
    xyz: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// Linear Rec.709 of a batch's PSFs for the bake (3·N² f32 each).
    rgb: wgpu::Buffer,
}

impl SpectralBuffers {
    fn new(kernels: &GpuKernels, n: usize, batch: usize) -> Self {
        use wgpu::BufferUsages as U;
        let weight_bytes = MAX_WAVELENGTHS * std::mem::size_of::<SpectralWeight>();
        Self {
            weights: kernels.buffer(weight_bytes, U::STORAGE | U::COPY_DST, "windshield:psf:spectral_weights"),
            xyz: kernels.buffer(n * n * 16, U::STORAGE | U::COPY_SRC, "windshield:psf:xyz"),
            readback: kernels.buffer(n * n * 16, U::MAP_READ | U::COPY_DST, "windshield:psf:xyz_readback"),
            rgb: kernels.buffer(batch * n * n * 12, U::STORAGE, "windshield:psf:rgb"),
        }
    }
}

struct PassTimer {
    stamps: Timestamps,
    last: std::cell::Cell<Option<PassTimes>>,
}

/// A planned GPU PSF of side N for up to [`GpuPsf::batch`] masks at once.
pub struct GpuPsf {
    kernels: GpuKernels,
    fft: GpuFft2,
    timer: Option<PassTimer>,
    spectral: std::sync::OnceLock<SpectralBuffers>,
    /// What the last run asked of the CPU and the bus.
    last_work: std::cell::Cell<GpuWork>,
    mask: wgpu::Buffer,
    chirp: wgpu::Buffer,
    intensity: wgpu::Buffer,
    params: wgpu::Buffer,
    readback: wgpu::Buffer,
}

/// Where a run's masks come from: uploaded from the CPU, or already in
/// [`GpuPsf::mask_buffer`] (written there by earlier submissions).
#[derive(Clone, Copy)]
enum Masks<'a> {
    Upload(&'a [&'a [[f32; 2]]]),
    OnDevice(usize),
}

impl Masks<'_> {
    fn count(&self) -> usize {
        match self {
            Masks::Upload(m) => m.len(),
            Masks::OnDevice(count) => *count,
        }
    }
}

/// What one run computes: every mask's intensity, or one mask's spectral XYZ.
#[derive(Clone, Copy)]
enum Output<'a> {
    Intensity,
    Spectral(&'a [SpectralWeight]),
    /// The intensities left in the plan's intensity buffer, not read back.
    Resident,
    /// `count` PSFs' spectral sums in linear Rec.709 (weights M·XYZ),
    /// three values a sample, left in [`GpuPsf::spectral_rgb_buffer`];
    /// added to what is there where `accumulate` (a band in several
    /// batches).
    SpectralRgb {
        rows: &'a [SpectralWeight],
        accumulate: bool,
        count: usize,
    },
}

/// The wavelengths of a run's PSFs.
#[derive(Clone, Copy)]
enum Lambdas<'a> {
    /// Every PSF at this wavelength (m): one chirp table, |·|² scaled by
    /// (Δx²/(λd))².
    One(f64),
    /// PSF b of the mask in slot 0 at wavelength b (m): a chirp table
    /// each, |·|² unscaled (the spectral weights carry each scale).
    PerSlot(&'a [f64]),
}

impl GpuPsf {
    /// Plans N×N PSFs (N a power of two, 2 … [`super::fft::MAX_N`]).
    pub fn new(kernels: &GpuKernels, n: usize) -> Result<Self, String> {
        Self::new_batched(kernels, n, 1)
    }

    /// Plans up to `batch` N×N PSFs computed together
    /// ([`GpuPsf::psf_batch_blocking`]): one dispatch per pass for all.
    pub fn new_batched(kernels: &GpuKernels, n: usize, batch: usize) -> Result<Self, String> {
        let fft = GpuFft2::new_batched(kernels, n, batch, &twiddles(n))?;
        use wgpu::BufferUsages as U;
        Ok(Self {
            mask: kernels.buffer(batch * n * n * 8, U::STORAGE | U::COPY_DST | U::COPY_SRC, "windshield:psf:mask"),
            // A table per PSF of the batch: one mask at several wavelengths.
            chirp: kernels.buffer(batch * n * 8, U::STORAGE | U::COPY_DST, "windshield:psf:chirp_table"),
            intensity: kernels.buffer(batch * n * n * 4, U::STORAGE | U::COPY_SRC, "windshield:psf:intensity"),
            params: kernels.buffer(std::mem::size_of::<PsfParams>(), U::UNIFORM | U::COPY_DST, "windshield:psf:params"),
            readback: kernels.buffer(batch * n * n * 4, U::MAP_READ | U::COPY_DST, "windshield:psf:readback"),
            kernels: kernels.clone(),
            fft,
            timer: None,
            spectral: std::sync::OnceLock::new(),
            last_work: std::cell::Cell::new(GpuWork::default()),
        })
    }

    /// Times every pass with GPU timestamps from now on, where the device
    /// was created with `Features::TIMESTAMP_QUERY`; returns whether it was.
    pub fn enable_timestamps(&mut self, queue: &wgpu::Queue) -> bool {
        let pairs = PsfPass::ALL.len() as u32;
        let stamps = Timestamps::new(self.kernels.device(), queue, pairs, "windshield:psf:timestamps");
        self.timer = stamps.map(|stamps| PassTimer { stamps, last: std::cell::Cell::new(None) });
        self.timer.is_some()
    }

    /// GPU time of each pass of the last PSF, when timestamps are on.
    pub fn last_pass_times(&self) -> Option<PassTimes> {
        self.timer.as_ref().and_then(|t| t.last.get())
    }

    /// The readbacks, uploaded bytes and dispatches of the last PSF (or
    /// batch) computed.
    pub fn last_work(&self) -> GpuWork {
        self.last_work.get()
    }

    /// How many PSFs one call computes at most.
    pub fn batch(&self) -> usize {
        self.fft.batch()
    }

    /// Samples per side.
    pub fn n(&self) -> usize {
        self.fft.n()
    }

    /// The PSF of `mask` (complex transmittance, centred grid of pitch
    /// `pitch_m`) at `wavelength_m`, `distance_m`; `with_chirp` false gives
    /// the far field. Intensity for a 1 W/m² plane wave, as the optics crate.
    pub fn psf_blocking(
        &self,
        queue: &wgpu::Queue,
        mask: &[[f32; 2]],
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<f32>, String> {
        let mut psfs = self.psf_batch_blocking(queue, &[mask], pitch_m, wavelength_m, distance_m, with_chirp)?;
        Ok(psfs.swap_remove(0))
    }

    /// The PSFs of several masks on the same grid, wavelength and distance
    /// (a frame's sources), as [`GpuPsf::psf_blocking`] each, computed by
    /// one dispatch per pass: at most [`GpuPsf::batch`] masks.
    pub fn psf_batch_blocking(
        &self,
        queue: &wgpu::Queue,
        masks: &[&[[f32; 2]]],
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<Vec<f32>>, String> {
        self.intensities(queue, Masks::Upload(masks), pitch_m, wavelength_m, distance_m, with_chirp)
    }

    /// The buffer the masks of a run are read from: [`GpuPsf::batch`]
    /// complex N×N masks (vec2<f32>), one after another. A kernel that
    /// writes masks here (`super::GpuResidue::encode_pupil_mask`) spares
    /// their upload; its submission must come before the run's.
    pub fn mask_buffer(&self) -> &wgpu::Buffer {
        &self.mask
    }

    /// [`GpuPsf::psf_batch_blocking`] of the first `count` masks already in
    /// [`GpuPsf::mask_buffer`]: nothing but the chirp table and the
    /// parameters is uploaded. The producer of those masks answers for
    /// their being transmittances (finite, |t| ≤ 1).
    pub fn psf_batch_on_device_blocking(
        &self,
        queue: &wgpu::Queue,
        count: usize,
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<Vec<f32>>, String> {
        self.intensities(queue, Masks::OnDevice(count), pitch_m, wavelength_m, distance_m, with_chirp)
    }

    /// The buffer the intensities are written to: f32, N² per mask, the
    /// source's direction at index ⌊N/2⌋ of each, scaled as
    /// [`GpuPsf::psf_blocking`] returns them.
    pub fn intensity_buffer(&self) -> &wgpu::Buffer {
        &self.intensity
    }

    /// Every mask's intensity, one `Vec` per mask.
    fn intensities(
        &self,
        queue: &wgpu::Queue,
        masks: Masks,
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<Vec<Vec<f32>>, String> {
        let raw = self.run(queue, masks, pitch_m, wavelength_m, distance_m, with_chirp, Output::Intensity)?;
        let n2 = self.n() * self.n();
        Ok(f32s(&raw).chunks_exact(n2).map(|c| c.to_vec()).collect())
    }

    /// Refuses masks of the wrong size, non-finite samples and
    /// transmittances above 1 before anything is uploaded: a NaN would
    /// spread through every sample of the transform, |t| > 1 makes light.
    fn check(&self, masks: Masks, pitch_m: f64, wavelength_m: f64, distance_m: f64) -> Result<(), String> {
        let n = self.n();
        if masks.count() == 0 || masks.count() > self.batch() {
            return Err(format!("{} masks given: this plan takes 1 to {}", masks.count(), self.batch()));
        }
        let uploaded = match masks {
            Masks::Upload(m) => m,
            Masks::OnDevice(_) => &[],
        };
        for (b, mask) in uploaded.iter().enumerate() {
            let name = if uploaded.len() == 1 { "mask".to_string() } else { format!("masks[{b}]") };
            if mask.len() != n * n {
                return Err(format!("{name} has {} samples, expected {}", mask.len(), n * n));
            }
            if let Some(i) =
                mask.iter().position(|t| !(t[0].is_finite() && t[1].is_finite() && t[0].hypot(t[1]) <= 1.0 + 1e-6))
            {
                return Err(format!(
                    "{name}[{i}] = {:?} is invalid: must be finite with magnitude at most 1 (a transmittance)",
                    mask[i]
                ));
            }
        }
        for (name, v) in [("pitch_m", pitch_m), ("wavelength_m", wavelength_m), ("distance_m", distance_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} is invalid: must be finite and greater than 0"));
            }
        }
        Ok(())
    }

    /// [`GpuPsf::psf_batch_on_device_blocking`] with the intensities left
    /// on the GPU, in [`GpuPsf::intensity_buffer`] (mask b's from sample
    /// b·N²), recorded into `encoder` with its chirp table and parameters
    /// staged in `stage`, for a submission the caller makes
    /// ([`ParamStage::submit`]): masks made on the GPU, their transform and
    /// their bake then share one submission, and nothing is read back or
    /// waited for. Work recorded after it sees the intensities; the plan's
    /// next run overwrites them. Its passes are not timed (reading the
    /// times would be a readback). Returns what it asks of the bus.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_on_device_resident(
        &self,
        stage: &mut ParamStage,
        encoder: &mut wgpu::CommandEncoder,
        count: usize,
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
    ) -> Result<GpuWork, String> {
        let masks = Masks::OnDevice(count);
        self.check(masks, pitch_m, wavelength_m, distance_m)?;
        let mut write = |encoder: &mut wgpu::CommandEncoder, dst: &wgpu::Buffer, at: u64, bytes: &[u8]| {
            stage.write(encoder, dst, at, bytes).map(|_| ())
        };
        let (_, bytes) = self.record(
            encoder,
            &mut write,
            masks,
            pitch_m,
            Lambdas::One(wavelength_m),
            distance_m,
            with_chirp,
            Output::Resident,
        )?;
        let work = GpuWork { readbacks: 0, upload_bytes: bytes, dispatches: 2 + self.fft.dispatches() };
        self.last_work.set(work);
        Ok(work)
    }

    /// Records a run's passes into `encoder`, every table and parameter
    /// written through `write` before them (a queue write, which lands
    /// when the submission starts, or a staged copy ordered with them).
    /// Returns the spectral buffers where the output is spectral, and the
    /// bytes written.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        write: &mut dyn FnMut(&mut wgpu::CommandEncoder, &wgpu::Buffer, u64, &[u8]) -> Result<(), String>,
        masks: Masks,
        pitch_m: f64,
        lambdas: Lambdas,
        distance_m: f64,
        with_chirp: bool,
        output: Output,
    ) -> Result<(Option<&SpectralBuffers>, u64), String> {
        let (n, count) = (self.n(), masks.count());
        let (tables, per_slot) = match &lambdas {
            Lambdas::One(l) => (std::slice::from_ref(l), false),
            Lambdas::PerSlot(ls) => (*ls, true),
        };
        let mut bytes = 0;
        let mut table = Vec::new();
        for (b, l) in tables.iter().enumerate() {
            let alpha = if with_chirp { pitch_m * pitch_m / (l * distance_m) } else { 0.0 };
            windshield_optics::chirp::axis_chirp::<f32>(n, alpha, &mut table);
            let t: Vec<[f32; 2]> = table.iter().map(|z| [z.re, z.im]).collect();
            write(encoder, &self.chirp, (b * n * 8) as u64, bytemuck::cast_slice(&t))?;
            bytes += t.len() * 8;
        }
        if let Masks::Upload(masks) = masks {
            for (b, mask) in masks.iter().enumerate() {
                write(encoder, &self.mask, (b * n * n * 8) as u64, bytemuck::cast_slice(mask))?;
            }
            bytes += count * n * n * 8;
        }
        let (wavelengths, accumulate) = match output {
            Output::Spectral(rows) => (rows.len() as u32, false),
            Output::SpectralRgb { rows, accumulate, .. } => (rows.len() as u32, accumulate),
            Output::Intensity | Output::Resident => (0, false),
        };
        let params = PsfParams {
            n: n as u32,
            // (Δx²/(λd))² in f64, cast once; per wavelength in its weight.
            scale: if per_slot { 1.0 } else { ((pitch_m * pitch_m / (tables[0] * distance_m)).powi(2)) as f32 },
            wavelengths,
            flags: if per_slot { PsfParams::SHARED_MASK | PsfParams::CHIRP_PER_SLOT } else { 0 }
                | if accumulate { PsfParams::ACCUMULATE } else { 0 },
        };
        write(encoder, &self.params, 0, bytemuck::bytes_of(&params))?;
        bytes += std::mem::size_of::<PsfParams>();
        let k = &self.kernels;
        let (chirp, intensity) = (k.compute(Kernel::PsfChirp), k.compute(Kernel::PsfIntensity));
        let data = self.fft.data();
        let chirp0 = k.bind_buffers(
            &chirp.get_bind_group_layout(0),
            "windshield:psf:chirp",
            &[(0, data), (3, &self.mask), (4, &self.chirp)],
        );
        let chirp1 = k.bind_buffers(&chirp.get_bind_group_layout(1), "windshield:psf:params", &[(0, &self.params)]);
        let int0 = k.bind_buffers(
            &intensity.get_bind_group_layout(0),
            "windshield:psf:intensity",
            &[(0, data), (5, &self.intensity)],
        );
        let int1 = k.bind_buffers(&intensity.get_bind_group_layout(1), "windshield:psf:params", &[(0, &self.params)]);
        let groups = (n as u32).div_ceil(16);
        let stamps = self.stamps(output);
        let pass2d = |encoder: &mut wgpu::CommandEncoder,
                      label,
                      pipeline: &wgpu::ComputePipeline,
                      g: [&wgpu::BindGroup; 2],
                      timed: Option<PsfPass>,
                      layers: u32| {
            let timestamp_writes = stamps.zip(timed).map(|(t, p)| t.compute_writes(p.pair()));
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, g[0], &[]);
            pass.set_bind_group(1, g[1], &[]);
            pass.dispatch_workgroups(groups, groups, layers);
        };
        let c = count as u32;
        pass2d(encoder, "windshield:psf:chirp_pass", chirp, [&chirp0, &chirp1], Some(PsfPass::Chirp), c);
        self.fft.encode_batch(encoder, stamps.map(|t| (t, PsfPass::Rows.pair())), count);
        pass2d(encoder, "windshield:psf:intensity_pass", intensity, [&int0, &int1], Some(PsfPass::Intensity), c);
        // The spectral sum: XYZ a sample for the readback, or linear Rec.709
        // of `layers` PSFs left for the bake.
        let spectral = match output {
            Output::Spectral(rows) => Some((rows, Kernel::PsfSpectral, 1, "windshield:psf:spectral")),
            Output::SpectralRgb { rows, count, .. } => {
                Some((rows, Kernel::PsfSpectralRgb, count as u32, "windshield:psf:spectral_rgb"))
            }
            Output::Intensity | Output::Resident => None,
        };
        let mut spectral_buffers = None;
        if let Some((rows, kernel, layers, label)) = spectral {
            let b = self.spectral.get_or_init(|| SpectralBuffers::new(k, n, self.batch()));
            write(encoder, &b.weights, 0, bytemuck::cast_slice(rows))?;
            bytes += std::mem::size_of_val(rows);
            let p = k.compute(kernel);
            let read_back = kernel == Kernel::PsfSpectral;
            let (binding, out) = if read_back { (7, &b.xyz) } else { (8, &b.rgb) };
            let g0 = k.bind_buffers(
                &p.get_bind_group_layout(0),
                label,
                &[(5, &self.intensity), (6, &b.weights), (binding, out)],
            );
            let g1 = k.bind_buffers(&p.get_bind_group_layout(1), "windshield:psf:params", &[(0, &self.params)]);
            pass2d(encoder, label, p, [&g0, &g1], None, layers);
            if read_back {
                encoder.copy_buffer_to_buffer(&b.xyz, 0, &b.readback, 0, (n * n * 16) as u64);
                spectral_buffers = Some(b);
            }
        }
        if matches!(output, Output::Intensity) {
            encoder.copy_buffer_to_buffer(&self.intensity, 0, &self.readback, 0, (count * n * n * 4) as u64);
        }
        Ok((spectral_buffers, bytes as u64))
    }

    /// The timestamp queries a run writes: none where its output stays on
    /// the GPU (reading the times would be a readback).
    fn stamps(&self, output: Output) -> Option<&Timestamps> {
        self.timer
            .as_ref()
            .map(|t| &t.stamps)
            .filter(|_| !matches!(output, Output::Resident | Output::SpectralRgb { .. }))
    }

    /// Records, submits and reads back a run whose output comes to the CPU
    /// (intensities or spectral XYZ).
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        queue: &wgpu::Queue,
        masks: Masks,
        pitch_m: f64,
        wavelength_m: f64,
        distance_m: f64,
        with_chirp: bool,
        output: Output,
    ) -> Result<Vec<u8>, String> {
        self.check(masks, pitch_m, wavelength_m, distance_m)?;
        let (n, count) = (self.n(), masks.count());
        let device = self.kernels.device();
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:psf") });
        let mut write = |_: &mut wgpu::CommandEncoder, dst: &wgpu::Buffer, at: u64, bytes: &[u8]| {
            queue.write_buffer(dst, at, bytes);
            Ok(())
        };
        let lambdas = Lambdas::One(wavelength_m);
        let (spectral_buffers, bytes) =
            self.record(&mut encoder, &mut write, masks, pitch_m, lambdas, distance_m, with_chirp, output)?;
        if let Some(t) = self.stamps(output) {
            t.resolve(&mut encoder);
        }
        queue.submit([encoder.finish()]);
        let mut raw = read_back(device, spectral_buffers.map_or(&self.readback, |b| &b.readback))?;
        if spectral_buffers.is_none() {
            raw.truncate(count * n * n * 4); // the PSFs asked for, not the whole batch
        }
        if let Some(t) = &self.timer {
            t.last.set(Some(PassTimes::from_spans(&t.stamps.pair_spans_blocking(device)?)));
        }
        self.last_work.set(GpuWork {
            readbacks: 1 + u32::from(self.timer.is_some()),
            upload_bytes: bytes,
            // Chirp, the FFT's passes, |·|², and the spectral sum.
            dispatches: 2 + self.fft.dispatches() + u32::from(spectral_buffers.is_some()),
        });
        Ok(raw)
    }
}
