//! One PSF computation, owned, for a pool thread: the micro patch of the
//! residue × the pupil, foreshortened by the incidence, transformed on the
//! CPU (the optics crate) or the GPU (the Bevy-free kernels), per
//! wavelength if spectral, normalised, and baked into its texture.

use super::cache::PsfInputs;
use super::gpu_mask::{DeviceMask, device_mask_psfs, fresnel_holds_for_any_mask};
use super::gpu_support::GpuContext;
use super::multiscale_job::WideGlare;
use super::spectral_job::{SPECTRAL_START_M, band_and_source, colour_on_device, spectral_glare, spectral_on_gpu};
use crate::gpu::{GpuWork, MAX_N, PassTimes};
use crate::maths::glare_psf::{AtlasHandle, GlarePsf, unit_sum};
use crate::maths::psf_texture::psf_texture;
use crate::settings::{GlareMethod, Windshield};
use std::sync::Arc;
use windshield_optics::cpu_clock::CpuSpan;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten};
use windshield_optics::spectral::{SpectralMethod, spectral_psf};
use windshield_optics::straylight::Eye;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::{
    Field, Grid, HELIUM_D_M, Method, OpticsError, Propagation, Propagator, fresnel_limit_m, masks,
};

/// A GPU transform's intensity, angular pitch (radians) and pass times.
type GpuTransform = (Vec<f32>, f64, (Option<PassTimes>, GpuWork));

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
    /// Half-width of a multi-scale PSF, radians (0: the single window).
    pub reach_rad: f64,
    /// Multi-scale only: each band of angles from the glass d·θ away.
    pub focused_observer: bool,
    /// Multi-scale only: the clean pupil's diffraction drawn.
    pub pupil_diffraction: bool,
    /// Multi-scale only: the eye's own glare added.
    pub eye: Option<Eye>,
    /// Run single-FFT transforms (monochrome, or spectral far field) here
    /// (None: the CPU).
    pub gpu: Option<Arc<GpuContext>>,
    /// Where a PSF whose mask the GPU makes is baked on the GPU instead of
    /// read back (the glare pass draws it; None: read back).
    pub resident: Option<AtlasHandle>,
    /// Whether a multi-scale PSF baked on the GPU reads its edge and peak
    /// back (see `PsfCache::edge_and_peak_sr`).
    pub measure_edge: bool,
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
            // A bright source's reach doubled per level, its drawn grid
            // with it (the same pitch), to the limits of both.
            reach_rad: (settings.glare_reach_rad as f64 * (1u32 << inputs.reach_level) as f64).min(20f64.to_radians()),
            focused_observer: settings.focused_observer,
            pupil_diffraction: settings.pupil_diffraction,
            // Validated with the Windshield: in range.
            eye: settings.eye_glare.and_then(|e| Eye::try_new(e.age_years as f64, e.pigmentation as f64).ok()),
            gpu,
            resident: None,
            measure_edge: true,
        }
    }

    /// Whether this job's PSF is multi-scale: far field with a reach (the
    /// CPU computes it; see `Windshield::glare_reach_rad`).
    /// The inputs of this job's multi-scale PSF.
    fn wide(&self) -> WideGlare<'_> {
        WideGlare {
            wipers: &self.wipers,
            glass_uv_m: [self.inputs.glass_uv_m.x as f64, self.inputs.glass_uv_m.y as f64],
            view: ObliqueView {
                incidence_rad: if self.refraction { self.inputs.incidence_rad as f64 } else { 0.0 },
                azimuth_rad: self.inputs.azimuth_rad as f64,
            },
            pupil_m: self.pupil_m,
            core_n: (self.n / 2).max(32),
            // Widened grids stop at 1024² (a 2048² one, 32 MiB of texture with
            // its mips, for one source): past that the pitch coarsens.
            n: (self.n << self.inputs.reach_level).min(1024.max(self.n)),
            reach_rad: self.reach_rad,
            observer_distance_m: if self.focused_observer { self.distance_m } else { 0.0 },
            pupil_diffraction: self.pupil_diffraction,
            eye: self.eye,
            spectral_samples: self.spectral_samples,
            spectrum: self.inputs.spectrum,
        }
    }

    pub(crate) fn multiscale(&self) -> bool {
        self.reach_rad > 0.0 && self.method == GlareMethod::Fraunhofer
    }

    /// Whether this is a multi-scale PSF the GPU computes and bakes into
    /// its atlas slot (a frame's such PSFs share one submission).
    pub(crate) fn gpu_multiscale(&self) -> bool {
        self.multiscale()
            && self.gpu.is_some()
            && self.resident.is_some()
            && super::gpu_multiscale::applies(&self.wide())
    }

    /// Whether this is a colour single window the GPU may make and bake
    /// (a frame's such PSFs share one submission).
    pub(crate) fn gpu_colour(&self) -> bool {
        self.spectral_samples > 1 && !self.multiscale() && self.gpu.is_some() && self.resident.is_some()
    }

    /// The PSF: micro patch × circular pupil, foreshortened by the
    /// incidence, propagated (per wavelength if spectral), normalised.
    pub(crate) fn run(self) -> Result<GlarePsf, OpticsError> {
        let start = std::time::Instant::now();
        let cpu = CpuSpan::start();
        let mut psf = self.compute()?;
        if !psf.is_resident() {
            psf.texture = Some(Arc::new(psf_texture(&psf)));
        }
        psf.compute_s = start.elapsed().as_secs_f32();
        psf.cpu_s = cpu.elapsed_s() as f32;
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
        (gpu_passes, gpu_work): (Option<PassTimes>, GpuWork),
    ) -> GlarePsf {
        let psf = GlarePsf::new(n, angular_pitch_rad, unit_sum(intensity), None, transmitted_fraction);
        GlarePsf { on_gpu: true, gpu_passes, gpu_work, ..psf }
    }

    /// Whether the GPU's single-FFT kernel computes this job's transform
    /// (monochrome; N within its plans; a distance at or beyond the
    /// single-FFT Fresnel limit, the CPU's angular spectrum below it).
    fn gpu_kernel_applies(&self, mask: &Field<f32>, method: Method) -> bool {
        !self.multiscale()
            && self.spectral_samples <= 1
            && self.n <= MAX_N
            && (method == Method::Fraunhofer || self.distance_m >= fresnel_limit_m(mask, HELIUM_D_M))
    }

    /// This job's mask as the GPU makes it, where the GPU makes it: the
    /// monochrome single-FFT transforms of [`PsfJob::gpu_kernel_applies`]
    /// and the colour far field baked on the GPU,
    /// at a distance where the single FFT holds for any mask in the pupil,
    /// over a patch small enough against the blades' radii for the GPU's
    /// angle series. Everywhere else the CPU makes the mask.
    fn device_mask(&self) -> Option<DeviceMask<'_>> {
        let pitch = self.pupil_m / self.n as f64;
        // A colour single window is made on the GPU where it stays there;
        // with the Fresnel phase its shortest wavelength, whose single-FFT
        // limit is the largest, bounds the distance.
        let colour = self.spectral_samples > 1;
        let shortest = if colour { SPECTRAL_START_M } else { HELIUM_D_M };
        let fresnel_ok = fresnel_holds_for_any_mask(self.n, pitch, shortest, self.distance_m);
        if self.multiscale()
            || (colour && self.resident.is_none())
            || self.n > MAX_N
            || (self.method == GlareMethod::Fresnel && !fresnel_ok)
        {
            return None;
        }
        let uv = [self.inputs.glass_uv_m.x as f64, self.inputs.glass_uv_m.y as f64];
        let layout = self.wipers.micro_patch_layout(uv, self.pupil_m, self.n).ok()?;
        let view = if self.refraction {
            ObliqueView { incidence_rad: self.inputs.incidence_rad as f64, azimuth_rad: self.inputs.azimuth_rad as f64 }
        } else {
            ObliqueView::NORMAL
        };
        Some(DeviceMask { wipers: &self.wipers, layout, view: view.validate().ok()? })
    }

    /// The PSFs of jobs whose masks the GPU makes ([`PsfJob::device_mask`]),
    /// all of one side, method and distance.
    fn on_device(jobs: &[&PsfJob], masks: Vec<DeviceMask>, gpu: &GpuContext) -> Result<Vec<GlarePsf>, String> {
        let job = jobs[0];
        if job.spectral_samples > 1 {
            let atlas = job.resident.as_ref().ok_or("a colour PSF made on the GPU stays there: no atlas")?;
            let masks = masks.into_iter().zip(jobs).map(|(m, j)| (m, j.inputs.spectrum)).collect();
            let fresnel = job.method == GlareMethod::Fresnel;
            let grid = (job.n, job.pupil_m / job.n as f64, job.distance_m);
            return colour_on_device(gpu, masks, grid, job.spectral_samples, fresnel, atlas);
        }
        let (n, chirp) = (job.n, job.method != GlareMethod::Fraunhofer);
        let pitch = job.pupil_m / n as f64;
        let bake = job.resident.as_ref();
        let (psfs, passes, work) = device_mask_psfs(gpu, &masks, n, pitch, HELIUM_D_M, job.distance_m, chirp, bake)?;
        // Single-FFT Fresnel and far field: observation pitch λd/(NΔx).
        let angular_pitch = HELIUM_D_M / (n as f64 * pitch);
        // The batch's work on its first PSF: sums stay right.
        let works = std::iter::once(work).chain(std::iter::repeat(GpuWork::default()));
        Ok(psfs
            .into_iter()
            .zip(works)
            .map(|(p, w)| match p.resident {
                // Its samples stay on the GPU, in its atlas slot.
                Some(slot) => {
                    let psf = GlarePsf::new(n, angular_pitch, Vec::new(), None, 0.0);
                    GlarePsf { on_gpu: true, gpu_passes: passes, gpu_work: w, resident: Some(Arc::new(slot)), ..psf }
                }
                None => Self::from_gpu(n, &p.intensity, angular_pitch, p.transmitted_fraction, (passes, w)),
            })
            .collect())
    }

    /// Several jobs' PSFs with one batched GPU transform per plan-full
    /// (the frame's changed sources, [`crate::gpu::GpuPsf::psf_batch_blocking`]); jobs
    /// the kernel does not apply to, or whose batch failed, run as
    /// [`PsfJob::run`] does (the failure kept in `gpu_error`). Each PSF's
    /// `compute_s` is its share of the batch's time.
    pub(crate) fn run_batch(jobs: Vec<PsfJob>, gpu: Arc<GpuContext>) -> Vec<Result<GlarePsf, OpticsError>> {
        let start = std::time::Instant::now();
        let cpu = CpuSpan::start();
        let mut out: Vec<Option<Result<GlarePsf, OpticsError>>> = (0..jobs.len()).map(|_| None).collect();
        let mut gpu_errors: Vec<Option<String>> = vec![None; jobs.len()];
        // Masks the GPU makes, batched by what one transform shares: N,
        // pupil, chirp, distance. Their jobs never make a mask on the CPU.
        let mut device_masks: Vec<Option<DeviceMask>> = jobs.iter().map(|j| j.device_mask()).collect();
        let mut device_groups: Vec<((usize, u64, bool, u64, bool), Vec<usize>)> = Vec::new();
        for (i, job) in jobs.iter().enumerate() {
            if device_masks[i].is_some() {
                let key = (
                    job.n,
                    job.pupil_m.to_bits(),
                    job.method != GlareMethod::Fraunhofer,
                    job.distance_m.to_bits(),
                    job.resident.is_some(),
                );
                match device_groups.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, v)) => v.push(i),
                    None => device_groups.push((key, vec![i])),
                }
            }
        }
        for (_, members) in device_groups {
            let masks = members.iter().filter_map(|&i| device_masks[i].take()).collect();
            let group: Vec<&PsfJob> = members.iter().map(|&i| &jobs[i]).collect();
            match Self::on_device(&group, masks, &gpu) {
                Ok(psfs) => members.iter().zip(psfs).for_each(|(&i, psf)| out[i] = Some(Ok(psf))),
                Err(e) => members.iter().for_each(|&i| gpu_errors[i] = Some(e.clone())),
            }
        }
        // Multi-scale PSFs the GPU computes: one encoder and one submission
        // for all of them.
        let wide: Vec<(usize, WideGlare)> =
            jobs.iter().enumerate().filter(|(_, j)| j.gpu_multiscale()).map(|(i, j)| (i, j.wide())).collect();
        if let Some(atlas) = wide.first().and_then(|(i, _)| jobs[*i].resident.as_ref()) {
            let batch: Vec<(&WideGlare, bool)> = wide.iter().map(|(i, w)| (w, jobs[*i].measure_edge)).collect();
            match super::gpu_multiscale::resident_psfs(&batch, &gpu, atlas) {
                Ok(psfs) => {
                    for ((i, _), psf) in wide.iter().zip(psfs) {
                        match psf {
                            Ok(psf) => out[*i] = Some(Ok(psf)),
                            Err(e) => gpu_errors[*i] = Some(e),
                        }
                    }
                }
                Err(e) => wide.iter().for_each(|(i, _)| gpu_errors[*i] = Some(e.clone())),
            }
        }
        // The rest make their masks on the CPU (a failed device batch too,
        // then with its error kept and no second GPU try).
        let prepared: Vec<Option<Result<Prepared, OpticsError>>> = jobs
            .iter()
            .zip(&out)
            .zip(&gpu_errors)
            .map(|((j, done), failed)| (done.is_none() && failed.is_none() && !j.multiscale()).then(|| j.prepare()))
            .collect();
        // Batched by what one transform shares: N, pitch, chirp.
        let mut groups: Vec<((usize, u64, bool), Vec<usize>)> = Vec::new();
        for (i, (job, p)) in jobs.iter().zip(&prepared).enumerate() {
            if let Some(Ok((mask, _, method))) = p
                && job.gpu_kernel_applies(mask, *method)
            {
                let key = (job.n, mask.grid().pitch_m().to_bits(), *method != Method::Fraunhofer);
                match groups.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, v)) => v.push(i),
                    None => groups.push((key, vec![i])),
                }
            }
        }
        for ((n, pitch_bits, chirp), members) in groups {
            let pitch = f64::from_bits(pitch_bits);
            let distance = jobs[members[0]].distance_m;
            let result = gpu.with_plan(n, |plan, queue| {
                let mut psfs = Vec::with_capacity(members.len());
                for chunk in members.chunks(plan.batch()) {
                    // Only prepared jobs were grouped: every member is Ok.
                    let data: Vec<Vec<[f32; 2]>> = chunk
                        .iter()
                        .filter_map(|&i| prepared[i].as_ref().and_then(|p| p.as_ref().ok()))
                        .map(|(m, ..)| m.data().iter().map(|z| [z.re, z.im]).collect())
                        .collect();
                    let refs: Vec<&[[f32; 2]]> = data.iter().map(|v| v.as_slice()).collect();
                    let got = plan.psf_batch_blocking(queue, &refs, pitch, HELIUM_D_M, distance, chirp)?;
                    let passes = plan.last_pass_times();
                    // The chunk's work on its first PSF: sums stay right.
                    let works = std::iter::once(plan.last_work()).chain(std::iter::repeat(GpuWork::default()));
                    psfs.extend(got.into_iter().zip(works).map(|(g, w)| (g, (passes, w))));
                }
                Ok(psfs)
            });
            match result {
                Ok(psfs) => {
                    for (&i, (intensity, passes)) in members.iter().zip(psfs) {
                        let Some(Ok((_, fraction, _))) = &prepared[i] else { continue };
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
        let cpu_share = cpu.elapsed_s() as f32 / batched as f32;
        jobs.into_iter()
            .zip(prepared)
            .zip(out)
            .zip(gpu_errors)
            .map(|(((job, prepared), done), gpu_error)| match done {
                Some(Ok(mut psf)) => {
                    psf.compute_s = share;
                    psf.cpu_s = cpu_share;
                    // A resident PSF has no texture to make: no clock is read
                    // for it (a thread clock is a system call, about 1.5 µs
                    // here, two a PSF were 4 % of a frame's batch).
                    if !psf.is_resident() {
                        let t = CpuSpan::start();
                        psf.texture = Some(Arc::new(psf_texture(&psf)));
                        psf.cpu_s += t.elapsed_s() as f32;
                    }
                    Ok(psf)
                }
                _ => {
                    let t = std::time::Instant::now();
                    let cpu = CpuSpan::start();
                    let mut psf = if job.multiscale() {
                        // A PSF the GPU batch refused is not tried there again.
                        let psf = match gpu_error {
                            Some(e) => GlarePsf { gpu_error: Some(e), ..super::multiscale_job::run(&job.wide())? },
                            None => job.multiscale_psf()?,
                        };
                        if psf.is_resident() {
                            return Ok(GlarePsf {
                                compute_s: t.elapsed().as_secs_f32(),
                                cpu_s: cpu.elapsed_s() as f32,
                                ..psf
                            });
                        }
                        psf
                    } else {
                        let prepared = match prepared {
                            Some(p) => p,
                            None => job.prepare(),
                        };
                        job.finish(prepared?, gpu_error, false)?
                    };
                    psf.texture = Some(Arc::new(psf_texture(&psf)));
                    psf.compute_s = t.elapsed().as_secs_f32();
                    psf.cpu_s = cpu.elapsed_s() as f32;
                    Ok(psf)
                }
            })
            .collect()
    }

    fn compute(self) -> Result<GlarePsf, OpticsError> {
        if self.multiscale() {
            return self.multiscale_psf();
        }
        let mut gpu_error = None;
        if let (Some(gpu), Some(mask)) = (&self.gpu, self.device_mask()) {
            match Self::on_device(&[&self], vec![mask], gpu) {
                Ok(mut psfs) => return Ok(psfs.remove(0)),
                Err(e) => gpu_error = Some(e),
            }
        }
        let prepared = self.prepare()?;
        let try_gpu = gpu_error.is_none();
        self.finish(prepared, gpu_error, try_gpu)
    }

    /// The multi-scale PSF: on the GPU and baked there where the job has a
    /// GPU and an atlas and the GPU computes it
    /// ([`super::gpu_multiscale::applies`]), else on the CPU (then with the
    /// GPU's failure kept in `gpu_error`).
    fn multiscale_psf(&self) -> Result<GlarePsf, OpticsError> {
        let wide = self.wide();
        let mut gpu_error = None;
        if let (Some(gpu), Some(atlas)) = (&self.gpu, &self.resident)
            && super::gpu_multiscale::applies(&wide)
        {
            match super::gpu_multiscale::resident_psf(&wide, gpu, atlas, self.measure_edge) {
                Ok(psf) => return Ok(psf),
                Err(e) => gpu_error = Some(e),
            }
        }
        let psf = super::multiscale_job::run(&wide)?;
        Ok(GlarePsf { gpu_error, ..psf })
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
        let (band, source) = band_and_source(self.spectral_samples, self.inputs.spectrum)?;
        // In the far field one FFT rescaled per wavelength is exact (and
        // 1.6× faster at 16 wavelengths, docs/ACCURACY.md); with the Fresnel
        // phase it errs by ~17 %, so Fresnel runs a transform per wavelength.
        let strategy =
            if method == Method::Fraunhofer { SpectralMethod::Rescale } else { SpectralMethod::PerWavelength };
        let (mut on_gpu, mut gpu_passes, mut gpu_work) = (false, None, GpuWork::default());
        let gpu_spectral = match (&self.gpu, strategy) {
            // Not again where the GPU failed this PSF already.
            (Some(gpu), SpectralMethod::Rescale) if n <= MAX_N && gpu_error.is_none() => {
                match spectral_on_gpu(gpu, &mask32, self.distance_m, &band, &source) {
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
            Some((s, (passes, work))) => {
                (on_gpu, gpu_passes, gpu_work) = (true, passes, work);
                s
            }
            None => spectral_psf(&mask32, self.distance_m, &band, &source, method, strategy)?,
        };
        // Each sample's share of the light through the mask (not of what the
        // window keeps): the GPU bakes the same glare in closed form.
        // The core as a single window's (`GlarePsf::new`).
        let (intensity, rgb) = spectral_glare(&s, mask32.energy(), &band, &source, 2);
        let psf = GlarePsf::new(n, s.grid.pitch_m() / self.distance_m, intensity, Some(rgb), transmitted_fraction);
        let ffts = if strategy == SpectralMethod::Rescale { 1 } else { self.spectral_samples as usize };
        Ok(GlarePsf { ffts, on_gpu, gpu_passes, gpu_work, gpu_error, ..psf })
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
    ) -> Result<Option<GpuTransform>, String> {
        let n = self.n;
        let chirp = method != Method::Fraunhofer;
        if n > MAX_N || (chirp && self.distance_m < fresnel_limit_m(mask, HELIUM_D_M)) {
            return Ok(None);
        }
        let pitch = mask.grid().pitch_m();
        let (intensity, passes) = gpu.with_plan(n, |plan, queue| {
            let data: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re, z.im]).collect();
            let intensity = plan.psf_blocking(queue, &data, pitch, HELIUM_D_M, self.distance_m, chirp)?;
            Ok((intensity, (plan.last_pass_times(), plan.last_work())))
        })?;
        // Single-FFT Fresnel and far field: observation pitch λd/(NΔx).
        Ok(Some((intensity, HELIUM_D_M / (n as f64 * pitch), passes)))
    }
}
