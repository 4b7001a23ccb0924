//! Multi-scale PSFs that never leave the GPU: the glare out to the reach
//! computed from the wiper state there ([`crate::gpu::GpuMultiScale`], the
//! optics crate's definition to f32 rounding) and baked into an atlas slot
//! there, so that the glare pass draws it. The CPU's share is the patches'
//! layouts, the uniforms and the recording; a frame's PSFs go into one
//! command encoder, one upload of their parameters and one submission
//! ([`crate::gpu::ParamStage`]). What comes back, for the first PSF of a
//! source at each reach and after each sweep of its glass point only, is
//! the edge's brightness and the peak (16 bytes, never waited for), with
//! which the CPU decides whether the source's reach must widen
//! (`PsfCache::edge_and_peak_sr`).
//!
//! Monochrome or in colour (one far field rescaled per wavelength), with or
//! without the eye's own glare, from the pupil's footprint, on streaked
//! glass; the focused observer and unstreaked glass stay on the CPU
//! ([`super::multiscale_job`]).

use super::gpu_support::GpuContext;
use super::multiscale_job::{WideGlare, colour_weights, settings};
use crate::gpu::multiscale::gpu_directions;
use crate::gpu::pending_edge::EdgeCopy;
use crate::gpu::{AtlasSlot, BakeJob, GlareAtlas, GpuMultiScale, GpuResidue, GpuWork, ParamStage, Seen};
use crate::maths::glare_psf::{AtlasHandle, GlarePsf, ResidentSlot};
use std::sync::Arc;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::MultiScale;

/// Whether the GPU computes `w`'s PSF (see the module docs).
pub(crate) fn applies(w: &WideGlare) -> bool {
    settings(w).is_ok_and(|(ms, _)| gpu_directions(w.wipers, w.glass_uv_m, &ms).is_ok())
}

/// What the CPU works out for one PSF before recording it.
struct Planned {
    ms: MultiScale,
    weights: Option<Vec<(f64, [f64; 3])>>,
    view: ObliqueView,
    /// The drawn grid's angular pitch along the ray, radians.
    pitch_rad: f64,
}

fn plan(w: &WideGlare) -> Result<Planned, String> {
    let (ms, band) = settings(w).map_err(|e| e.to_string())?;
    let weights = band.as_ref().map(|b| colour_weights(b, w.spectrum));
    let view = w.view.validate().map_err(|e| e.to_string())?;
    // Seen along the ray the grid's pitch stretches by 1/cos θᵢ
    // (glass::oblique::foreshorten_glare).
    let glass_pitch = 2.0 * ms.reach_rad / w.n as f64;
    let pitch_rad = if view.incidence_rad == 0.0 { glass_pitch } else { glass_pitch / view.incidence_rad.cos() };
    Ok(Planned { ms, weights, view, pitch_rad })
}

/// The devices' objects one PSF is recorded with.
struct Recorder<'a> {
    gpu: &'a GpuContext,
    multiscale: &'a mut GpuMultiScale,
    residue: &'a mut GpuResidue,
    queue: &'a wgpu::Queue,
    stage: &'a mut ParamStage,
    encoder: wgpu::CommandEncoder,
}

impl Recorder<'_> {
    /// Records `w`'s PSF and its bake into `slot`, and with `measure_edge`
    /// the copy of its edge and peak.
    fn record(
        &mut self,
        w: &WideGlare,
        p: &Planned,
        atlas: &GlareAtlas,
        slot: AtlasSlot,
        measure_edge: bool,
    ) -> Result<(GpuWork, Option<EdgeCopy>), String> {
        let seen = Seen { view: p.view, colour: p.weights.as_deref(), eye: w.eye };
        let (stage, encoder) = (&mut *self.stage, &mut self.encoder);
        let mut work =
            self.multiscale.encode(self.queue, stage, encoder, self.residue, w.wipers, w.glass_uv_m, &p.ms, &seen)?;
        // In colour the bake takes linear RGB, three values a sample.
        let (intensity, channels) = match p.weights {
            Some(_) => (self.multiscale.rgb_view_buffer(), 3),
            None => (self.multiscale.view_buffer(), 1),
        };
        let intensity = intensity.ok_or("the multi-scale PSF has no output")?;
        // The bake's scale is the peak × pitch²: the brightest sample's
        // (in colour, channel's) share of the light, as the CPU's unit-sum
        // PSF × its total.
        let job = BakeJob {
            intensity,
            offset: 0,
            n: w.n as u32,
            channels,
            core_half_width: 0,
            taper: false,
            scale_per_peak: (p.pitch_rad * p.pitch_rad) as f32,
            slot,
        };
        work += self.gpu.with_baker(|baker| baker.encode(stage, encoder, atlas, &[job]))??;
        let edge = measure_edge.then(|| self.multiscale.encode_edge_copy(encoder));
        work += GpuWork { readbacks: measure_edge as u32, ..GpuWork::default() };
        Ok((work, edge))
    }

    /// Records every PSF of `batch` with its plan into a slot of `atlas`;
    /// a PSF refused keeps no slot.
    fn record_all(
        &mut self,
        batch: &[(&WideGlare, bool)],
        planned: &[Result<Planned, String>],
        atlas: &mut GlareAtlas,
    ) -> Vec<Result<(AtlasSlot, GpuWork, Option<EdgeCopy>), String>> {
        // Every slot before any bake: a page that grows is copied at once,
        // so a bake recorded earlier would miss the copy.
        let slots: Vec<Result<AtlasSlot, String>> = batch
            .iter()
            .zip(planned)
            .map(|((w, _), p)| p.as_ref().map_err(Clone::clone).and_then(|_| atlas.reserve(self.queue, w.n as u32)))
            .collect();
        let mut results = Vec::with_capacity(batch.len());
        for (((w, measure), p), slot) in batch.iter().zip(planned).zip(slots) {
            results.push(match (p, slot) {
                (Ok(p), Ok(slot)) => match self.record(w, p, atlas, slot, *measure) {
                    Ok((work, edge)) => Ok((slot, work, edge)),
                    Err(e) => {
                        atlas.remove(slot);
                        Err(e)
                    }
                },
                (Err(e), _) => Err(e.clone()),
                (_, Err(e)) => Err(e),
            });
        }
        results
    }
}

/// Each of `batch`'s PSFs (with whether to read its edge and peak back)
/// computed on the GPU and baked into a slot of `atlas` there, recorded
/// into one encoder and submitted once. The outer error is the device's
/// (the whole batch then goes to the CPU); an inner one is a PSF refused
/// before its passes were recorded.
pub(crate) fn resident_psfs(
    batch: &[(&WideGlare, bool)],
    gpu: &GpuContext,
    atlas: &AtlasHandle,
) -> Result<Vec<Result<GlarePsf, String>>, String> {
    let planned: Vec<Result<Planned, String>> = batch.iter().map(|(w, _)| plan(w)).collect();
    let device = gpu.device();
    let recorded = gpu.scoped(|| {
        gpu.with_multiscale(|multiscale, residue, queue| {
            // The atlas stays locked until the submission: a page grown by
            // another thread meanwhile would be a copy of the page this
            // batch's bakes were recorded into, made before they ran.
            let (results, atlas_id) = atlas.with(device, |atlas| {
                gpu.with_stage(|stage| {
                    let encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("windshield:psf:multiscale"),
                    });
                    let mut r = Recorder { gpu, multiscale, residue, queue, stage, encoder };
                    let results = r.record_all(batch, &planned, atlas);
                    let Recorder { stage, encoder, .. } = r;
                    stage.submit(queue, [encoder.finish()]);
                    (results, atlas.id())
                })
            })??;
            // Slots held from here, so that a device error below frees them.
            Ok::<_, String>(
                results
                    .into_iter()
                    .map(|r| {
                        r.map(|(slot, work, edge)| {
                            let slot = Arc::new(ResidentSlot { atlas: atlas.clone(), atlas_id, slot });
                            (slot, work, edge.map(EdgeCopy::start))
                        })
                    })
                    .collect::<Vec<_>>(),
            )
        })?
    })?;
    Ok(recorded
        .into_iter()
        .zip(batch.iter().zip(&planned))
        .map(|(r, ((w, _), p))| {
            let (slot, work, edge) = r?;
            let pitch = p.as_ref().map_err(Clone::clone)?.pitch_rad;
            let psf = GlarePsf::new(w.n, pitch, Vec::new(), None, 0.0);
            Ok(GlarePsf {
                core_half_width: 0,
                edge_taper: false,
                on_gpu: true,
                gpu_work: work,
                ffts: 2,
                resident: Some(slot),
                pending_edge: edge.map(Arc::new),
                ..psf
            })
        })
        .collect())
}

/// `w`'s PSF computed on the GPU and baked into a slot of `atlas` there
/// (a batch of one, [`resident_psfs`]).
pub(crate) fn resident_psf(
    w: &WideGlare,
    gpu: &GpuContext,
    atlas: &AtlasHandle,
    measure_edge: bool,
) -> Result<GlarePsf, String> {
    resident_psfs(&[(w, measure_edge)], gpu, atlas)?.pop().unwrap_or_else(|| Err("no PSF came back".into()))
}
