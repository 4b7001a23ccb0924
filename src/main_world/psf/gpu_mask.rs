//! PSFs whose masks never reach the CPU: the micro patch, the pupil and the
//! foreshortening computed on the GPU ([`crate::gpu::GpuResidue`]) straight
//! into a plan's mask buffer, then transformed there. The CPU's share is the
//! patch's layout (a few hundred polar coordinates of its boundary), the
//! submissions, and what it does with the intensity read back. The result
//! is the CPU job's PSF to f32 rounding (tests/gpu_kernels/residue.rs).
//!
//! Where the glare pass draws them, the PSFs are not read back at all:
//! each is baked into a slot of the device's glare atlas on the GPU (the
//! core removed, the window tapered, over its peak, f16 with its mips, its
//! scale τ·peak from Parseval), the masks, transform and bake of a
//! plan-full recorded into one encoder, so the CPU's share ends at one
//! submission.

use super::gpu_support::GpuContext;
use crate::gpu::{AtlasSlot, BakeJob, GlareAtlas, GpuResidue, GpuWork, ParamStage, PassTimes, PatchJob, PupilJob};
use crate::maths::glare_psf::{AtlasHandle, ResidentSlot};
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::spectral::{Band, SourceSpectrum, common_grid};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch_layout::PatchLayout;
use windshield_optics::{Grid, HELIUM_D_M};

/// One PSF's mask, as the GPU makes it.
pub(crate) struct DeviceMask<'a> {
    /// The wipers (a job's snapshot: its blades share the uploaded ones).
    pub wipers: &'a WiperSystem,
    /// The micro patch under the pupil.
    pub layout: PatchLayout,
    /// The direction the patch is seen from (normal without refraction).
    pub view: ObliqueView,
}

/// One PSF of [`device_mask_psfs`]: the intensity as `GpuPsf` gives it and
/// the mask's Σ|t|² over the clear pupil's; or, baked on the GPU, its slot
/// (no intensity, the fraction unknown to the CPU: 0).
pub(crate) struct DeviceMaskPsf {
    pub intensity: Vec<f32>,
    pub transmitted_fraction: f32,
    pub resident: Option<ResidentSlot>,
}

/// Half-width of a single window's core, samples (as the CPU's PSFs).
const CORE_HALF_WIDTH: u32 = 2;

/// Whether the single-FFT Fresnel transform holds at `distance_m` for any
/// mask inside the inscribed disc of an `n`-sample grid of pitch `pitch_m`:
/// the optics crate's limit `2·half_width·Δx²/λ` at the disc's half-width
/// `n/2`, which bounds every patch × pupil, foreshortened or not.
pub(crate) fn fresnel_holds_for_any_mask(n: usize, pitch_m: f64, wavelength_m: f64, distance_m: f64) -> bool {
    distance_m >= 2.0 * (n / 2) as f64 * pitch_m * pitch_m / wavelength_m
}

/// The PSFs of `masks`, all `n`×`n` on one grid (pitch `pitch_m`), at
/// `wavelength_m` and `distance_m`, with the Fresnel chirp where `chirp`,
/// a plan-full of masks at a time (their patches by two passes, their
/// pupils and foreshortening into their slots by one, then one batched
/// transform). With `bake` each plan-full's masks, transform and bake into
/// slots of that atlas are one submission; without, the masks are one and
/// the transform, read back, another. Returns the PSFs, the last batch's
/// pass times, and all of the work.
#[allow(clippy::too_many_arguments)]
pub(crate) fn device_mask_psfs(
    gpu: &GpuContext,
    masks: &[DeviceMask],
    n: usize,
    pitch_m: f64,
    wavelength_m: f64,
    distance_m: f64,
    chirp: bool,
    bake: Option<&AtlasHandle>,
) -> Result<(Vec<DeviceMaskPsf>, Option<PassTimes>, GpuWork), String> {
    // Parseval: GpuPsf's intensity is (Δx²/(λd))²·|FFT|², and Σ|FFT|² is
    // N²·Σ|t|² (|chirp| = 1), so Σ|t|² follows from the intensity's sum.
    let scale = (pitch_m * pitch_m / (wavelength_m * distance_m)).powi(2) * (n * n) as f64;
    let clear = gpu.disc_sum(n);
    gpu.with_plan(n, |plan, queue| {
        let device = gpu.device().clone();
        let (mut psfs, mut work, mut passes) = (Vec::with_capacity(masks.len()), GpuWork::default(), None);
        for chunk in masks.chunks(plan.batch()) {
            // Every patch by the same two passes, then every mask by one
            // pupil pass into its slot of the plan's masks.
            let (jobs, pupils) = mask_jobs(chunk, n, wavelength_m);
            if let Some(atlas) = bake {
                // τ·peak_p = (ΣI/scale/clear)·(peak_I/ΣI) = peak_I/(scale·clear).
                let per_peak = if clear > 0.0 { (1.0 / (scale * clear)) as f32 } else { 0.0 };
                let transform = Transform { pitch_m, wavelength_m, distance_m, chirp, scale_per_peak: per_peak };
                let (slots, atlas_id, w) = resident_chunk(gpu, atlas, plan, queue, (&jobs, &pupils), n, transform)?;
                work += w;
                psfs.extend(slots.into_iter().map(|slot| DeviceMaskPsf {
                    intensity: Vec::new(),
                    transmitted_fraction: 0.0,
                    resident: Some(ResidentSlot { atlas: atlas.clone(), atlas_id, slot }),
                }));
                continue;
            }
            // The chunk's masks in one encoder and one submission, then the
            // transform read back.
            let mut encoder =
                device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:psf:mask") });
            let recorded = gpu.with_residue(|residue| {
                gpu.with_stage(|stage| -> Result<GpuWork, String> {
                    let w = record_masks(residue, stage, &mut encoder, queue, (&jobs, &pupils), n, plan)?;
                    stage.submit(queue, [encoder.finish()]);
                    Ok(w)
                })
            })???;
            work += recorded;
            let got =
                plan.psf_batch_on_device_blocking(queue, chunk.len(), pitch_m, wavelength_m, distance_m, chirp)?;
            work += plan.last_work();
            passes = plan.last_pass_times();
            psfs.extend(got.into_iter().map(|intensity| {
                let energy: f64 = intensity.iter().map(|&v| v as f64).sum::<f64>() / scale;
                let transmitted_fraction = if clear > 0.0 { (energy / clear) as f32 } else { 0.0 };
                DeviceMaskPsf { intensity, transmitted_fraction, resident: None }
            }));
        }
        Ok((psfs, passes, work))
    })
}

/// Records a chunk's masks into `plan`'s mask buffer: every patch by the
/// same two passes into the residue's own buffer, then every mask's pupil
/// and foreshortening by one pass.
fn record_masks(
    residue: &mut GpuResidue,
    stage: &mut ParamStage,
    encoder: &mut wgpu::CommandEncoder,
    queue: &wgpu::Queue,
    (patches, pupils): (&[PatchJob], &[PupilJob]),
    n: usize,
    plan: &crate::gpu::GpuPsf,
) -> Result<GpuWork, String> {
    let mut w = residue.encode_patches(queue, stage, encoder, patches, None)?;
    w += residue.encode_pupils(stage, encoder, n, None, pupils, plan.mask_buffer())?;
    Ok(w)
}

/// The patch and pupil jobs of `masks`, mask b into slot b of a plan's
/// masks (`n`² samples a slot), the film's phase at `wavelength_m`.
fn mask_jobs<'a>(masks: &'a [DeviceMask], n: usize, wavelength_m: f64) -> (Vec<PatchJob<'a>>, Vec<PupilJob>) {
    masks
        .iter()
        .enumerate()
        .map(|(slot, mask)| {
            let at = slot * n * n;
            let patch =
                PatchJob { wipers: mask.wipers, layout: &mask.layout, film: None, wavelength_m, out_offset: at };
            (patch, PupilJob { view: mask.view, source_offset: at, slot })
        })
        .unzip()
}

/// `count` new slots of side `n` in `atlas`, or none: a reservation that
/// fails frees those made before it.
fn reserve_slots(
    atlas: &mut GlareAtlas,
    queue: &wgpu::Queue,
    n: usize,
    count: usize,
) -> Result<Vec<AtlasSlot>, String> {
    let mut slots = Vec::with_capacity(count);
    for _ in 0..count {
        match atlas.reserve(queue, n as u32) {
            Ok(s) => slots.push(s),
            Err(e) => {
                slots.drain(..).for_each(|s| atlas.remove(s));
                return Err(e);
            }
        }
    }
    Ok(slots)
}

/// How a chunk's masks are transformed and baked.
#[derive(Clone, Copy)]
struct Transform {
    pitch_m: f64,
    wavelength_m: f64,
    distance_m: f64,
    chirp: bool,
    /// The atlas scale per unit of a PSF's peak intensity.
    scale_per_peak: f32,
}

/// A chunk's masks (`patches` and their `pupils`), their transform and
/// their bake into new slots of `atlas`, recorded into one encoder and
/// submitted once. A slot whose PSF could not be recorded is freed again.
/// Locks in the multi-scale batch's order: residue, atlas, stage, baker.
fn resident_chunk(
    gpu: &GpuContext,
    atlas: &AtlasHandle,
    plan: &crate::gpu::GpuPsf,
    queue: &wgpu::Queue,
    (patches, pupils): (&[PatchJob], &[PupilJob]),
    n: usize,
    t: Transform,
) -> Result<(Vec<AtlasSlot>, u64, GpuWork), String> {
    let device = gpu.device();
    gpu.with_residue(|residue| {
        atlas.with(device, |atlas| {
            let mut slots = reserve_slots(atlas, queue, n, patches.len())?;
            let jobs: Vec<BakeJob> = slots
                .iter()
                .enumerate()
                .map(|(b, slot)| BakeJob {
                    intensity: plan.intensity_buffer(),
                    offset: (b * n * n) as u32,
                    n: n as u32,
                    channels: 1,
                    core_half_width: CORE_HALF_WIDTH,
                    taper: true,
                    scale_per_peak: t.scale_per_peak,
                    slot: *slot,
                })
                .collect();
            let mut encoder = device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:psf:resident") });
            let recorded = gpu.with_stage(|stage| -> Result<GpuWork, String> {
                let e = &mut encoder;
                let mut w = record_masks(residue, stage, e, queue, (patches, pupils), n, plan)?;
                let count = patches.len();
                w +=
                    plan.encode_on_device_resident(stage, e, count, t.pitch_m, t.wavelength_m, t.distance_m, t.chirp)?;
                w += gpu.with_baker(|baker| baker.encode(stage, e, atlas, &jobs))??;
                stage.submit(queue, [encoder.finish()]);
                Ok(w)
            });
            match recorded.and_then(|r| r) {
                Ok(w) => Ok((slots, atlas.id(), w)),
                Err(e) => {
                    slots.drain(..).for_each(|s| atlas.remove(s));
                    Err(e)
                }
            }
        })?
    })?
}

/// Single windows' colour PSFs of `masks` (each `n`², pitch `pitch_m`,
/// seen at `distance_m`) over `band` for `source`, far field or with the
/// Fresnel phase where `fresnel` (a transform per wavelength), made,
/// transformed, summed per wavelength and baked into new slots of the
/// atlas `handle` names on the GPU, all in one encoder and one submission:
/// nothing read back. The far field's masks go a plan-full at a time, their
/// transforms and sums together; a Fresnel PSF's wavelengths take the
/// batch, one mask at a time. A slot's scale needs no sum over the
/// samples: each sample's share of the light through the mask is its
/// value·Δx_c²/energy (the common grid's pitch Δx_c on the plane at
/// `distance_m`; see `spectral_job`), and the transmitted fraction τ is
/// energy/(clear·Δx²), so τ × the share is the value·Δx_c²/(clear·Δx²)
/// where clear is the clear pupil's Σp². Returns the slots, the common
/// grid's angular pitch (radians) and the work; on an error every slot
/// reserved is freed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn spectral_resident(
    gpu: &GpuContext,
    masks: &[DeviceMask],
    n: usize,
    pitch_m: f64,
    distance_m: f64,
    (band, source): (&Band, &SourceSpectrum),
    fresnel: bool,
    handle: &AtlasHandle,
) -> Result<(Vec<ResidentSlot>, f64, GpuWork), String> {
    let grid = Grid::try_new(n, pitch_m).map_err(|e| e.to_string())?;
    let common = common_grid(grid, band, distance_m).map_err(|e| e.to_string())?.pitch_m();
    let clear = gpu.disc_sum(n);
    let per_peak = if clear > 0.0 { (common * common / (clear * pitch_m * pitch_m)) as f32 } else { 0.0 };
    let device = gpu.device();
    let (slots, atlas_id, work) = gpu.with_plan(n, |plan, queue| {
        gpu.with_residue(|residue| {
            handle.with(device, |atlas| {
                let mut slots = reserve_slots(atlas, queue, n, masks.len())?;
                let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("windshield:psf:resident_spectral"),
                });
                let per_chunk = if fresnel { 1 } else { plan.batch() };
                let recorded = gpu.with_stage(|stage| -> Result<GpuWork, String> {
                    let e = &mut encoder;
                    let mut w = GpuWork::default();
                    for (chunk, chunk_slots) in masks.chunks(per_chunk).zip(slots.chunks(per_chunk)) {
                        let (patches, pupils) = mask_jobs(chunk, n, HELIUM_D_M);
                        w += record_masks(residue, stage, e, queue, (&patches, &pupils), n, plan)?;
                        let count = chunk.len();
                        w +=
                            plan.encode_spectral_resident(stage, e, pitch_m, distance_m, band, source, fresnel, count)?;
                        let jobs: Vec<BakeJob> = chunk_slots
                            .iter()
                            .enumerate()
                            .map(|(b, slot)| BakeJob {
                                intensity: plan.spectral_rgb_buffer(),
                                offset: (3 * b * n * n) as u32,
                                n: n as u32,
                                channels: 3,
                                core_half_width: CORE_HALF_WIDTH,
                                taper: true,
                                scale_per_peak: per_peak,
                                slot: *slot,
                            })
                            .collect();
                        w += gpu.with_baker(|baker| baker.encode(stage, e, atlas, &jobs))??;
                    }
                    stage.submit(queue, [encoder.finish()]);
                    Ok(w)
                });
                match recorded.and_then(|r| r) {
                    Ok(w) => Ok((slots, atlas.id(), w)),
                    Err(e) => {
                        slots.drain(..).for_each(|s| atlas.remove(s));
                        Err(e)
                    }
                }
            })?
        })?
    })?;
    let resident = slots.into_iter().map(|slot| ResidentSlot { atlas: handle.clone(), atlas_id, slot }).collect();
    Ok((resident, common / distance_m, work))
}
