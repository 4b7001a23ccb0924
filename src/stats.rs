//! Per-frame work counters: a component on each windshield camera (for
//! tests and UIs) and Bevy diagnostics summed over all windshields.

use crate::gpu::{GpuWork, PassTimes};
use bevy::diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic};
use bevy::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use windshield_optics::cpu_clock::CpuSpan;

/// Mask texels written this frame (all windshields).
pub const MASK_TEXELS_WRITTEN: DiagnosticPath = DiagnosticPath::const_new("windshield/mask_texels_written");
/// Bytes of the mask uploaded to the GPU this frame (all windshields).
pub const MASK_UPLOAD_BYTES: DiagnosticPath = DiagnosticPath::const_new("windshield/mask_upload_bytes");
/// PSF computations started this frame.
pub const PSFS_STARTED: DiagnosticPath = DiagnosticPath::const_new("windshield/psfs_started");
/// PSF computations finished this frame.
pub const PSFS_COMPLETED: DiagnosticPath = DiagnosticPath::const_new("windshield/psfs_completed");
/// 2-D FFTs run by the PSFs finished this frame.
pub const FFTS_RUN: DiagnosticPath = DiagnosticPath::const_new("windshield/ffts_run");
/// Thread CPU seconds of the jobs of the PSFs finished this frame (their
/// waits for the GPU left out; part of `cpu_time_s`).
pub const PSF_CPU_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/psf_cpu_time_s");
/// Wall-clock seconds of those jobs, their waits included, summed over jobs.
pub const PSF_WALL_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/psf_wall_time_s");
/// PSFs finished this frame whose transform ran on the GPU.
pub const PSFS_ON_GPU: DiagnosticPath = DiagnosticPath::const_new("windshield/psfs_on_gpu");
/// GPU seconds of the PSF passes finished this frame (all passes).
pub const PSF_GPU_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/psf_gpu_time_s");
/// … of which the FFT passes (rows and columns).
pub const PSF_GPU_FFT_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/psf_gpu_fft_time_s");
/// Sources in view this frame.
pub const SOURCES_VISIBLE: DiagnosticPath = DiagnosticPath::const_new("windshield/sources_visible");
/// Sources culled this frame (off-screen, behind, too faint, off the glass).
pub const SOURCES_CULLED: DiagnosticPath = DiagnosticPath::const_new("windshield/sources_culled");
/// Sources hidden this frame by the scene's opaque meshes.
pub const SOURCES_OCCLUDED: DiagnosticPath = DiagnosticPath::const_new("windshield/sources_occluded");
/// Occlusion rays cast this frame.
pub const OCCLUSION_RAYS: DiagnosticPath = DiagnosticPath::const_new("windshield/occlusion_rays");
/// CPU time of the occlusion test this frame, seconds.
pub const OCCLUSION_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/occlusion_time_s");
/// All CPU time the plugin spent, seconds (see `WindshieldStats::cpu_time_s`).
pub const CPU_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/cpu_time_s");
/// Buffer maps of the plugin's GPU work.
pub const GPU_READBACKS: DiagnosticPath = DiagnosticPath::const_new("windshield/gpu_readbacks");
/// Bytes the plugin wrote to the GPU.
pub const GPU_UPLOAD_BYTES: DiagnosticPath = DiagnosticPath::const_new("windshield/gpu_upload_bytes");
/// Compute dispatches of the plugin's GPU work.
pub const GPU_DISPATCHES: DiagnosticPath = DiagnosticPath::const_new("windshield/gpu_dispatches");

/// The work one windshield did this frame (reset at the start of each).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct WindshieldStats {
    /// Mask texels written.
    pub mask_texels_written: usize,
    /// Bytes of the mask copied to its texture on the GPU: the changed
    /// rectangles only, 4 bytes a texel (0 where nothing renders). A new or
    /// resized mask image is uploaded whole by Bevy, once, and not counted.
    pub mask_upload_bytes: usize,
    /// PSF computations started.
    pub psfs_started: usize,
    /// PSF computations finished (results now in use).
    pub psfs_completed: usize,
    /// 2-D FFTs those PSFs ran (one per wavelength).
    pub ffts_run: usize,
    /// Thread CPU time of those PSFs' jobs, seconds, summed over the jobs:
    /// what they cost the CPU, the waits for the GPU left out (a share of
    /// `cpu_time_s`).
    pub psf_cpu_time_s: f32,
    /// Wall-clock time of those PSFs' jobs, seconds, summed over the jobs,
    /// waits for the GPU and for a batch's other members included (how
    /// long a result took, not what it cost).
    pub psf_wall_time_s: f32,
    /// Those of them whose transform ran on the GPU.
    pub psfs_on_gpu: usize,
    /// GPU batches finished (a frame's monochrome GPU PSFs run as one).
    pub psf_gpu_batches: usize,
    /// Their GPU time per pass, seconds (zero where the device has no
    /// timestamp queries).
    pub psf_gpu_passes: PassTimes,
    /// Sources in view.
    pub sources_visible: usize,
    /// Sources culled.
    pub sources_culled: usize,
    /// Sources in view but hidden by opaque meshes (visible share below
    /// 1/1000 after smoothing): no PSF is made for them.
    pub sources_occluded: usize,
    /// Occlusion rays cast (`Windshield::occlusion_samples` per source that
    /// crosses the glass).
    pub occlusion_rays: usize,
    /// CPU time of the occlusion test, seconds (gathering the occluders and
    /// casting the rays).
    pub occlusion_time_s: f32,
    /// All CPU time the plugin spent, seconds, thread CPU time (no waits):
    /// the PSF jobs finished this frame (their `cpu_s`), and the plugin's
    /// systems on the main thread this frame and in the render world the
    /// frame before, shared evenly between the enabled windshields.
    pub cpu_time_s: f32,
    /// Buffer maps of the plugin's GPU work: the PSF jobs finished this
    /// frame (the result and, where timed, the timestamps).
    pub gpu_readbacks: usize,
    /// Bytes the plugin wrote to the GPU: its PSF jobs' inputs, new glare
    /// textures (whole mip chains), the mask's rectangles, the convolution's
    /// kernel and parameters, and the glare pass's instances.
    pub gpu_upload_bytes: usize,
    /// Compute dispatches the plugin recorded: its PSF jobs finished this
    /// frame and, the frame before, the convolution's passes. The render
    /// world's readbacks, bytes and dispatches, which no one windshield's
    /// loop sees, are counted on the first windshield.
    pub gpu_dispatches: usize,
}

impl WindshieldStats {
    /// Adds one piece of GPU work.
    pub(crate) fn add_gpu(&mut self, w: GpuWork) {
        self.gpu_readbacks += w.readbacks as usize;
        self.gpu_upload_bytes += w.upload_bytes as usize;
        self.gpu_dispatches += w.dispatches as usize;
    }
}

/// The plugin's work that no one windshield's loop sees: its systems' CPU
/// time, main and render world, and the render world's GPU work. One
/// counter shared by both worlds (a resource in each); drained into the
/// stats once a frame.
#[derive(Resource, Clone, Default)]
pub(crate) struct PluginWork(Arc<SharedWork>);

#[derive(Default)]
struct SharedWork {
    cpu_ns: AtomicU64,
    readbacks: AtomicU64,
    upload_bytes: AtomicU64,
    dispatches: AtomicU64,
}

/// Adds a system's CPU time to [`PluginWork`] when dropped.
pub(crate) struct SystemSpan<'a> {
    work: &'a PluginWork,
    span: CpuSpan,
}

impl Drop for SystemSpan<'_> {
    fn drop(&mut self) {
        let ns = (self.span.elapsed_s() * 1e9) as u64;
        self.work.0.cpu_ns.fetch_add(ns, Ordering::Relaxed);
    }
}

impl PluginWork {
    /// Times the calling system until the span is dropped.
    pub(crate) fn span(&self) -> SystemSpan<'_> {
        SystemSpan { work: self, span: CpuSpan::start() }
    }

    /// Adds GPU work done outside the windshields' own loops.
    pub(crate) fn add_gpu(&self, w: GpuWork) {
        self.0.readbacks.fetch_add(w.readbacks as u64, Ordering::Relaxed);
        self.0.upload_bytes.fetch_add(w.upload_bytes, Ordering::Relaxed);
        self.0.dispatches.fetch_add(w.dispatches as u64, Ordering::Relaxed);
    }

    /// Takes what was counted since the last call: CPU seconds and GPU work.
    fn drain(&self) -> (f64, GpuWork) {
        let s = &self.0;
        let work = GpuWork {
            readbacks: s.readbacks.swap(0, Ordering::Relaxed) as u32,
            upload_bytes: s.upload_bytes.swap(0, Ordering::Relaxed),
            dispatches: s.dispatches.swap(0, Ordering::Relaxed) as u32,
        };
        (s.cpu_ns.swap(0, Ordering::Relaxed) as f64 * 1e-9, work)
    }
}

/// Reads one counter of the summed stats as a diagnostic's value.
pub type StatGetter = fn(&WindshieldStats) -> f64;

/// Every diagnostic with the counter it publishes: the one table that both
/// registers and publishes them (a path published but not registered is
/// dropped by Bevy).
pub const DIAGNOSTICS: [(DiagnosticPath, StatGetter); 19] = [
    (MASK_TEXELS_WRITTEN, |s| s.mask_texels_written as f64),
    (MASK_UPLOAD_BYTES, |s| s.mask_upload_bytes as f64),
    (PSFS_STARTED, |s| s.psfs_started as f64),
    (PSFS_COMPLETED, |s| s.psfs_completed as f64),
    (FFTS_RUN, |s| s.ffts_run as f64),
    (PSF_CPU_TIME, |s| s.psf_cpu_time_s as f64),
    (PSF_WALL_TIME, |s| s.psf_wall_time_s as f64),
    (PSFS_ON_GPU, |s| s.psfs_on_gpu as f64),
    (PSF_GPU_TIME, |s| s.psf_gpu_passes.total_s()),
    (PSF_GPU_FFT_TIME, |s| s.psf_gpu_passes.fft_s()),
    (SOURCES_VISIBLE, |s| s.sources_visible as f64),
    (SOURCES_CULLED, |s| s.sources_culled as f64),
    (SOURCES_OCCLUDED, |s| s.sources_occluded as f64),
    (OCCLUSION_RAYS, |s| s.occlusion_rays as f64),
    (OCCLUSION_TIME, |s| s.occlusion_time_s as f64),
    (CPU_TIME, |s| s.cpu_time_s as f64),
    (GPU_READBACKS, |s| s.gpu_readbacks as f64),
    (GPU_UPLOAD_BYTES, |s| s.gpu_upload_bytes as f64),
    (GPU_DISPATCHES, |s| s.gpu_dispatches as f64),
];

pub(crate) fn register(app: &mut App) {
    app.init_resource::<PluginWork>();
    for (path, _) in DIAGNOSTICS {
        app.register_diagnostic(Diagnostic::new(path));
    }
}

pub(crate) fn reset_stats(mut stats: Query<&mut WindshieldStats>) {
    for mut s in &mut stats {
        *s = WindshieldStats::default();
    }
}

/// Shares the frame's [`PluginWork`] between the windshields and publishes
/// the summed stats as diagnostics.
pub(crate) fn publish_stats(
    mut stats: Query<&mut WindshieldStats>,
    work: Option<Res<PluginWork>>,
    mut diagnostics: Diagnostics,
) {
    if let Some(work) = work {
        let _span = work.span(); // counted next frame
        let (cpu_s, gpu) = work.drain();
        let count = stats.iter().count();
        // The work goes to the first windshield whole, its time evenly: a
        // count split would not sum back to itself.
        for (i, mut s) in stats.iter_mut().enumerate() {
            s.cpu_time_s += (cpu_s / count as f64) as f32;
            if i == 0 {
                s.add_gpu(gpu);
            }
        }
    }
    let mut sum = WindshieldStats::default();
    for s in &stats {
        sum.mask_texels_written += s.mask_texels_written;
        sum.mask_upload_bytes += s.mask_upload_bytes;
        sum.psfs_started += s.psfs_started;
        sum.psfs_completed += s.psfs_completed;
        sum.ffts_run += s.ffts_run;
        sum.psf_cpu_time_s += s.psf_cpu_time_s;
        sum.psf_wall_time_s += s.psf_wall_time_s;
        sum.psfs_on_gpu += s.psfs_on_gpu;
        sum.psf_gpu_batches += s.psf_gpu_batches;
        sum.psf_gpu_passes += s.psf_gpu_passes;
        sum.sources_visible += s.sources_visible;
        sum.sources_culled += s.sources_culled;
        sum.sources_occluded += s.sources_occluded;
        sum.occlusion_rays += s.occlusion_rays;
        sum.occlusion_time_s += s.occlusion_time_s;
        sum.cpu_time_s += s.cpu_time_s;
        sum.gpu_readbacks += s.gpu_readbacks;
        sum.gpu_upload_bytes += s.gpu_upload_bytes;
        sum.gpu_dispatches += s.gpu_dispatches;
    }
    for (path, value) in DIAGNOSTICS {
        diagnostics.add_measurement(&path, || value(&sum));
    }
}
