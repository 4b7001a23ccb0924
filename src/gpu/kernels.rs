//! The shader sources and their pipelines, compiled once per device and
//! shared by plans of every size: a new FFT side, batch or view size (a
//! window resize) makes buffers and bind groups, never a shader.
//!
//! Every source is `common.wgsl` (complex arithmetic, the uniform structs)
//! followed by the pass's own file; pipelines use the layouts wgpu derives
//! from each entry point (`layout: None`).

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The FFT of one line per workgroup (`fft.wgsl`), N ≤ 1024.
pub const FFT_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("fft.wgsl"));
/// One global-memory radix-2 stage (`fft_global.wgsl`), for N = 2048.
pub const FFT_GLOBAL_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("fft_global.wgsl"));
/// One mixed-radix line-FFT stage (`fft_mixed.wgsl`), for lengths 2^a·3^b·5^c.
pub const FFT_MIXED_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("fft_mixed.wgsl"));
/// The multi-scale PSF's statistics, energies, gather and foreshortening (`multiscale.wgsl`).
pub const MULTISCALE_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("multiscale.wgsl"));
/// The multi-scale PSF's sub-patch levels, on unstreaked glass (`multiscale_sub.wgsl`).
pub const MULTISCALE_SUB_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("multiscale_sub.wgsl"));
/// The PSF's chirp, intensity and spectral passes (`psf.wgsl`).
pub const PSF_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("psf.wgsl"));
/// The residue patch's table and sample passes (`residue.wgsl`).
pub const RESIDUE_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("residue.wgsl"));
/// The convolution glare's bright pass, multiply and composite (`convolution.wgsl`).
pub const CONVOLUTION_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("convolution.wgsl"));

/// The windshield-wide mask from the wiper state (`residue_mask.wgsl`).
pub const RESIDUE_MASK_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("residue_mask.wgsl"));

/// The per-source glare pass's instanced quads (`glare_pass.wgsl`).
pub const GLARE_PASS_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("glare_pass.wgsl"));

/// The glare bake's peak, level-0 and mip passes (`glare_bake.wgsl`).
pub const GLARE_BAKE_WGSL: &str = concat!(include_str!("common.wgsl"), include_str!("glare_bake.wgsl"));

/// The compute entry points, each compiled on first use (the discriminant
/// indexes `Shared::compute`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Kernel {
    FftLines,
    FftStage,
    MixedStage,
    PsfChirp,
    PsfIntensity,
    PsfSpectral,
    PsfSpectralRgb,
    ConvolutionBright,
    ConvolutionMultiply,
    ResidueTables,
    ResidueSamples,
    ResidueMask,
    PupilForeshorten,
    GlarePeak,
    GlareLevel0,
    GlareMip,
    GlareMip4,
    MsPupilStats,
    MsPupilSubtract,
    MsLevel0Energy,
    MsRowsMean,
    MsRowsLoad,
    MsRowsEnergy,
    MsGather,
    MsGatherRows,
    MsSums,
    MsRescale,
    MsForeshorten,
    MsSubLoad,
    MsSubDensity,
    MsSubGather,
}

impl Kernel {
    /// (source, entry point, label).
    fn source(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Kernel::FftLines => (FFT_WGSL, "fft_lines", "windshield:fft:lines"),
            Kernel::FftStage => (FFT_GLOBAL_WGSL, "stockham_stage", "windshield:fft:stage"),
            Kernel::MixedStage => (FFT_MIXED_WGSL, "mixed_stage", "windshield:fft_mixed:stage"),
            Kernel::PsfChirp => (PSF_WGSL, "chirp_and_shift", "windshield:psf:chirp"),
            Kernel::PsfIntensity => (PSF_WGSL, "shifted_intensity", "windshield:psf:intensity"),
            Kernel::PsfSpectral => (PSF_WGSL, "spectral_accumulate", "windshield:psf:spectral"),
            Kernel::PsfSpectralRgb => (PSF_WGSL, "spectral_accumulate_rgb", "windshield:psf:spectral_rgb"),
            Kernel::ConvolutionBright => (CONVOLUTION_WGSL, "bright_pass", "windshield:convolution:bright"),
            Kernel::ConvolutionMultiply => (CONVOLUTION_WGSL, "multiply", "windshield:convolution:multiply"),
            Kernel::ResidueTables => (RESIDUE_WGSL, "residue_tables", "windshield:residue:tables"),
            Kernel::ResidueSamples => (RESIDUE_WGSL, "residue_samples", "windshield:residue:samples"),
            Kernel::ResidueMask => (RESIDUE_MASK_WGSL, "residue_mask", "windshield:residue_mask"),
            Kernel::PupilForeshorten => (RESIDUE_WGSL, "pupil_foreshorten", "windshield:residue:pupil"),
            Kernel::GlarePeak => (GLARE_BAKE_WGSL, "glare_peak", "windshield:glare_bake:peak"),
            Kernel::GlareLevel0 => (GLARE_BAKE_WGSL, "glare_level0", "windshield:glare_bake:level0"),
            Kernel::GlareMip => (GLARE_BAKE_WGSL, "glare_mip", "windshield:glare_bake:mip"),
            Kernel::GlareMip4 => (GLARE_BAKE_WGSL, "glare_mip4", "windshield:glare_bake:mip4"),
            Kernel::MsPupilStats => (MULTISCALE_WGSL, "ms_pupil_stats", "windshield:multiscale:pupil_stats"),
            Kernel::MsPupilSubtract => (MULTISCALE_WGSL, "ms_pupil_subtract", "windshield:multiscale:pupil_subtract"),
            Kernel::MsLevel0Energy => (MULTISCALE_WGSL, "ms_level0_energy", "windshield:multiscale:level0_energy"),
            Kernel::MsRowsMean => (MULTISCALE_WGSL, "ms_rows_mean", "windshield:multiscale:rows_mean"),
            Kernel::MsRowsLoad => (MULTISCALE_WGSL, "ms_rows_load", "windshield:multiscale:rows_load"),
            Kernel::MsRowsEnergy => (MULTISCALE_WGSL, "ms_rows_energy", "windshield:multiscale:rows_energy"),
            Kernel::MsGather => (MULTISCALE_WGSL, "ms_gather", "windshield:multiscale:gather"),
            Kernel::MsGatherRows => (MULTISCALE_WGSL, "ms_gather_rows", "windshield:multiscale:gather_rows"),
            Kernel::MsSums => (MULTISCALE_WGSL, "ms_sums", "windshield:multiscale:sums"),
            Kernel::MsRescale => (MULTISCALE_WGSL, "ms_rescale", "windshield:multiscale:rescale"),
            Kernel::MsForeshorten => (MULTISCALE_WGSL, "ms_foreshorten", "windshield:multiscale:foreshorten"),
            Kernel::MsSubLoad => (MULTISCALE_SUB_WGSL, "ms_sub_load", "windshield:multiscale:sub_load"),
            Kernel::MsSubDensity => (MULTISCALE_SUB_WGSL, "ms_sub_density", "windshield:multiscale:sub_density"),
            Kernel::MsSubGather => (MULTISCALE_SUB_WGSL, "ms_sub_gather", "windshield:multiscale:sub_gather"),
        }
    }
}

/// How many [`Kernel`]s there are.
const KERNELS: usize = Kernel::MsSubGather as usize + 1;

struct Shared {
    device: wgpu::Device,
    compute: [OnceLock<wgpu::ComputePipeline>; KERNELS],
    composite: Mutex<HashMap<wgpu::TextureFormat, wgpu::RenderPipeline>>,
    glare_quads: Mutex<HashMap<wgpu::TextureFormat, wgpu::RenderPipeline>>,
    compiled: AtomicUsize,
}

/// One device's pipelines (cheap to clone: a shared handle). Make one per
/// device and hand it to every plan.
#[derive(Clone)]
pub struct GpuKernels(Arc<Shared>);

impl GpuKernels {
    /// The kernels of `device`; nothing is compiled until a plan needs it.
    pub fn new(device: &wgpu::Device) -> Self {
        Self(Arc::new(Shared {
            device: device.clone(),
            compute: std::array::from_fn(|_| OnceLock::new()),
            composite: Mutex::default(),
            glare_quads: Mutex::default(),
            compiled: AtomicUsize::new(0),
        }))
    }

    /// The device they run on.
    pub fn device(&self) -> &wgpu::Device {
        &self.0.device
    }

    /// Pipelines compiled so far (for tests: a resize must add none).
    pub fn pipelines_compiled(&self) -> usize {
        self.0.compiled.load(Ordering::Relaxed)
    }

    fn module(&self, source: &str, label: &str) -> wgpu::ShaderModule {
        self.0.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        })
    }

    pub(crate) fn compute(&self, kernel: Kernel) -> &wgpu::ComputePipeline {
        self.0.compute[kernel as usize].get_or_init(|| {
            let (source, entry, label) = kernel.source();
            self.0.compiled.fetch_add(1, Ordering::Relaxed);
            self.0.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &self.module(source, label),
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        })
    }

    /// The convolution's additive fullscreen composite into `format`.
    pub(crate) fn composite(&self, format: wgpu::TextureFormat) -> Result<wgpu::RenderPipeline, String> {
        self.additive(
            &self.0.composite,
            format,
            (CONVOLUTION_WGSL, "fullscreen", "composite"),
            "windshield:convolution:composite",
        )
    }

    /// The glare pass's additive instanced quads into `format`.
    pub(crate) fn glare_quads(&self, format: wgpu::TextureFormat) -> Result<wgpu::RenderPipeline, String> {
        self.additive(
            &self.0.glare_quads,
            format,
            (GLARE_PASS_WGSL, "glare_quad", "glare_texels"),
            "windshield:glare_pass",
        )
    }

    /// A render pipeline that adds its fragments' colour into `format`
    /// (blend One + One, the target's alpha kept), cached per format:
    /// (source, vertex entry, fragment entry).
    fn additive(
        &self,
        cache: &Mutex<HashMap<wgpu::TextureFormat, wgpu::RenderPipeline>>,
        format: wgpu::TextureFormat,
        (source, vertex, fragment): (&str, &str, &str),
        label: &str,
    ) -> Result<wgpu::RenderPipeline, String> {
        let mut pipelines = cache.lock().map_err(|_| format!("{label}: pipeline cache poisoned"))?;
        if let Some(p) = pipelines.get(&format) {
            return Ok(p.clone());
        }
        let module = self.module(source, label);
        let additive = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let keep_alpha = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Zero,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        self.0.compiled.fetch_add(1, Ordering::Relaxed);
        let pipeline = self.0.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some(vertex),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(fragment),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: Some(wgpu::BlendState { color: additive, alpha: keep_alpha }),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        });
        pipelines.insert(format, pipeline.clone());
        Ok(pipeline)
    }

    /// A bind group for group `index` of `pipeline` over `buffers`, given
    /// as (binding, buffer) pairs.
    pub(crate) fn bind_buffers(
        &self,
        layout: &wgpu::BindGroupLayout,
        label: &str,
        buffers: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|(binding, b)| wgpu::BindGroupEntry { binding: *binding, resource: b.as_entire_binding() })
            .collect();
        self.0.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
    }

    /// A buffer of `size` bytes.
    pub(crate) fn buffer(&self, size: usize, usage: wgpu::BufferUsages, label: &str) -> wgpu::Buffer {
        self.0.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size as u64,
            usage,
            mapped_at_creation: false,
        })
    }
}

/// Records `passes` (pipeline, bind group, workgroups) into a compute pass
/// the caller has open. Dispatches in one pass run in order, each seeing
/// the writes of those before (WebGPU's usage scopes are per dispatch), so
/// work that needs no copy in between shares a pass, which costs the CPU
/// one pass's begin, end and tracking instead of one each.
pub(crate) fn record_in(
    pass: &mut wgpu::ComputePass,
    passes: &[((&wgpu::ComputePipeline, wgpu::BindGroup), [u32; 3])],
) {
    for ((pipeline, group), g) in passes {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(g[0], g[1], g[2]);
    }
}
