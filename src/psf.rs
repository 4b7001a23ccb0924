//! The CPU PSF path: each visible source's PSF, computed through the optics
//! crate on Bevy's async compute pool (never blocking the frame) and cached
//! until its patch is swept, its incidence moves, or a setting it depends
//! on changes. The GPU path (issue 6) is checked against this one.

use crate::gpu_psf::{GpuContext, GpuPsfContext, GpuPsfSupport, PsfCompute};
use crate::render::fft::{MAX_N, PassTimes};
use crate::settings::{GlareMethod, SourceSpectrumKind, Windshield};
use crate::sources::VisibleGlare;
use crate::state::WindshieldState;
use crate::stats::WindshieldStats;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use std::sync::Arc;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten};
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, SpectralPsf, common_grid, spectral_psf};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::{
    Field, Grid, HELIUM_D_M, Method, OpticsError, Propagation, Propagator, fresnel_limit_m, masks,
};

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
    /// 2-D FFTs this PSF took.
    pub ffts: usize,
    /// CPU time the computation took (one thread of the pool), seconds;
    /// with the transform on the GPU, including the wait for it.
    pub compute_s: f32,
    /// Whether the transform ran on the GPU.
    pub on_gpu: bool,
    /// The GPU time of each of its passes, where the device times them.
    pub gpu_passes: Option<PassTimes>,
    /// Why the GPU was asked and the CPU did it (the PSF is still right).
    pub gpu_error: Option<String>,
    /// Its glare texture (Rgba16Float bytes) and peak, made by the job so
    /// that the frame only uploads it.
    pub(crate) texture: Option<Arc<(Vec<u8>, f32)>>,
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
            ffts: 1,
            compute_s: 0.0,
            on_gpu: false,
            gpu_passes: None,
            gpu_error: None,
            texture: None,
        }
    }
}

/// `v` scaled to unit sum, summed in f64 (all zeros stay zeros).
fn unit_sum(v: &[f32]) -> Vec<f32> {
    let total: f64 = v.iter().map(|x| *x as f64).sum();
    let scale = if total > 0.0 { 1.0 / total } else { 0.0 };
    v.iter().map(|x| (*x as f64 * scale) as f32).collect()
}

/// When the CPU PSFs are waited for.
///
/// `Background` (the default) never blocks a frame: a changed source shows
/// its previous PSF until the new one is ready, so what appears depends on
/// the machine's speed. `WithinFrame` waits for every PSF started this
/// frame (still spread over the async pool's threads): frames are then a
/// function of the inputs and the time step only, for recording,
/// regression pictures and tests.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PsfScheduling {
    /// Results are picked up in a later frame when they are done.
    #[default]
    Background,
    /// Results are used in the frame that asked for them.
    WithinFrame,
}

/// What a PSF was computed for: recompute when it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PsfInputs {
    pub glass_uv_m: Vec2,
    pub incidence_rad: f32,
    pub azimuth_rad: f32,
    pub spectrum: SourceSpectrumKind,
    pub settings_key: [u64; 12],
}

/// One source's cache entry.
pub(crate) struct SourceRecord {
    pub inputs: PsfInputs,
    pub psf: Option<Arc<GlarePsf>>,
    pub task: Option<Task<Result<GlarePsf, OpticsError>>>,
    /// Its PSF is being computed in one of the state's [`PsfBatch`]es.
    pub batched: bool,
    pub stale: bool,
}

/// Several sources' PSFs computed by one task, the GPU transforms batched.
pub(crate) struct PsfBatch {
    sources: Vec<Entity>,
    task: Task<Vec<Result<GlarePsf, OpticsError>>>,
}

/// A job's mask ready to transform: patch × pupil, foreshortened, f32; its
/// transmitted fraction; the method.
type Prepared = (Field<f32>, f32, Method);

/// Everything a PSF computation needs, owned, for a background task.
pub(crate) struct PsfJob {
    pub wipers: WiperSystem,
    pub inputs: PsfInputs,
    pub method: GlareMethod,
    pub pupil_m: f64,
    pub n: usize,
    pub distance_m: f64,
    pub spectral_samples: u32,
    pub refraction: bool,
    /// Run single-FFT transforms (monochrome, or spectral far field) here
    /// (None: the CPU).
    pub gpu: Option<Arc<GpuContext>>,
}

impl PsfJob {
    pub(crate) fn new(
        settings: &Windshield,
        wipers: &WiperSystem,
        inputs: PsfInputs,
        gpu: Option<Arc<GpuContext>>,
    ) -> Self {
        Self {
            wipers: wipers.clone(),
            inputs,
            method: settings.method,
            pupil_m: settings.pupil_diameter_m as f64,
            n: settings.patch_resolution as usize,
            distance_m: settings.distance_m as f64,
            spectral_samples: settings.spectral_samples,
            refraction: settings.refraction,
            gpu,
        }
    }

    /// The PSF: micro patch × circular pupil, foreshortened by the
    /// incidence, propagated (per wavelength if spectral), normalised.
    pub(crate) fn run(self) -> Result<GlarePsf, OpticsError> {
        let start = std::time::Instant::now();
        let mut psf = self.compute()?;
        psf.texture = Some(Arc::new(crate::draw::psf_texture(&psf)));
        psf.compute_s = start.elapsed().as_secs_f32();
        Ok(psf)
    }

    /// The patch × pupil, foreshortened, in f32; its transmitted fraction
    /// (Σ|t|² / pupil area); the optics method.
    fn prepare(&self) -> Result<Prepared, OpticsError> {
        let n = self.n;
        let uv = [self.inputs.glass_uv_m.x as f64, self.inputs.glass_uv_m.y as f64];
        let patch = self.wipers.micro_patch(uv, self.pupil_m, n, None, HELIUM_D_M)?;
        let pupil = masks::disc(n, n as f64, 2);
        let data = patch.data().iter().zip(&pupil).map(|(t, p)| t * *p).collect();
        let mut mask = Field::try_transmittance(Grid::try_new(n, self.pupil_m / n as f64)?, data)?;
        if self.refraction {
            let view = ObliqueView {
                incidence_rad: self.inputs.incidence_rad as f64,
                azimuth_rad: self.inputs.azimuth_rad as f64,
            };
            mask = foreshorten(&mask, view)?;
        }
        let pupil_energy: f64 = pupil.iter().map(|p| p * p).sum::<f64>() * (self.pupil_m / n as f64).powi(2);
        let transmitted_fraction = if pupil_energy > 0.0 { (mask.energy() / pupil_energy) as f32 } else { 0.0 };
        let method = match self.method {
            GlareMethod::Fraunhofer => Method::Fraunhofer,
            GlareMethod::Fresnel => Method::Fresnel,
        };
        Ok((mask.cast::<f32>(), transmitted_fraction, method))
    }

    /// A monochrome GPU result as a unit-sum [`GlarePsf`].
    fn from_gpu(
        n: usize,
        intensity: &[f32],
        angular_pitch_rad: f64,
        transmitted_fraction: f32,
        gpu_passes: Option<PassTimes>,
    ) -> GlarePsf {
        let psf = GlarePsf::new(n, angular_pitch_rad, unit_sum(intensity), None, transmitted_fraction);
        GlarePsf { on_gpu: true, gpu_passes, ..psf }
    }

    /// Whether the GPU's single-FFT kernel computes this job's transform
    /// (monochrome; N within its plans; a distance at or beyond the
    /// single-FFT Fresnel limit, the CPU's angular spectrum below it).
    fn gpu_kernel_applies(&self, mask: &Field<f32>, method: Method) -> bool {
        self.spectral_samples <= 1
            && self.n <= MAX_N
            && (method == Method::Fraunhofer || self.distance_m >= fresnel_limit_m(mask, HELIUM_D_M))
    }

    /// Several jobs' PSFs with one batched GPU transform per plan-full
    /// (the frame's changed sources, [`GpuPsf::psf_batch_blocking`]); jobs
    /// the kernel does not apply to, or whose batch failed, run as
    /// [`PsfJob::run`] does (the failure kept in `gpu_error`). Each PSF's
    /// `compute_s` is its share of the batch's time.
    pub(crate) fn run_batch(jobs: Vec<PsfJob>, gpu: Arc<GpuContext>) -> Vec<Result<GlarePsf, OpticsError>> {
        let start = std::time::Instant::now();
        let mut out: Vec<Option<Result<GlarePsf, OpticsError>>> = (0..jobs.len()).map(|_| None).collect();
        let prepared: Vec<Result<Prepared, OpticsError>> = jobs.iter().map(|j| j.prepare()).collect();
        // Batched by what one transform shares: N, pitch, chirp.
        let mut groups: Vec<((usize, u64, bool), Vec<usize>)> = Vec::new();
        for (i, (job, p)) in jobs.iter().zip(&prepared).enumerate() {
            if let Ok((mask, _, method)) = p
                && job.gpu_kernel_applies(mask, *method)
            {
                let key = (job.n, mask.grid().pitch_m().to_bits(), *method != Method::Fraunhofer);
                match groups.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, v)) => v.push(i),
                    None => groups.push((key, vec![i])),
                }
            }
        }
        let mut gpu_errors: Vec<Option<String>> = vec![None; jobs.len()];
        for ((n, pitch_bits, chirp), members) in groups {
            let pitch = f64::from_bits(pitch_bits);
            let distance = jobs[members[0]].distance_m;
            let result = gpu.plan(n).and_then(|(plan, device, queue)| {
                let plan = plan.lock().map_err(|_| "GPU plan poisoned".to_string())?;
                let mut psfs = Vec::with_capacity(members.len());
                for chunk in members.chunks(plan.batch()) {
                    // Only prepared jobs were grouped: every member is Ok.
                    let data: Vec<Vec<[f32; 2]>> = chunk
                        .iter()
                        .filter_map(|&i| prepared[i].as_ref().ok())
                        .map(|(m, ..)| m.data().iter().map(|z| [z.re, z.im]).collect())
                        .collect();
                    let refs: Vec<&[[f32; 2]]> = data.iter().map(|v| v.as_slice()).collect();
                    let got = plan.psf_batch_blocking(device, queue, &refs, pitch, HELIUM_D_M, distance, chirp)?;
                    let passes = plan.last_pass_times();
                    psfs.extend(got.into_iter().map(|g| (g, passes)));
                }
                Ok(psfs)
            });
            match result {
                Ok(psfs) => {
                    for (&i, (intensity, passes)) in members.iter().zip(psfs) {
                        let Ok((_, fraction, _)) = &prepared[i] else { continue };
                        // Single-FFT Fresnel and far field: observation pitch λd/(NΔx).
                        let angular_pitch = HELIUM_D_M / (n as f64 * pitch);
                        out[i] = Some(Ok(Self::from_gpu(n, &intensity, angular_pitch, *fraction, passes)));
                    }
                }
                Err(e) => members.iter().for_each(|&i| gpu_errors[i] = Some(e.clone())),
            }
        }
        let batched = out.iter().filter(|o| o.is_some()).count().max(1);
        let share = start.elapsed().as_secs_f32() / batched as f32;
        jobs.into_iter()
            .zip(prepared)
            .zip(out)
            .zip(gpu_errors)
            .map(|(((job, prepared), done), gpu_error)| match done {
                Some(Ok(mut psf)) => {
                    psf.texture = Some(Arc::new(crate::draw::psf_texture(&psf)));
                    psf.compute_s = share;
                    Ok(psf)
                }
                _ => {
                    let t = std::time::Instant::now();
                    let mut psf = job.finish(prepared?, gpu_error, false)?;
                    psf.texture = Some(Arc::new(crate::draw::psf_texture(&psf)));
                    psf.compute_s = t.elapsed().as_secs_f32();
                    Ok(psf)
                }
            })
            .collect()
    }

    fn compute(self) -> Result<GlarePsf, OpticsError> {
        let prepared = self.prepare()?;
        self.finish(prepared, None, true)
    }

    /// The PSF of a prepared mask: on the GPU first where `try_gpu` and the
    /// job has one (monochrome), else the CPU.
    fn finish(
        self,
        (mask32, transmitted_fraction, method): Prepared,
        mut gpu_error: Option<String>,
        try_gpu: bool,
    ) -> Result<GlarePsf, OpticsError> {
        let n = self.n;
        if try_gpu
            && self.spectral_samples <= 1
            && let Some(gpu) = &self.gpu
        {
            match self.transform_on_gpu(gpu, &mask32, method) {
                Ok(Some((intensity, angular_pitch_rad, gpu_passes))) => {
                    return Ok(Self::from_gpu(n, &intensity, angular_pitch_rad, transmitted_fraction, gpu_passes));
                }
                Ok(None) => {}
                Err(e) => gpu_error = Some(e),
            }
        }
        if self.spectral_samples <= 1 {
            let method = if method == Method::Fresnel { Method::Auto } else { method };
            let psf =
                Propagator::<f32>::new(n)?.psf(&mask32, Propagation::try_new(HELIUM_D_M, self.distance_m)?, method)?;
            let out = GlarePsf::new(n, psf.angular_pitch_rad(), unit_sum(&psf.intensity), None, transmitted_fraction);
            return Ok(GlarePsf { gpu_error, ..out });
        }
        let band = Band::try_new(380e-9, 780e-9, self.spectral_samples as usize)?;
        let source = match self.inputs.spectrum {
            SourceSpectrumKind::Halogen => SourceSpectrum::IlluminantA,
            SourceSpectrumKind::Led => SourceSpectrum::WhiteLed,
            SourceSpectrumKind::Equal => SourceSpectrum::EqualEnergy,
        };
        // In the far field one FFT rescaled per wavelength is exact (and
        // 1.6× faster at 16 wavelengths, docs/ACCURACY.md); with the Fresnel
        // phase it errs by ~17 %, so Fresnel runs a transform per wavelength.
        let strategy =
            if method == Method::Fraunhofer { SpectralMethod::Rescale } else { SpectralMethod::PerWavelength };
        let (mut on_gpu, mut gpu_passes) = (false, None);
        let gpu_spectral = match (&self.gpu, strategy) {
            (Some(gpu), SpectralMethod::Rescale) if n <= MAX_N => {
                match Self::spectral_on_gpu(gpu, &mask32, self.distance_m, &band, &source) {
                    Ok(s) => Some(s),
                    Err(e) => {
                        gpu_error = Some(e);
                        None
                    }
                }
            }
            _ => None,
        };
        let s = match gpu_spectral {
            Some((s, passes)) => {
                (on_gpu, gpu_passes) = (true, passes);
                s
            }
            None => spectral_psf(&mask32, self.distance_m, &band, &source, method, strategy)?,
        };
        let total: f64 = s.xyz.iter().map(|v| v[1]).sum();
        let scale = if total > 0.0 { 1.0 / total } else { 0.0 };
        let intensity = s.xyz.iter().map(|v| (v[1] * scale) as f32).collect();
        let rgb =
            s.rgb().iter().map(|c| [(c[0] * scale) as f32, (c[1] * scale) as f32, (c[2] * scale) as f32]).collect();
        let psf = GlarePsf::new(n, s.grid.pitch_m() / self.distance_m, intensity, Some(rgb), transmitted_fraction);
        let ffts = if strategy == SpectralMethod::Rescale { 1 } else { self.spectral_samples as usize };
        Ok(GlarePsf { ffts, on_gpu, gpu_passes, gpu_error, ..psf })
    }

    /// The far-field spectral PSF on the GPU (one transform, rescaled and
    /// summed per wavelength there), as the optics crate's `SpectralPsf`.
    fn spectral_on_gpu(
        gpu: &GpuContext,
        mask: &Field<f32>,
        distance_m: f64,
        band: &Band,
        source: &SourceSpectrum,
    ) -> Result<(SpectralPsf, Option<PassTimes>), String> {
        let n = mask.grid().n();
        let (plan, device, queue) = gpu.plan(n)?;
        let plan = plan.lock().map_err(|_| "GPU plan poisoned".to_string())?;
        let data: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re, z.im]).collect();
        let xyz =
            plan.spectral_far_field_blocking(device, queue, &data, mask.grid().pitch_m(), distance_m, band, source)?;
        let grid = common_grid(mask.grid(), band, distance_m).map_err(|e| e.to_string())?;
        let xyz = xyz.iter().map(|v| [v[0] as f64, v[1] as f64, v[2] as f64]).collect();
        Ok((SpectralPsf { grid, distance_m, xyz }, plan.last_pass_times()))
    }

    /// The monochrome transform on the GPU: intensity and angular pitch,
    /// or None where the GPU kernel does not apply (N above its limit, or a
    /// distance below the single-FFT Fresnel limit, which the CPU's angular
    /// spectrum handles).
    fn transform_on_gpu(
        &self,
        gpu: &GpuContext,
        mask: &Field<f32>,
        method: Method,
    ) -> Result<Option<(Vec<f32>, f64, Option<PassTimes>)>, String> {
        let n = self.n;
        let chirp = method != Method::Fraunhofer;
        if n > MAX_N || (chirp && self.distance_m < fresnel_limit_m(mask, HELIUM_D_M)) {
            return Ok(None);
        }
        let pitch = mask.grid().pitch_m();
        let (plan, device, queue) = gpu.plan(n)?;
        let plan = plan.lock().map_err(|_| "GPU plan poisoned".to_string())?;
        let data: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re, z.im]).collect();
        let intensity = plan.psf_blocking(device, queue, &data, pitch, HELIUM_D_M, self.distance_m, chirp)?;
        // Single-FFT Fresnel and far field: observation pitch λd/(NΔx).
        Ok(Some((intensity, HELIUM_D_M / (n as f64 * pitch), plan.last_pass_times())))
    }
}

/// Takes one finished PSF into its source's record and the stats.
fn collect(
    record: &mut SourceRecord,
    source: Entity,
    result: Result<GlarePsf, OpticsError>,
    stats: &mut WindshieldStats,
    failures: &mut Vec<String>,
) {
    match result {
        Ok(psf) => {
            stats.psfs_completed += 1;
            stats.ffts_run += psf.ffts;
            stats.psf_cpu_time_s += psf.compute_s;
            stats.psfs_on_gpu += psf.on_gpu as usize;
            if let Some(p) = psf.gpu_passes {
                stats.psf_gpu_passes += p;
            }
            if let Some(e) = &psf.gpu_error {
                failures.push(format!("GPU PSF failed, computed on the CPU: {e}"));
            }
            record.psf = Some(Arc::new(psf));
        }
        Err(e) => failures.push(format!("PSF of source {source}: {e}")),
    }
}

/// Starts the PSFs that are stale and collects the finished ones (in the
/// same frame under [`PsfScheduling::WithinFrame`]). With a GPU, a frame's
/// monochrome jobs run as one batch.
pub fn compute_psfs(
    mut shields: Query<(Entity, &mut WindshieldState, &mut WindshieldStats, &mut VisibleGlare)>,
    scheduling: Option<Res<PsfScheduling>>,
    gpu: Option<Res<GpuPsfContext>>,
    support: Option<Res<GpuPsfSupport>>,
) {
    let wait = scheduling.is_some_and(|s| *s == PsfScheduling::WithinFrame);
    let hardware = support.is_some_and(|s| !s.software);
    for (shield, mut state, mut stats, mut visible) in &mut shields {
        let state = &mut *state;
        let gpu = match state.settings.psf_compute {
            PsfCompute::Cpu => None,
            PsfCompute::Gpu => gpu.as_ref().map(|g| g.0.clone()),
            PsfCompute::Auto => gpu.as_ref().filter(|_| hardware).map(|g| g.0.clone()),
        };
        let mut failures = Vec::new();
        let completed_before = stats.psfs_completed;
        // Monochrome jobs for the GPU start together: one batched transform
        // per pass instead of one chain of dispatches per source.
        let batchable = gpu.is_some() && state.settings.spectral_samples <= 1;
        // Two rounds when waiting: start every stale job, then wait for
        // them all (the pool runs them side by side meanwhile).
        for round in 0..if wait { 2 } else { 1 } {
            let mut finished = Vec::new();
            state.batches.retain_mut(|batch| {
                let ready = if wait && round == 1 {
                    Some(bevy::tasks::block_on(&mut batch.task))
                } else {
                    check_ready(&mut batch.task)
                };
                match ready {
                    Some(results) => {
                        finished.push((std::mem::take(&mut batch.sources), results));
                        false
                    }
                    None => true,
                }
            });
            for (sources, results) in finished {
                stats.psf_gpu_batches += 1;
                for (source, result) in sources.into_iter().zip(results) {
                    // A source that left the view meanwhile has no record.
                    if let Some(record) = state.sources.get_mut(&source) {
                        record.batched = false;
                        collect(record, source, result, &mut stats, &mut failures);
                    }
                }
            }
            let mut pending: Vec<(Entity, PsfJob)> = Vec::new();
            for (source, record) in state.sources.iter_mut() {
                let ready = match record.task.as_mut() {
                    Some(task) if wait && round == 1 => Some(bevy::tasks::block_on(task)),
                    Some(task) => check_ready(task),
                    None => None,
                };
                if let Some(result) = ready {
                    record.task = None;
                    collect(record, *source, result, &mut stats, &mut failures);
                }
                // A source that changes every frame (a passing car) must still
                // get PSFs: a running task is never cancelled; the newest inputs
                // start as soon as it finishes, its result is shown meanwhile.
                if round == 0 && record.stale && record.task.is_none() && !record.batched {
                    record.stale = false;
                    let job = PsfJob::new(&state.settings, &state.wipers, record.inputs, gpu.clone());
                    stats.psfs_started += 1;
                    if batchable {
                        record.batched = true;
                        pending.push((*source, job));
                    } else {
                        record.task = Some(AsyncComputeTaskPool::get().spawn(async move { job.run() }));
                    }
                }
            }
            match (pending.len(), &gpu) {
                (0, _) => {}
                (1, _) | (_, None) => {
                    for (source, job) in pending {
                        if let Some(record) = state.sources.get_mut(&source) {
                            record.batched = false;
                            record.task = Some(AsyncComputeTaskPool::get().spawn(async move { job.run() }));
                        }
                    }
                }
                (_, Some(gpu)) => {
                    let (sources, jobs): (Vec<Entity>, Vec<PsfJob>) = pending.into_iter().unzip();
                    let gpu = gpu.clone();
                    let task = AsyncComputeTaskPool::get().spawn(async move { PsfJob::run_batch(jobs, gpu) });
                    state.batches.push(PsfBatch { sources, task });
                }
            }
        }
        // What finished is drawn this frame, not the next.
        if stats.psfs_completed > completed_before {
            let visible = &mut *visible;
            for s in visible.sources.iter_mut().chain(visible.kernel.as_mut()) {
                if let Some(record) = state.sources.get(&s.entity) {
                    s.psf.clone_from(&record.psf);
                }
            }
        }
        for f in failures {
            if state.warned.insert(f.clone()) {
                warn!("windshield {shield}: {f}");
            }
        }
    }
}
