//! Glare-source discovery: which bright lights this camera sees through its
//! windshield, where their light crosses the glass, at what incidence, and
//! whether their cached PSF still holds.

use crate::psf::{GlarePsf, PsfInputs, SourceRecord};
use crate::settings::{GlareSource, SourceDiscovery, SourceSpectrumKind};
use crate::state::{WindshieldState, tangent_axes};
use crate::stats::WindshieldStats;
use bevy::camera::Projection;
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use std::sync::Arc;
use windshield_optics::glam::DVec3;
use windshield_optics::glass::Air;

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
    /// The PSF to draw, once computed (the previous one while it updates).
    pub psf: Option<Arc<GlarePsf>>,
}

/// The sources this camera's windshield makes glare for, this frame.
#[derive(Component, Debug, Clone, Default)]
pub struct VisibleGlare {
    /// Visible sources, in no particular order.
    pub sources: Vec<VisibleSource>,
}

type Candidate<'a> = (
    Entity,
    &'a GlobalTransform,
    Option<&'a PointLight>,
    Option<&'a SpotLight>,
    Option<&'a GlareSource>,
    Option<&'a MeshMaterial3d<StandardMaterial>>,
);

fn luminance(c: LinearRgba) -> f32 {
    0.2126 * c.red + 0.7152 * c.green + 0.0722 * c.blue
}

/// Finds, culls and classifies the glare sources of every windshield.
pub fn discover_sources(
    mut shields: Query<(&GlobalTransform, &Projection, &mut WindshieldState, &mut WindshieldStats, &mut VisibleGlare)>,
    candidates: Query<Candidate, Without<crate::draw::GlareSprite>>,
    materials: Option<Res<Assets<StandardMaterial>>>,
) {
    for (camera_gt, projection, mut state, mut stats, mut visible) in &mut shields {
        let state = &mut *state;
        let settings = state.settings.clone();
        visible.sources.clear();
        if !state.settings.glare {
            state.sources.clear(); // nothing to keep up to date
            continue;
        }
        let view_from_world = camera_gt.affine().inverse();
        let clip_from_view = projection.get_clip_from_view();
        let air = Air {
            temperature_c: settings.air_temperature_c as f64,
            pressure_pa: settings.air_pressure_pa as f64,
            water_vapour_pa: settings.air_water_vapour_pa as f64,
        };
        let key = settings.psf_key();
        let dirty = std::mem::take(&mut state.dirty);
        let mut seen = HashSet::new();
        for (entity, gt, point, spot, marker, material) in &candidates {
            let light_lm = point.map(|p| p.intensity).or(spot.map(|s| s.intensity));
            let emissive_nits = material
                .and_then(|m| materials.as_ref().and_then(|mats| mats.get(&m.0)))
                .map(|m| luminance(m.emissive));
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
                            nits
                        }
                        _ => continue,
                    }
                }
            };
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
            let Ok(Ok(trace)) = state.glass.trace(d, windshield_optics::HELIUM_D_M, &air) else {
                stats.sources_culled += 1; // not seen through the glass
                continue;
            };
            if d.length() <= trace.outer_hit_m.length() {
                stats.sources_culled += 1; // inside the car: its light never crosses the glass
                continue;
            }
            let uv = state.glass_coords(trace.outer_hit_m);
            if uv.cmplt(Vec2::ZERO).any() || uv.cmpgt(settings.glass_size_m).any() {
                stats.sources_culled += 1;
                continue;
            }
            let (incidence, azimuth, transmittance) = if settings.refraction {
                // The plane of incidence in the patch frame (x = +u, y = −v).
                let (e_u, e_v) = tangent_axes(&settings);
                let t = trace.exit_direction - trace.exit_direction.dot(trace.outer_normal) * trace.outer_normal;
                let azimuth = (-(t.dot(e_v))).atan2(t.dot(e_u));
                (trace.outer_incidence_rad as f32, azimuth as f32, trace.transmittance() as f32)
            } else {
                (0.0, 0.0, 1.0)
            };
            let spectrum = marker.map(|g| g.spectrum).unwrap_or(SourceSpectrumKind::Halogen);
            let inputs = PsfInputs {
                glass_uv_m: uv,
                incidence_rad: incidence,
                azimuth_rad: azimuth,
                spectrum,
                settings_key: key,
            };
            let (row, col) = state.texel_of(uv);
            let swept = dirty.iter().any(|r| row + 1 >= r.y0 && row < r.y1 + 1 && col + 1 >= r.x0 && col < r.x1 + 1);
            let record = state.sources.entry(entity).or_insert_with(|| SourceRecord {
                inputs,
                psf: None,
                task: None,
                stale: true,
            });
            let moved = (record.inputs.glass_uv_m - uv).length() > 0.25 * settings.pupil_diameter_m
                || (record.inputs.incidence_rad - incidence).abs() > settings.incidence_tolerance_rad
                || record.inputs.spectrum != spectrum
                || record.inputs.settings_key != key;
            if moved || swept {
                record.inputs = inputs;
                record.stale = true;
            }
            seen.insert(entity);
            stats.sources_visible += 1;
            visible.sources.push(VisibleSource {
                entity,
                ndc,
                glass_uv_m: uv,
                incidence_rad: incidence,
                intensity,
                transmittance,
                psf: record.psf.clone(),
            });
        }
        // Sources out of view: drop their cache (and cancel their tasks).
        state.sources.retain(|e, _| seen.contains(e));
    }
}
