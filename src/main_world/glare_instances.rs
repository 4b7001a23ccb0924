//! What per-source glare ([`crate::GlareMode::PerSource`]) draws this
//! frame: for each windshield camera, one [`SourceGlare`] per visible
//! source with a PSF, in [`GlareInstances`] on the camera. The render
//! world's glare pass draws them from the PSF atlas, one instanced quad
//! each.
//!
//! Radiometry: a point light of `I` lumens at distance r gives the pupil an
//! illuminance `E = I/(4π r²)` lux. A unit-sum PSF's samples p_i are a grid
//! of pitch Δθ in the direction cosines (α, β) about the source's
//! direction, so sample i covers the solid angle Δθ²/γ (γ the cosine of
//! its angle from the source) and has luminance `E·T·τ·p_i·γ/Δθ²` nits (T:
//! the glass's Fresnel transmittance, τ: the patch's transmitted fraction);
//! near the source γ = 1. The drawn texture holds p_i over its peak, so a
//! texel of value t is `E·T·τ·peak·t·γ/Δθ²` nits: [`glare_luminance_nits`]
//! with [`SourceGlare::psf_scale`], times γ in the glare pass.
//!
//! A bright source whose streak is still visible where its PSF ends gets
//! its reach doubled (its PSF is computed again, wider).

use super::psf::cache::PsfCache;
use super::sources::VisibleGlare;
use crate::maths::GlarePsf;
use crate::maths::psf_texture::{MAX_GLARE_HDR_VALUE, psf_texture};
use bevy::camera::Exposure;
use bevy::ecs::query::QueryItem;
use bevy::prelude::*;
use bevy::render::extract_component::ExtractComponent;
use std::sync::Arc;

/// Distance of the glare quads' planes from the eye, metres. The quad's
/// size scales with it, so the glare's angles do not depend on it, and the
/// glare pass gives every point a depth of its own inside the clip volume,
/// so no near plane clips it.
pub const GLARE_QUAD_DISTANCE_M: f32 = 0.12;

/// The least HDR value (after the camera's exposure) that shows: about one
/// 8-bit sRGB step above black (sRGB 1/255 is linear 3·10⁻⁴; IEC
/// 61966-2-1). A source whose streak is brighter than this where its PSF
/// ends gets its reach doubled.
const VISIBLE_HDR_VALUE: f32 = 3e-4;

/// One visible source's glare this frame.
#[derive(Debug, Clone)]
pub struct SourceGlare {
    /// The source entity.
    pub source: Entity,
    /// Its PSF (drawn peak-normalised from its texture).
    pub psf: Arc<GlarePsf>,
    /// Unit direction from the eye to the source, in the camera's view
    /// space (+x right, +y up, −z ahead).
    pub direction_view: Vec3,
    /// The light at the pupil, lux.
    pub illuminance_lux: f32,
    /// The glass's transmittance for its ray.
    pub transmittance: f32,
    /// Its colour, linear Rec.709 of unit luminance.
    pub color: Vec3,
}

impl SourceGlare {
    /// The PSF's transmitted fraction × its peak's share of the light:
    /// what turns a peak-normalised texel back into light (the atlas slot's
    /// scale).
    /// 0 for a PSF baked on the GPU ([`GlarePsf::is_resident`]): its slot
    /// holds the scale, which the CPU never sees.
    pub fn psf_scale(&self) -> f32 {
        if self.psf.is_resident() {
            return 0.0;
        }
        let peak = match &self.psf.texture {
            Some(t) => t.1,
            // Every job bakes its texture; a PSF made elsewhere is baked here.
            None => psf_texture(&self.psf).1,
        };
        self.psf.transmitted_fraction * peak
    }

    /// Half its PSF's side in direction cosines about the source's
    /// direction, N · pitch / 2: the glare pass draws sample (column c,
    /// row r) of the centred grid at α = (c − N/2)·pitch to the right and
    /// β = (N/2 − r)·pitch up, so that the PSF's axis sample (N/2, N/2)
    /// lies on the source's direction (see `GlareInstance`).
    pub fn half_extent(&self) -> f32 {
        0.5 * self.psf.n as f32 * self.psf.angular_pitch_rad as f32
    }
}

/// Luminance of a peak texel, nits, before the brightness limit: the light
/// at the pupil `illuminance_lux` × transmittance × the slot's scale over
/// the PSF's pitch² (see the module docs).
pub fn glare_luminance_nits(illuminance_lux: f32, transmittance: f32, psf_scale: f32, pitch_rad: f32) -> f32 {
    illuminance_lux * transmittance * psf_scale / (pitch_rad * pitch_rad)
}

/// The glare one camera draws this frame.
#[derive(Component, Debug, Clone, Default)]
pub struct GlareInstances {
    /// The camera's exposure (HDR value per nit).
    pub exposure: f32,
    /// The brightest HDR value a quad writes ([`MAX_GLARE_HDR_VALUE`]).
    pub max_hdr_value: f32,
    /// One per visible source with a PSF.
    pub sources: Vec<SourceGlare>,
}

impl ExtractComponent for GlareInstances {
    type QueryData = &'static Self;
    type QueryFilter = ();
    type Out = Self;

    fn extract_component(glare: QueryItem<'_, '_, Self::QueryData>) -> Option<Self> {
        Some(glare.clone())
    }
}

/// Fills each windshield camera's [`GlareInstances`] from its visible
/// sources, and widens the reach of sources still visible at their PSF's
/// edge.
#[allow(clippy::type_complexity)]
pub(crate) fn collect_glare_instances(
    mut commands: Commands,
    mut cameras: Query<(
        Entity,
        &GlobalTransform,
        &VisibleGlare,
        Option<&mut GlareInstances>,
        Option<&Exposure>,
        Option<&mut PsfCache>,
    )>,
    sources: Query<&GlobalTransform>,
    scheduling: Option<Res<crate::PsfScheduling>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    // Frames that are a function of the inputs widen a reach in the frame
    // a CPU PSF would, whatever the GPU's speed.
    let wait = scheduling.is_some_and(|s| *s == crate::PsfScheduling::WithinFrame);
    for (camera, camera_gt, glare, mut instances, exposure, mut cache) in &mut cameras {
        let exposure = exposure.copied().unwrap_or_default().exposure();
        let eye = camera_gt.translation();
        let to_view = camera_gt.rotation().inverse();
        // Last frame's list, its allocation reused.
        let mut list = instances.as_deref_mut().map(|i| std::mem::take(&mut i.sources)).unwrap_or_default();
        list.clear();
        for s in &glare.sources {
            let Some(psf) = &s.psf else { continue };
            let Ok(source_gt) = sources.get(s.entity) else { continue };
            let to_source = source_gt.translation() - eye;
            let r2 = to_source.length_squared().max(1e-6);
            let g = SourceGlare {
                source: s.entity,
                psf: psf.clone(),
                direction_view: (to_view * to_source).normalize_or_zero(),
                illuminance_lux: s.intensity / (4.0 * std::f32::consts::PI * r2),
                transmittance: s.transmittance,
                color: s.color,
            };
            // Still visible where the drawing ends: a bright source's
            // streak. Ask for its PSF with the reach doubled. It is judged
            // by the source's latest measured PSF at its reach (its first
            // there since a sweep), whichever device computed it: a PSF
            // baked on the GPU brings its edge and peak back a frame or so
            // later (under `WithinFrame` it waits for them).
            let pitch = psf.angular_pitch_rad as f32;
            let own = || if wait { psf.wait_edge_and_peak_sr() } else { psf.edge_and_peak_sr() };
            let measured = own().or_else(|| cache.as_deref()?.edge_and_peak_sr(s.entity));
            let (edge_over_peak, scale) = match measured {
                Some([edge, peak_sr]) => (edge, peak_sr * pitch * pitch),
                None => (psf.edge_over_peak, g.psf_scale()),
            };
            if edge_over_peak > 0.0
                && let Some(cache) = cache.as_deref_mut()
            {
                let limit = MAX_GLARE_HDR_VALUE / g.color.max_element().max(1.0);
                let peak_hdr =
                    (glare_luminance_nits(g.illuminance_lux, g.transmittance, scale, pitch) * exposure).min(limit);
                if peak_hdr * g.color.max_element() * edge_over_peak > VISIBLE_HDR_VALUE {
                    cache.widen(s.entity, psf);
                }
            }
            list.push(g);
        }
        let next = GlareInstances { exposure, max_hdr_value: MAX_GLARE_HDR_VALUE, sources: list };
        match instances.as_deref_mut() {
            Some(i) => *i = next,
            None => {
                commands.entity(camera).try_insert(next);
            }
        }
    }
}
