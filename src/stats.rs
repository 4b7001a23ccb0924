//! Per-frame work counters: a component on each windshield camera (for
//! tests and UIs) and Bevy diagnostics summed over all windshields.

use crate::gpu::PassTimes;
use bevy::diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic};
use bevy::prelude::*;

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
/// CPU seconds the PSFs finished this frame took (summed over threads).
pub const PSF_CPU_TIME: DiagnosticPath = DiagnosticPath::const_new("windshield/psf_cpu_time_s");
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
    /// CPU time those PSFs took, seconds (summed over the pool's threads).
    pub psf_cpu_time_s: f32,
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
}

/// Reads one counter of the summed stats as a diagnostic's value.
pub type StatGetter = fn(&WindshieldStats) -> f64;

/// Every diagnostic with the counter it publishes: the one table that both
/// registers and publishes them (a path published but not registered is
/// dropped by Bevy).
pub const DIAGNOSTICS: [(DiagnosticPath, StatGetter); 14] = [
    (MASK_TEXELS_WRITTEN, |s| s.mask_texels_written as f64),
    (MASK_UPLOAD_BYTES, |s| s.mask_upload_bytes as f64),
    (PSFS_STARTED, |s| s.psfs_started as f64),
    (PSFS_COMPLETED, |s| s.psfs_completed as f64),
    (FFTS_RUN, |s| s.ffts_run as f64),
    (PSF_CPU_TIME, |s| s.psf_cpu_time_s as f64),
    (PSFS_ON_GPU, |s| s.psfs_on_gpu as f64),
    (PSF_GPU_TIME, |s| s.psf_gpu_passes.total_s()),
    (PSF_GPU_FFT_TIME, |s| s.psf_gpu_passes.fft_s()),
    (SOURCES_VISIBLE, |s| s.sources_visible as f64),
    (SOURCES_CULLED, |s| s.sources_culled as f64),
    (SOURCES_OCCLUDED, |s| s.sources_occluded as f64),
    (OCCLUSION_RAYS, |s| s.occlusion_rays as f64),
    (OCCLUSION_TIME, |s| s.occlusion_time_s as f64),
];

pub(crate) fn register(app: &mut App) {
    for (path, _) in DIAGNOSTICS {
        app.register_diagnostic(Diagnostic::new(path));
    }
}

pub(crate) fn reset_stats(mut stats: Query<&mut WindshieldStats>) {
    for mut s in &mut stats {
        *s = WindshieldStats::default();
    }
}

pub(crate) fn publish_stats(stats: Query<&WindshieldStats>, mut diagnostics: Diagnostics) {
    let mut sum = WindshieldStats::default();
    for s in &stats {
        sum.mask_texels_written += s.mask_texels_written;
        sum.mask_upload_bytes += s.mask_upload_bytes;
        sum.psfs_started += s.psfs_started;
        sum.psfs_completed += s.psfs_completed;
        sum.ffts_run += s.ffts_run;
        sum.psf_cpu_time_s += s.psf_cpu_time_s;
        sum.psfs_on_gpu += s.psfs_on_gpu;
        sum.psf_gpu_batches += s.psf_gpu_batches;
        sum.psf_gpu_passes += s.psf_gpu_passes;
        sum.sources_visible += s.sources_visible;
        sum.sources_culled += s.sources_culled;
        sum.sources_occluded += s.sources_occluded;
        sum.occlusion_rays += s.occlusion_rays;
        sum.occlusion_time_s += s.occlusion_time_s;
    }
    for (path, value) in DIAGNOSTICS {
        diagnostics.add_measurement(&path, || value(&sum));
    }
}
