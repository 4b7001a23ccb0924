//! Multi-scale PSFs that never leave the GPU: the glare out to the reach
//! computed from the wiper state there ([`crate::gpu::GpuMultiScale`], the
//! optics crate's definition to f32 rounding) and baked into an atlas slot
//! there, so that the glare pass draws it. The CPU's share is the patches'
//! layouts, the uniforms and the recording; a frame's PSFs go into one
//! command encoder, one upload of their parameters and one submission
//! ([`crate::gpu::ParamStage`]), those of one shape computed by the same
//! passes ([`GpuMultiScale::encode_batch`]) and baked by the same passes
//! after them. What comes back, for the first PSF of a
//! source at each reach and after each sweep of its glass point only, is
//! the edge's brightness and the peak (16 bytes, never waited for), with
//! which the CPU decides whether the source's reach must widen
//! (`PsfCache::edge_and_peak_sr`).
//!
//! Monochrome or in colour (one far field rescaled per wavelength), with or
//! without the eye's own glare, from the pupil's footprint or for the
//! focused observer (the reference and driver-assistance camera presets),
//! on streaked glass and on glass no blade has streaked (clear, or with
//! residue under the sub-patches averaged there); settings the GPU refuses
//! (`GpuMultiScale`'s docs name them) stay on the CPU
//! ([`super::multiscale_job`]).

use super::gpu_support::GpuContext;
use super::multiscale_job::{WideGlare, colour_weights, settings};
use crate::gpu::multiscale::gpu_directions;
use crate::gpu::pending_edge::EdgeCopies;
use crate::gpu::{AtlasSlot, BakeJob, GlareAtlas, GpuMultiScale, GpuResidue, GpuWork, MsItem, ParamStage, Seen};
use crate::maths::glare_psf::{AtlasHandle, GlarePsf, ResidentSlot};
use crate::settings::SourceSpectrumKind;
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

/// Colour weights already worked out in a batch, by sample count and
/// spectrum: a frame's sources share a few, and each takes the CIE tables'
/// interpolation at every wavelength.
type WeightsMemo = Vec<((u32, SourceSpectrumKind), Vec<(f64, [f64; 3])>)>;

fn plan(w: &WideGlare, memo: &mut WeightsMemo) -> Result<Planned, String> {
    let (ms, band) = settings(w).map_err(|e| e.to_string())?;
    let weights = band.as_ref().map(|b| {
        let key = (w.spectral_samples, w.spectrum);
        match memo.iter().find(|(k, _)| *k == key) {
            Some((_, v)) => v.clone(),
            None => {
                let v = colour_weights(b, w.spectrum);
                memo.push((key, v.clone()));
                v
            }
        }
    });
    let view = w.view.validate().map_err(|e| e.to_string())?;
    // Seen along the ray the grid's pitch stretches by 1/cos θᵢ
    // (glass::oblique::foreshorten_glare).
    let glass_pitch = 2.0 * ms.reach_rad / w.n as f64;
    let pitch_rad = if view.incidence_rad == 0.0 { glass_pitch } else { glass_pitch / view.incidence_rad.cos() };
    Ok(Planned { ms, weights, view, pitch_rad })
}

/// The devices' objects a frame's PSFs are recorded with.
struct Recorder<'a> {
    gpu: &'a GpuContext,
    multiscale: &'a mut GpuMultiScale,
    residue: &'a mut GpuResidue,
    queue: &'a wgpu::Queue,
    stage: &'a mut ParamStage,
    encoder: wgpu::CommandEncoder,
}

/// What one PSF's recording came to: its slot, its work, its edge copy's
/// index among the batch's.
type Recorded = Result<(AtlasSlot, GpuWork, Option<usize>), String>;

impl Recorder<'_> {
    /// Records every PSF of `batch` with its plan into a slot of `atlas`
    /// (those of one shape by the same passes, [`GpuMultiScale::encode_batch`]),
    /// each chunk's bakes after its passes, and with `measure` the copy of
    /// a PSF's edge and peak into `edges` (one buffer, so that the batch
    /// reads back once, counted in the first copy's PSF); a PSF refused
    /// keeps no slot.
    fn record_all(
        &mut self,
        batch: &[(&WideGlare, bool)],
        planned: &[Result<Planned, String>],
        atlas: &mut GlareAtlas,
        edges: &mut EdgeCopies,
    ) -> Vec<Recorded> {
        // Every slot before any bake: a page that grows is copied at once,
        // so a bake recorded earlier would miss the copy.
        let slots: Vec<Result<AtlasSlot, String>> = batch
            .iter()
            .zip(planned)
            .map(|((w, _), p)| p.as_ref().map_err(Clone::clone).and_then(|_| atlas.reserve(self.queue, w.n as u32)))
            .collect();
        // The PSFs planned and given a slot, with their place in the batch.
        let mut ready = Vec::new();
        let mut items = Vec::new();
        for (i, (((w, _), p), slot)) in batch.iter().zip(planned).zip(&slots).enumerate() {
            if let (Ok(p), Ok(_)) = (p, slot) {
                let seen = Seen { view: p.view, colour: p.weights.as_deref(), eye: w.eye };
                items.push(MsItem { wipers: w.wipers, center_m: w.glass_uv_m, ms: &p.ms, seen });
                ready.push(i);
            }
        }
        let mut extra: Vec<(GpuWork, Option<usize>)> = (0..items.len()).map(|_| Default::default()).collect();
        let gpu = self.gpu;
        let atlas_ref = &*atlas;
        let works = self.multiscale.encode_batch(
            self.queue,
            self.stage,
            &mut self.encoder,
            self.residue,
            &items,
            |stage, encoder, chunk| {
                // The bake's scale is the peak × pitch²: the brightest sample's
                // (in colour, channel's) share of the light, as the CPU's
                // unit-sum PSF × its total. In colour it takes linear RGB.
                let jobs: Vec<BakeJob> = chunk
                    .psfs
                    .iter()
                    .map(|r| {
                        let i = ready[r.item];
                        let pitch = planned[i].as_ref().map_or(0.0, |p| p.pitch_rad);
                        let (intensity, channels, offset) = if r.colour {
                            (chunk.rgb_view, 3, 3 * chunk.view_offset(r))
                        } else {
                            (chunk.view, 1, chunk.view_offset(r))
                        };
                        BakeJob {
                            intensity,
                            offset,
                            n: chunk.out_n as u32,
                            channels,
                            core_half_width: 0,
                            taper: false,
                            scale_per_peak: (pitch * pitch) as f32,
                            slot: *slots[i].as_ref().expect("ready PSFs have slots"),
                        }
                    })
                    .collect();
                let bake = gpu.with_baker(|baker| baker.encode(stage, encoder, atlas_ref, &jobs))??;
                for (n, r) in chunk.psfs.iter().enumerate() {
                    let e = &mut extra[r.item];
                    if n == 0 {
                        e.0 += bake;
                    }
                    if batch[ready[r.item]].1 {
                        e.1 = chunk.edge_copy(encoder, r, edges);
                        if e.1 == Some(0) {
                            e.0 += GpuWork { readbacks: 1, ..GpuWork::default() };
                        }
                    }
                }
                Ok(())
            },
        );
        let mut done: Vec<Option<Recorded>> = (0..batch.len()).map(|_| None).collect();
        for ((i, work), (more, edge)) in ready.iter().zip(works).zip(extra) {
            done[*i] = Some(work.map(|mut w| {
                w += more;
                (*slots[*i].as_ref().expect("ready"), w, edge)
            }));
        }
        done.into_iter()
            .zip(planned.iter().zip(slots))
            .map(|(r, (p, slot))| match (r, p, slot) {
                (Some(Ok(r)), _, _) => Ok(r),
                (Some(Err(e)), _, Ok(slot)) => {
                    atlas.remove(slot);
                    Err(e)
                }
                (_, Err(e), _) => Err(e.clone()),
                (_, _, Err(e)) => Err(e),
                (None, Ok(_), Ok(slot)) => {
                    atlas.remove(slot);
                    Err("the PSF was not recorded".into())
                }
            })
            .collect()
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
    let mut memo = WeightsMemo::new();
    let planned: Vec<Result<Planned, String>> = batch.iter().map(|(w, _)| plan(w, &mut memo)).collect();
    let device = gpu.device();
    let recorded = gpu.scoped(|| {
        gpu.with_multiscale(|multiscale, residue, queue| {
            // The atlas stays locked until the submission: a page grown by
            // another thread meanwhile would be a copy of the page this
            // batch's bakes were recorded into, made before they ran.
            let (results, edges, atlas_id) = atlas.with(device, |atlas| {
                gpu.with_stage(|stage| {
                    let encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("windshield:psf:multiscale"),
                    });
                    let mut r = Recorder { gpu, multiscale, residue, queue, stage, encoder };
                    let mut edges = EdgeCopies::new(device, batch.iter().filter(|(_, measure)| *measure).count());
                    let results = r.record_all(batch, &planned, atlas, &mut edges);
                    let Recorder { stage, encoder, .. } = r;
                    stage.submit(queue, [encoder.finish()]);
                    (results, edges.start(), atlas.id())
                })
            })??;
            // Slots held from here, so that a device error below frees them.
            Ok::<_, String>(
                results
                    .into_iter()
                    .map(|r| {
                        r.map(|(slot, work, edge)| {
                            let slot = Arc::new(ResidentSlot { atlas: atlas.clone(), atlas_id, slot });
                            (slot, work, edge.and_then(|k| edges.get(k).cloned()))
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
