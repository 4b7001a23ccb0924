//! PSFs on Bevy's async compute pool: the stale ones started, the finished
//! ones collected (in the same frame under [`PsfScheduling::WithinFrame`]),
//! a frame's monochrome GPU jobs batched into one task. A running task is
//! never cancelled by newer inputs (a passing car would never get a PSF).

pub mod cache;
mod gpu_mask;
mod gpu_multiscale;
pub mod gpu_support;
pub(crate) mod job;
mod multiscale_job;
mod spectral_job;
mod sweep_residue;

use super::residue::WindshieldResidue;
use crate::maths::GlarePsf;
use crate::maths::glare_psf::AtlasHandle;
use crate::maths::psf_texture::psf_texture;
use crate::settings::{GlareMode, PsfCompute, PsfScheduling, Windshield};
use crate::stats::WindshieldStats;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, futures::check_ready};
use cache::{MeasuredEdge, PsfBatch, PsfCache, SourceRecord, Warning};
use gpu_support::{GpuPsfContext, GpuPsfSupport};
use job::PsfJob;
use std::sync::Arc;
use sweep_residue::SweepResidue;
use windshield_optics::OpticsError;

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
            stats.psf_cpu_time_s += psf.cpu_s;
            stats.psf_wall_time_s += psf.compute_s;
            stats.cpu_time_s += psf.cpu_s;
            stats.add_gpu(psf.gpu_work);
            stats.psfs_on_gpu += psf.on_gpu as usize;
            if let Some(p) = psf.gpu_passes {
                stats.psf_gpu_passes += p;
            }
            if let Some(e) = &psf.gpu_error {
                failures.push(format!("GPU PSF failed, computed on the CPU: {e}"));
            }
            // The first PSF at its key measures its edge and peak: on its
            // way back from the GPU, or here from the CPU's PSF.
            let first = !record.edge_judges(&record.started);
            if let Some(edge) = &psf.pending_edge {
                record.edge = Some((MeasuredEdge::Pending(edge.clone()), record.started));
            } else if first && !psf.is_resident() {
                let pitch = psf.angular_pitch_rad as f32;
                let peak = psf.texture.as_ref().map_or_else(|| psf_texture(&psf).1, |t| t.1);
                let peak_sr = psf.transmitted_fraction * peak / (pitch * pitch).max(f32::MIN_POSITIVE);
                record.edge = Some((MeasuredEdge::Known([psf.edge_over_peak, peak_sr]), record.started));
            }
            record.held = record.started;
            record.psf = Some(Arc::new(psf));
        }
        Err(e) => failures.push(format!("PSF of source {source}: {e}")),
    }
}

/// Starts the PSFs that are stale and collects the finished ones (in the
/// same frame under [`PsfScheduling::WithinFrame`]). With a GPU, a frame's
/// monochrome jobs, and its multi-scale and colour PSFs that stay on the
/// GPU, run as one batch.
pub(crate) fn compute_psfs(
    mut shields: Query<(Entity, &Windshield, &WindshieldResidue, &mut PsfCache, &mut WindshieldStats)>,
    scheduling: Option<Res<PsfScheduling>>,
    gpu: Option<Res<GpuPsfContext>>,
    support: Option<Res<GpuPsfSupport>>,
    atlas: Option<Res<AtlasHandle>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    let wait = scheduling.is_some_and(|s| *s == PsfScheduling::WithinFrame);
    let hardware = support.is_some_and(|s| !s.software);
    for (shield, settings, residue, mut cache, mut stats) in &mut shields {
        let cache = &mut *cache;
        let gpu = match settings.psf_compute {
            PsfCompute::Cpu => None,
            PsfCompute::Gpu => gpu.as_ref().map(|g| g.0.clone()),
            PsfCompute::Auto => gpu.as_ref().filter(|_| hardware).map(|g| g.0.clone()),
        };
        // The glare pass draws this windshield's sources from the atlas: GPU
        // PSFs are baked there on the GPU, never read back (the convolution's
        // kernel needs its own on the CPU).
        let resident = atlas.as_ref().filter(|_| settings.glare_mode == GlareMode::PerSource).map(|a| (**a).clone());
        let mut failures = Vec::new();
        // Monochrome jobs for the GPU, and multi-scale and colour PSFs that
        // stay on it, start together: one batched transform per pass, or one submission,
        // instead of a chain of dispatches and submissions per source.
        let monochrome = gpu.is_some() && settings.spectral_samples <= 1;
        // Two rounds when waiting: start every stale job, then wait for
        // them all (the pool runs them side by side meanwhile).
        cache.drop_orphan_batches();
        for round in 0..if wait { 2 } else { 1 } {
            let mut finished = Vec::new();
            cache.batches.retain_mut(|batch| {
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
                for ((source, generation), result) in sources.into_iter().zip(results) {
                    // A source that left the view meanwhile has no record, or
                    // a new one, which this result is not for.
                    if let Some(record) = cache.awaiting(source, generation) {
                        record.batched = false;
                        collect(record, source, result, &mut stats, &mut failures);
                    }
                }
            }
            let mut pending: Vec<((Entity, u64), PsfJob)> = Vec::new();
            for (source, record) in cache.sources.iter_mut() {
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
                    record.started = record.key(SweepResidue::at(residue.wipers(), record.inputs.glass_uv_m));
                    let mut job = PsfJob::new(settings, residue.wipers(), record.inputs, gpu.clone());
                    job.measure_edge = record.measures_edge(&record.started);
                    // The kernel (keyed by the camera) is never drawn by the pass.
                    job.resident = resident.clone().filter(|_| *source != shield);
                    stats.psfs_started += 1;
                    if monochrome || job.gpu_multiscale() || job.gpu_colour() {
                        record.batched = true;
                        pending.push(((*source, record.generation), job));
                    } else {
                        record.task = Some(AsyncComputeTaskPool::get().spawn(async move { job.run() }));
                    }
                }
            }
            match (pending.len(), &gpu) {
                (0, _) => {}
                (1, _) | (_, None) => {
                    for ((source, generation), job) in pending {
                        if let Some(record) = cache.awaiting(source, generation) {
                            record.batched = false;
                            record.task = Some(AsyncComputeTaskPool::get().spawn(async move { job.run() }));
                        }
                    }
                }
                (_, Some(gpu)) => {
                    let (sources, jobs): (Vec<(Entity, u64)>, Vec<PsfJob>) = pending.into_iter().unzip();
                    let gpu = gpu.clone();
                    let task = AsyncComputeTaskPool::get().spawn(async move { PsfJob::run_batch(jobs, gpu) });
                    cache.batches.push(PsfBatch { sources, task });
                }
            }
        }
        for f in failures {
            match cache.note_warning(&f) {
                Warning::New => warn!("windshield {shield}: {f}"),
                Warning::Last => {
                    warn!("windshield {shield}: {f} (further PSF warnings of this windshield are not shown)")
                }
                Warning::Seen => {}
            }
        }
    }
}
