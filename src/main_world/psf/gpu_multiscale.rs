//! Multi-scale PSFs that never leave the GPU: the glare out to the reach
//! computed from the wiper state there ([`crate::gpu::GpuMultiScale`], the
//! optics crate's definition to f32 rounding) and baked into an atlas slot
//! there, so that the glare pass draws it. The CPU's share is the patches'
//! layouts, the uniforms and the submissions; what comes back, for the
//! first PSF of a source at each reach and after each sweep of its glass
//! point only, is the edge's brightness and the peak (16 bytes, never
//! waited for), with which the CPU decides whether the source's reach must
//! widen (`PsfCache::edge_and_peak_sr`).
//!
//! Monochrome or in colour (one far field rescaled per wavelength), with or
//! without the eye's own glare, from the pupil's footprint, on streaked
//! glass; the focused observer and unstreaked glass stay on the CPU
//! ([`super::multiscale_job`]).

use super::gpu_support::GpuContext;
use super::multiscale_job::{WideGlare, colour_weights, settings};
use crate::gpu::multiscale::gpu_directions;
use crate::gpu::{BakeJob, GpuWork, Seen};
use crate::maths::glare_psf::{AtlasHandle, GlarePsf, ResidentSlot};
use std::sync::Arc;

/// Whether the GPU computes `w`'s PSF (see the module docs).
pub(crate) fn applies(w: &WideGlare) -> bool {
    settings(w).is_ok_and(|(ms, _)| gpu_directions(w.wipers, w.glass_uv_m, &ms).is_ok())
}

/// `w`'s PSF computed on the GPU and baked into a slot of `atlas` there.
/// With `measure_edge` its edge and peak are read back (16 bytes, without
/// a wait); without, nothing is.
pub(crate) fn resident_psf(
    w: &WideGlare,
    gpu: &GpuContext,
    atlas: &AtlasHandle,
    measure_edge: bool,
) -> Result<GlarePsf, String> {
    let (ms, band) = settings(w).map_err(|e| e.to_string())?;
    let weights = band.as_ref().map(|b| colour_weights(b, w.spectrum));
    let view = w.view.validate().map_err(|e| e.to_string())?;
    let n = w.n;
    // Seen along the ray the grid's pitch stretches by 1/cos θᵢ
    // (glass::oblique::foreshorten_glare).
    let glass_pitch = 2.0 * ms.reach_rad / n as f64;
    let pitch = if view.incidence_rad == 0.0 { glass_pitch } else { glass_pitch / view.incidence_rad.cos() };
    let (slot, atlas_id, work, edge) = gpu.scoped(|| {
        gpu.with_multiscale(|multiscale, residue, queue| {
            let seen = Seen { view, colour: weights.as_deref(), eye: w.eye };
            let mut work = multiscale.run(queue, residue, w.wipers, w.glass_uv_m, &ms, &seen)?;
            // In colour the bake takes linear RGB, three values a sample.
            let (intensity, channels) = match weights {
                Some(_) => (multiscale.rgb_view_buffer(), 3),
                None => (multiscale.view_buffer(), 1),
            };
            let intensity = intensity.ok_or("the multi-scale PSF has no output")?;
            // The bake's scale is the peak × pitch²: the brightest sample's
            // (in colour, channel's) share of the light, as the CPU's
            // unit-sum PSF × its total.
            let (slot, atlas_id, baked) = atlas.with(gpu.device(), |atlas| {
                let slot = atlas.reserve(queue, n as u32)?;
                let job = BakeJob {
                    intensity,
                    offset: 0,
                    n: n as u32,
                    channels,
                    core_half_width: 0,
                    taper: false,
                    scale_per_peak: (pitch * pitch) as f32,
                    slot,
                };
                let mut encoder = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("windshield:psf:multiscale_bake"),
                });
                match gpu.with_baker(|baker| baker.encode(queue, &mut encoder, atlas, &[job])).and_then(|r| r) {
                    Ok(w) => {
                        queue.submit([encoder.finish()]);
                        Ok((slot, atlas.id(), w))
                    }
                    Err(e) => {
                        atlas.remove(slot);
                        Err(e)
                    }
                }
            })??;
            work += baked;
            let edge = measure_edge.then(|| multiscale.read_edge_async(queue));
            work += GpuWork { readbacks: measure_edge as u32, ..GpuWork::default() };
            Ok::<_, String>((slot, atlas_id, work, edge))
        })?
    })?;
    let psf = GlarePsf::new(n, pitch, Vec::new(), None, 0.0);
    Ok(GlarePsf {
        core_half_width: 0,
        edge_taper: false,
        on_gpu: true,
        gpu_work: work,
        ffts: 2,
        resident: Some(Arc::new(ResidentSlot { atlas: atlas.clone(), atlas_id, slot })),
        pending_edge: edge.map(Arc::new),
        ..psf
    })
}
