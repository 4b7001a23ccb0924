//! [`GlarePsf`]: one source's PSF as the plugin keeps and draws it.

use crate::gpu::{AtlasSlot, GlareAtlas, GpuWork, PassTimes, PendingEdge};
use bevy::prelude::Resource;
use std::sync::{Arc, Mutex};

/// The device's glare atlas, shared by the render world's glare pass (which
/// fills slots from CPU PSFs and draws them) and the PSF jobs (which bake
/// GPU PSFs into slots on the GPU): a resource in both worlds, holding one
/// atlas, made by whichever needs it first.
#[derive(Resource, Clone, Default)]
pub struct AtlasHandle(pub(crate) Arc<Mutex<Option<GlareAtlas>>>);

impl AtlasHandle {
    /// Runs `work` on the atlas of `device`, made if there is none or if the
    /// one there is another device's (a device lost and made again).
    pub(crate) fn with<R>(&self, device: &wgpu::Device, work: impl FnOnce(&mut GlareAtlas) -> R) -> Result<R, String> {
        let mut atlas = self.0.lock().map_err(|_| "glare atlas poisoned".to_string())?;
        if atlas.as_ref().is_none_or(|a| a.device() != device) {
            *atlas = Some(GlareAtlas::new(device));
        }
        Ok(work(atlas.as_mut().ok_or("glare atlas missing")?))
    }
}

/// A PSF's slot in the atlas, freed when the last holder drops it.
pub struct ResidentSlot {
    pub(crate) atlas: AtlasHandle,
    /// The atlas it was given by (a newer atlas never frees it).
    pub(crate) atlas_id: u64,
    pub(crate) slot: AtlasSlot,
}

impl Drop for ResidentSlot {
    fn drop(&mut self) {
        if let Ok(mut atlas) = self.atlas.0.lock()
            && let Some(a) = atlas.as_mut().filter(|a| a.id() == self.atlas_id)
        {
            a.remove(self.slot);
        }
    }
}

impl std::fmt::Debug for ResidentSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ResidentSlot {{ atlas {}, {:?} }}", self.atlas_id, self.slot)
    }
}

impl PartialEq for ResidentSlot {
    fn eq(&self, o: &Self) -> bool {
        self.atlas_id == o.atlas_id && self.slot == o.slot
    }
}

/// A source's glare PSF, ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct GlarePsf {
    /// Samples per side.
    pub n: usize,
    /// Angular pitch of the samples, radians (the shortest wavelength's for
    /// spectral PSFs). Index ⌊n/2⌋ is the source's direction.
    pub angular_pitch_rad: f64,
    /// Luminance-like intensity per sample (Y for spectral PSFs),
    /// normalised to sum to 1 over the grid (an opaque patch gives zeros).
    pub intensity: Vec<f32>,
    /// Linear Rec.709 per sample with the same normalisation (spectral only).
    pub rgb: Option<Vec<[f32; 3]>>,
    /// Fraction of the light the patch transmits (Σ|t|² / pupil area).
    pub transmitted_fraction: f32,
    /// Half-width of the direct image (the core, which the scene draws
    /// itself) around index ⌊n/2⌋, samples: 2 (±2.5 λ/D) for a single-window
    /// PSF, 0 for a multi-scale one (its centre sample holds the core).
    pub core_half_width: usize,
    /// Whether the drawn glare is tapered to zero at the window's edge: a
    /// single-window PSF ends where its samples do, mid-glare; a
    /// multi-scale one ends at its reach, where the light has fallen to
    /// nothing visible, and is drawn as it is.
    pub edge_taper: bool,
    /// The brightest glare within the outer tenth of the reach over the
    /// brightest glare (the core left out): how much of the streak is still
    /// there where the drawing ends. 0 for a tapered single window.
    pub edge_over_peak: f32,
    /// 2-D FFTs this PSF took.
    pub ffts: usize,
    /// CPU time the computation took (one thread of the pool), seconds;
    /// with the transform on the GPU, including the wait for it.
    pub compute_s: f32,
    /// CPU time the computation took on its thread, seconds: as
    /// `compute_s` without the waits (for the GPU, for a batch's other
    /// members' share); wall-clock time where the system keeps no thread
    /// clock.
    pub cpu_s: f32,
    /// The readbacks, uploaded bytes and dispatches of its GPU work (a
    /// batch's all on its first PSF, so that sums over PSFs are right).
    pub gpu_work: GpuWork,
    /// Whether the transform ran on the GPU.
    pub on_gpu: bool,
    /// The GPU time of each of its passes, where the device times them.
    pub gpu_passes: Option<PassTimes>,
    /// Why the GPU was asked and the CPU did it (the PSF is still right).
    pub gpu_error: Option<String>,
    /// Its glare texture (Rgba16Float bytes) and peak, made by the job so
    /// that the frame only uploads it.
    pub(crate) texture: Option<Arc<(Vec<u8>, f32)>>,
    /// Where a PSF that never left the GPU lives: baked into this atlas
    /// slot there (see [`GlarePsf::is_resident`]).
    pub(crate) resident: Option<Arc<ResidentSlot>>,
    /// A resident multi-scale PSF's edge over peak and brightest sample
    /// (sr⁻¹), read back without a wait (see [`GlarePsf::edge_and_peak_sr`]).
    pub(crate) pending_edge: Option<Arc<PendingEdge>>,
}

impl GlarePsf {
    /// A PSF from unit-sum samples, with the bookkeeping of a CPU one (one
    /// FFT, no GPU, no time or texture yet); callers override the rest.
    pub(crate) fn new(
        n: usize,
        angular_pitch_rad: f64,
        intensity: Vec<f32>,
        rgb: Option<Vec<[f32; 3]>>,
        transmitted_fraction: f32,
    ) -> Self {
        Self {
            n,
            angular_pitch_rad,
            intensity,
            rgb,
            transmitted_fraction,
            core_half_width: 2,
            edge_taper: true,
            edge_over_peak: 0.0,
            ffts: 1,
            compute_s: 0.0,
            cpu_s: 0.0,
            gpu_work: GpuWork::default(),
            on_gpu: false,
            gpu_passes: None,
            gpu_error: None,
            texture: None,
            resident: None,
            pending_edge: None,
        }
    }

    /// A resident multi-scale PSF's edge over its peak and its brightest
    /// drawn sample, sr⁻¹, once they are back from the GPU (a frame or so
    /// after it is drawn); None before, and for every other PSF.
    pub fn edge_and_peak_sr(&self) -> Option<[f32; 2]> {
        self.pending_edge.as_ref().and_then(|p| p.get())
    }

    /// [`GlarePsf::edge_and_peak_sr`], waiting for the GPU where they are
    /// on their way (frames that depend on the inputs alone).
    pub(crate) fn wait_edge_and_peak_sr(&self) -> Option<[f32; 2]> {
        self.pending_edge.as_ref().and_then(|p| p.wait())
    }

    /// Whether this PSF lives on the GPU only: computed there and baked
    /// into its atlas slot there, never read back. Its `intensity` is then
    /// empty and its `transmitted_fraction` 0 (the slot holds its
    /// brightness); the glare pass draws it, the convolution does not use
    /// it.
    pub fn is_resident(&self) -> bool {
        self.resident.is_some()
    }
}

/// `v` scaled to unit sum, summed in f64 (all zeros stay zeros).
pub(crate) fn unit_sum(v: &[f32]) -> Vec<f32> {
    let total: f64 = v.iter().map(|x| *x as f64).sum();
    let scale = if total > 0.0 { 1.0 / total } else { 0.0 };
    v.iter().map(|x| (*x as f64 * scale) as f32).collect()
}
