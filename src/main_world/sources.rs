//! Glare-source discovery: which bright lights this camera sees through its
//! windshield, where their light crosses the glass, at what incidence, and
//! whether their cached PSF still holds; then, once the PSFs are collected,
//! each visible source's PSF.

use super::glass::WindshieldGlass;
use super::occlusion::{NoGlareOcclusion, OccluderItem, OcclusionCost, OcclusionHistory, OcclusionScene};
use super::psf::cache::{PsfCache, PsfInputs};
use super::psf::job::PsfJob;
use super::residue::WindshieldResidue;
use crate::maths::GlarePsf;
use crate::maths::glass::Crossing;
use crate::settings::{GlareMode, GlareSource, PsfSettings, SourceDiscovery, SourceSpectrumKind, Windshield};
use crate::stats::WindshieldStats;
use bevy::camera::Projection;
use bevy::camera::primitives::Aabb;
use bevy::math::DVec3;
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use std::sync::Arc;
use windshield_optics::OpticsError;

/// A source seen through the windshield this frame.
#[derive(Debug, Clone)]
pub struct VisibleSource {
    /// The source entity.
    pub entity: Entity,
    /// Normalised device coordinates of the source (x right, y up, −1…1).
    pub ndc: Vec2,
    /// Where its light crosses the glass, glass metres.
    pub glass_uv_m: Vec2,
    /// Angle of incidence on the outer surface, radians.
    pub incidence_rad: f32,
    /// Luminous intensity (lm for lights; nits for emissive surfaces).
    pub intensity: f32,
    /// Transmittance of the two glass surfaces (1 with refraction off).
    pub transmittance: f32,
    /// The source's colour, linear Rec.709 scaled to unit luminance (Y =
    /// 0.2126 R + 0.7152 G + 0.0722 B = 1): its light's colour, or its
    /// emissive material's where that is what made it a source. Tints its
    /// glare (a red tail light glares red).
    pub color: Vec3,
    /// The PSF to draw, once computed (the previous one while it updates).
    pub psf: Option<Arc<GlarePsf>>,
}

/// The sources this camera's windshield makes glare for, this frame.
#[derive(Component, Debug, Clone, Default)]
pub struct VisibleGlare {
    /// Visible sources, in no particular order (none in
    /// [`GlareMode::Convolution`]: the frame itself is the source).
    pub sources: Vec<VisibleSource>,
    /// In [`GlareMode::Convolution`], the view's centre as a source (the
    /// camera's own entity, an equal-energy spectrum): its PSF is the kernel.
    pub kernel: Option<VisibleSource>,
}

/// How far from a source's glass point its PSF reads the glass, metres:
/// the pupil's square (its half-diagonal) and, for the focused observer,
/// the ring its outer band's light leaves (d·θ at the eye's distance d and
/// the reach θ, stretched by the obliquity at `incidence_rad`) with that
/// band's sub-patches on it (at most a pupil's square each). The reach is
/// the source's at `reach_level`: doubled a level, at most 20°, as its job
/// takes it.
pub(crate) fn psf_footprint_m(settings: &Windshield, incidence_rad: f32, reach_level: u8) -> f32 {
    let half_diagonal_m = settings.pupil_diameter_m * std::f32::consts::FRAC_1_SQRT_2;
    if !(settings.focused_observer && settings.glare_reach_rad > 0.0) {
        return half_diagonal_m;
    }
    let reach_rad = (settings.glare_reach_rad * (1u32 << reach_level.min(8)) as f32).min(20f32.to_radians());
    let ring_m = settings.distance_m * reach_rad.tan() / incidence_rad.cos().max(0.1);
    2.0 * half_diagonal_m + ring_m
}

/// What a PSF for a source of `spectrum` crossing at `c` depends on.
fn inputs(c: &Crossing, spectrum: SourceSpectrumKind, settings: PsfSettings) -> PsfInputs {
    PsfInputs {
        glass_uv_m: c.uv,
        incidence_rad: c.incidence_rad,
        azimuth_rad: c.azimuth_rad,
        spectrum,
        settings,
        reach_level: 0,
    }
}

/// What [`psf_towards`] finds for one direction.
#[derive(Debug, Clone)]
pub struct SourcePsf {
    /// The PSF, as the plugin's jobs compute it.
    pub psf: GlarePsf,
    /// Where the direction crosses the glass's outer surface, glass metres.
    pub glass_uv_m: Vec2,
    /// Angle of incidence there, radians (0 with refraction off).
    pub incidence_rad: f32,
    /// Transmittance of the two surfaces (1 with refraction off).
    pub transmittance: f32,
}

/// The PSF the windshield of `camera` gives a source in `direction` (view
/// space, Bevy's: −z forward; any length), computed now on the calling
/// thread on the CPU exactly as the plugin's jobs do; None where the camera
/// has no working windshield or the direction does not cross the glass. For
/// tools and tests (e.g. the convolution mode's error off axis).
pub fn psf_towards(
    world: &World,
    camera: Entity,
    direction: Vec3,
    spectrum: SourceSpectrumKind,
) -> Option<Result<SourcePsf, OpticsError>> {
    let entity = world.get_entity(camera).ok()?;
    let (settings, glass, residue) =
        (entity.get::<Windshield>()?, entity.get::<WindshieldGlass>()?, entity.get::<WindshieldResidue>()?);
    let d = DVec3::new(direction.x as f64, direction.y as f64, -direction.z as f64);
    // Negated so that a NaN direction is refused too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(d.length() > 0.0) {
        return None;
    }
    let c = glass.crossing(d.normalize())?;
    let inputs = inputs(&c, spectrum, settings.psf_settings());
    Some(PsfJob::new(settings, residue.wipers(), inputs, None).run().map(|psf| SourcePsf {
        psf,
        glass_uv_m: c.uv,
        incidence_rad: c.incidence_rad,
        transmittance: c.transmittance,
    }))
}

type Candidate<'a> = (
    Entity,
    &'a GlobalTransform,
    Option<&'a PointLight>,
    Option<&'a SpotLight>,
    Option<&'a GlareSource>,
    Option<&'a MeshMaterial3d<StandardMaterial>>,
    Option<&'a Aabb>,
);

/// A source's radius for the occlusion test, metres: its light's `radius`
/// where set, else the bounding sphere of its own mesh, else 0 (a point).
fn source_radius_m(
    point: Option<&PointLight>,
    spot: Option<&SpotLight>,
    gt: &GlobalTransform,
    aabb: Option<&Aabb>,
) -> f32 {
    let light = point.map(|p| p.radius).or(spot.map(|s| s.radius)).filter(|r| *r > 0.0);
    light.or_else(|| aabb.map(|b| (gt.affine().matrix3 * b.half_extents).length())).unwrap_or(0.0)
}

/// Sources whose smoothed visible share is below this are treated as hidden.
const HIDDEN_SHARE: f32 = 1e-3;

fn luminance(c: LinearRgba) -> f32 {
    0.2126 * c.red + 0.7152 * c.green + 0.0722 * c.blue
}

/// `c` as linear RGB of unit luminance; white for a colour with none (or
/// not finite, or negative).
fn unit_luminance(c: LinearRgba) -> Vec3 {
    let y = luminance(c);
    let v = Vec3::new(c.red, c.green, c.blue);
    if y > 0.0 && y.is_finite() && v.min_element() >= 0.0 { v / y } else { Vec3::ONE }
}

/// Finds, culls and classifies the glare sources of every windshield.
#[allow(clippy::type_complexity)]
pub(crate) fn discover_sources(
    mut shields: Query<(
        Entity,
        &GlobalTransform,
        &Projection,
        &Windshield,
        &WindshieldGlass,
        &mut WindshieldResidue,
        &mut PsfCache,
        &mut WindshieldStats,
        &mut VisibleGlare,
        &mut OcclusionHistory,
    )>,
    candidates: Query<Candidate>,
    materials: Option<Res<Assets<StandardMaterial>>>,
    occluders: Query<OccluderItem, Without<NoGlareOcclusion>>,
    meshes: Option<Res<Assets<Mesh>>>,
    time: Res<Time>,
    mut scene: Local<OcclusionScene>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    // The occluders are gathered on the first source that needs them.
    let mut gathered = false;
    let dt_s = time.delta_secs();
    for (camera, camera_gt, projection, settings, glass, mut residue, mut cache, mut stats, mut visible, mut history) in
        &mut shields
    {
        let cache = &mut *cache;
        visible.sources.clear();
        visible.kernel = None;
        if !settings.glare {
            // Nothing to keep up to date: no PSF to invalidate, so the swept
            // rectangles are not kept either (they grew without bound while
            // the wipers ran); glare turned back on recomputes every PSF.
            cache.sources.clear();
            residue.dirty.clear();
            continue;
        }
        let view_from_world = camera_gt.affine().inverse();
        let clip_from_view = projection.get_clip_from_view();
        let key = settings.psf_settings();
        let dirty = std::mem::take(&mut residue.dirty);
        let residue = &*residue;
        // A source is stale when a sweep changed texels within its PSF's
        // footprint (a texel more for the texel grid's rounding).
        let swept = |uv: Vec2, incidence_rad: f32, reach_level: u8| {
            if dirty.is_empty() {
                return false;
            }
            let m = residue.texels_spanning(psf_footprint_m(settings, incidence_rad, reach_level)) + 1;
            let (row, col) = residue.texel_of(uv);
            dirty.iter().any(|r| row + m >= r.y0 && row < r.y1 + m && col + m >= r.x0 && col < r.x1 + m)
        };
        let mut seen = HashSet::new();
        if settings.glare_mode == GlareMode::Convolution {
            // One kernel: the glass on the view axis (+z in the eye frame).
            let kernel = glass.crossing(DVec3::Z).map(|c| {
                cache.track(
                    camera,
                    inputs(&c, SourceSpectrumKind::Equal, key),
                    |level| swept(c.uv, c.incidence_rad, level),
                    settings,
                );
                seen.insert(camera);
                VisibleSource {
                    entity: camera,
                    ndc: Vec2::ZERO,
                    glass_uv_m: c.uv,
                    incidence_rad: c.incidence_rad,
                    intensity: 0.0,
                    transmittance: c.transmittance,
                    color: Vec3::ONE,
                    psf: None, // attach_psfs, once the PSFs are collected
                }
            });
            visible.kernel = kernel;
            cache.sources.retain(|e, _| seen.contains(e));
            continue;
        }
        let mut occlusion_s = 0.0f32;
        let mut cost = OcclusionCost::default();
        for (entity, gt, point, spot, marker, material, aabb) in &candidates {
            let light_lm = point.map(|p| p.intensity).or(spot.map(|s| s.intensity));
            let light_color = point.map(|p| p.color).or(spot.map(|s| s.color)).map(LinearRgba::from);
            let emissive =
                material.and_then(|m| materials.as_ref().and_then(|mats| mats.get(&m.0))).map(|m| m.emissive);
            let emissive_nits = emissive.map(luminance);
            // The colour of what made it a source: its light, else its surface.
            let mut color = light_color.or(emissive).unwrap_or(LinearRgba::WHITE);
            let intensity = match (marker, settings.discovery) {
                (Some(g), _) => g.intensity_lm.or(light_lm).or(emissive_nits).unwrap_or(1000.0) * g.intensity_scale,
                (None, SourceDiscovery::MarkedOnly) => continue,
                (None, d) => {
                    let lights = matches!(d, SourceDiscovery::Lights | SourceDiscovery::LightsAndEmissive);
                    let emissive = matches!(d, SourceDiscovery::Emissive | SourceDiscovery::LightsAndEmissive);
                    match (light_lm, emissive_nits) {
                        (Some(lm), _) if lights => {
                            if lm < settings.source_threshold_lm {
                                stats.sources_culled += 1;
                                continue;
                            }
                            lm
                        }
                        (_, Some(nits)) if emissive && nits > 0.0 => {
                            if nits < settings.emissive_threshold_nits {
                                stats.sources_culled += 1;
                                continue;
                            }
                            color = material
                                .and_then(|m| materials.as_ref().and_then(|mats| mats.get(&m.0)))
                                .map_or(color, |m| m.emissive);
                            nits
                        }
                        _ => continue,
                    }
                }
            };
            #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN intensities are culled too
            if !(intensity > 0.0) {
                stats.sources_culled += 1; // a marker with intensity_scale 0 turns a light's glare off
                continue;
            }
            let v = view_from_world.transform_point3(gt.translation());
            let clip = clip_from_view * v.extend(1.0);
            if v.z >= 0.0 || clip.w <= 0.0 {
                stats.sources_culled += 1; // behind the camera
                continue;
            }
            let ndc = clip.truncate().truncate() / clip.w;
            if ndc.x.abs() > 1.0 || ndc.y.abs() > 1.0 {
                stats.sources_culled += 1; // off-screen
                continue;
            }
            // Eye frame of the optics crate: +z forward (Bevy views along −z).
            let d = DVec3::new(v.x as f64, v.y as f64, -v.z as f64);
            let Some(c) = glass.crossing(d) else {
                stats.sources_culled += 1; // not seen through the glass
                continue;
            };
            if d.length() <= c.outer_hit_distance_m {
                stats.sources_culled += 1; // inside the car: its light never crosses the glass
                continue;
            }
            seen.insert(entity);
            let mut shown = 1.0;
            if settings.occlusion_samples > 0
                && let Some(meshes) = meshes.as_deref()
            {
                let start = std::time::Instant::now();
                if !gathered {
                    scene.gather(&occluders, meshes, materials.as_deref());
                    gathered = true;
                }
                let radius_m = source_radius_m(point, spot, gt, aabb);
                let target = scene.visible_fraction(
                    meshes,
                    camera_gt.translation(),
                    gt.translation(),
                    radius_m,
                    settings.occlusion_samples,
                    entity,
                    &mut cost,
                );
                shown = history.smooth(entity, target, dt_s, settings.occlusion_fade_s);
                occlusion_s += start.elapsed().as_secs_f32();
            }
            if shown < HIDDEN_SHARE {
                // Hidden: no PSF is made, but a cached one is kept for when
                // the light comes out again.
                stats.sources_occluded += 1;
                continue;
            }
            let intensity = intensity * shown;
            let spectrum = marker.map(|g| g.spectrum).unwrap_or(SourceSpectrumKind::Halogen);
            cache.track(entity, inputs(&c, spectrum, key), |level| swept(c.uv, c.incidence_rad, level), settings);
            stats.sources_visible += 1;
            visible.sources.push(VisibleSource {
                entity,
                ndc,
                glass_uv_m: c.uv,
                incidence_rad: c.incidence_rad,
                intensity,
                transmittance: c.transmittance,
                color: unit_luminance(color),
                psf: None, // attach_psfs, once the PSFs are collected
            });
        }
        // Sources out of view: drop their cache (and cancel their tasks).
        cache.sources.retain(|e, _| seen.contains(e));
        history.retain(|e| seen.contains(e));
        stats.occlusion_rays += cost.rays;
        stats.occlusion_time_s += occlusion_s;
    }
}

/// Gives each visible source the PSF its cache holds now, so that what
/// finished this frame is drawn this frame, not the next.
pub(crate) fn attach_psfs(mut shields: Query<(&PsfCache, &mut VisibleGlare)>, work: Res<crate::stats::PluginWork>) {
    let _span = work.span();
    for (cache, mut visible) in &mut shields {
        let visible = &mut *visible;
        for s in visible.sources.iter_mut().chain(visible.kernel.as_mut()) {
            s.psf = cache.psf(s.entity).cloned();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The footprint: the pupil's square alone from the footprint; for the
    /// focused observer the ring at the reach (0.7 m × tan 6.4° = 78 mm
    /// straight on, twice that at 60° incidence), growing with the reach's
    /// level up to 20°.
    #[test]
    fn a_psfs_footprint_is_the_pupil_or_the_focused_observers_ring() {
        let interactive = Windshield::INTERACTIVE;
        let pupil = interactive.pupil_diameter_m * std::f32::consts::FRAC_1_SQRT_2;
        assert_eq!(psf_footprint_m(&interactive, 1.0, 3), pupil, "the footprint presets read their pupil");
        let focused = Windshield { focused_observer: true, ..Windshield::INTERACTIVE };
        let ring = focused.distance_m * focused.glare_reach_rad.tan();
        assert!((psf_footprint_m(&focused, 0.0, 0) - (2.0 * pupil + ring)).abs() < 1e-6);
        assert!((psf_footprint_m(&focused, std::f32::consts::FRAC_PI_3, 0) - (2.0 * pupil + 2.0 * ring)).abs() < 1e-5);
        let widened: Vec<f32> = (0..6).map(|l| psf_footprint_m(&focused, 0.0, l)).collect();
        assert!(widened.windows(2).all(|w| w[1] >= w[0]), "{widened:?}");
        let most = 2.0 * pupil + focused.distance_m * 20f32.to_radians().tan();
        assert!((widened[5] - most).abs() < 1e-6, "capped at 20°: {widened:?}");
        let single = Windshield { glare_reach_rad: 0.0, ..focused };
        assert_eq!(psf_footprint_m(&single, 0.0, 2), pupil, "a single window reads its pupil");
    }
}
