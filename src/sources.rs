//! Glare-source discovery: which bright lights this camera sees through its
//! windshield, where their light crosses the glass, at what incidence, and
//! whether their cached PSF still holds.

use crate::psf::{GlarePsf, PsfInputs, PsfJob, SourceRecord};
use crate::settings::{GlareMode, GlareSource, SourceDiscovery, SourceSpectrumKind};
use crate::state::{WindshieldState, tangent_axes};
use crate::stats::WindshieldStats;
use bevy::camera::Projection;
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use std::sync::Arc;
use windshield_optics::OpticsError;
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
    /// Visible sources, in no particular order (none in
    /// [`GlareMode::Convolution`]: the frame itself is the source).
    pub sources: Vec<VisibleSource>,
    /// In [`GlareMode::Convolution`], the view's centre as a source (the
    /// camera's own entity, an equal-energy spectrum): its PSF is the kernel.
    pub kernel: Option<VisibleSource>,
}

/// Where a ray from the eye crosses the glass: glass coordinates, metres;
/// incidence and azimuth of the plane of incidence in the patch frame,
/// radians; the two surfaces' transmittance. None when the ray misses it.
struct Crossing {
    uv: Vec2,
    incidence_rad: f32,
    azimuth_rad: f32,
    transmittance: f32,
    outer_hit_distance_m: f64,
}

impl Crossing {
    /// What a PSF for a source of `spectrum` crossing here depends on.
    fn inputs(&self, spectrum: SourceSpectrumKind, settings_key: [u64; 12]) -> PsfInputs {
        PsfInputs {
            glass_uv_m: self.uv,
            incidence_rad: self.incidence_rad,
            azimuth_rad: self.azimuth_rad,
            spectrum,
            settings_key,
        }
    }
}

fn crossing(state: &WindshieldState, d: DVec3, air: &Air) -> Option<Crossing> {
    let settings = &state.settings;
    let Ok(Ok(trace)) = state.glass.trace(d, windshield_optics::HELIUM_D_M, air) else { return None };
    let uv = state.glass_coords(trace.outer_hit_m);
    if uv.cmplt(Vec2::ZERO).any() || uv.cmpgt(settings.glass_size_m).any() {
        return None;
    }
    let (incidence_rad, azimuth_rad, transmittance) = if settings.refraction {
        // The plane of incidence in the patch frame (x = +u, y = −v).
        let (e_u, e_v) = tangent_axes(settings);
        let t = trace.exit_direction - trace.exit_direction.dot(trace.outer_normal) * trace.outer_normal;
        let azimuth = (-(t.dot(e_v))).atan2(t.dot(e_u));
        (trace.outer_incidence_rad as f32, azimuth as f32, trace.transmittance() as f32)
    } else {
        (0.0, 0.0, 1.0)
    };
    Some(Crossing { uv, incidence_rad, azimuth_rad, transmittance, outer_hit_distance_m: trace.outer_hit_m.length() })
}

/// What [`WindshieldState::psf_towards`] finds for one direction.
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

impl WindshieldState {
    /// The PSF this windshield gives a source in `direction` (view space,
    /// Bevy's: −z forward; any length), computed now on the calling thread
    /// on the CPU exactly as the plugin's jobs do; None where the direction
    /// does not cross the glass. For tools and tests (e.g. the convolution
    /// mode's error off axis).
    pub fn psf_towards(&self, direction: Vec3, spectrum: SourceSpectrumKind) -> Option<Result<SourcePsf, OpticsError>> {
        let s = &self.settings;
        let air = Air {
            temperature_c: s.air_temperature_c as f64,
            pressure_pa: s.air_pressure_pa as f64,
            water_vapour_pa: s.air_water_vapour_pa as f64,
        };
        let d = DVec3::new(direction.x as f64, direction.y as f64, -direction.z as f64);
        if !(d.length() > 0.0) {
            return None;
        }
        let c = crossing(self, d.normalize(), &air)?;
        let inputs = c.inputs(spectrum, s.psf_key());
        Some(PsfJob::new(s, &self.wipers, inputs, None).run().map(|psf| SourcePsf {
            psf,
            glass_uv_m: c.uv,
            incidence_rad: c.incidence_rad,
            transmittance: c.transmittance,
        }))
    }
}

/// The cache entry of `source` (new ones stale), marked stale when its
/// inputs moved past the tolerances or its patch was swept.
fn track<'a>(
    state: &'a mut WindshieldState,
    source: Entity,
    inputs: PsfInputs,
    swept: bool,
    settings: &crate::Windshield,
) -> &'a SourceRecord {
    let record = state.sources.entry(source).or_insert_with(|| SourceRecord {
        inputs,
        psf: None,
        task: None,
        batched: false,
        stale: true,
    });
    refresh(record, inputs, swept, settings);
    record
}

/// Marks `record` stale when its inputs moved past the tolerances or its
/// patch was swept.
fn refresh(record: &mut SourceRecord, inputs: PsfInputs, swept: bool, settings: &crate::Windshield) {
    let moved = (record.inputs.glass_uv_m - inputs.glass_uv_m).length() > 0.25 * settings.pupil_diameter_m
        || (record.inputs.incidence_rad - inputs.incidence_rad).abs() > settings.incidence_tolerance_rad
        || record.inputs.spectrum != inputs.spectrum
        || record.inputs.settings_key != inputs.settings_key;
    if moved || swept {
        record.inputs = inputs;
        record.stale = true;
    }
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
    mut shields: Query<(
        Entity,
        &GlobalTransform,
        &Projection,
        &mut WindshieldState,
        &mut WindshieldStats,
        &mut VisibleGlare,
    )>,
    candidates: Query<Candidate, Without<crate::draw::GlareSprite>>,
    materials: Option<Res<Assets<StandardMaterial>>>,
) {
    for (camera, camera_gt, projection, mut state, mut stats, mut visible) in &mut shields {
        let state = &mut *state;
        let settings = state.settings.clone();
        visible.sources.clear();
        visible.kernel = None;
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
        let swept = |state: &WindshieldState, uv: Vec2| {
            let (row, col) = state.texel_of(uv);
            dirty.iter().any(|r| row + 1 >= r.y0 && row < r.y1 + 1 && col + 1 >= r.x0 && col < r.x1 + 1)
        };
        let mut seen = HashSet::new();
        if settings.glare_mode == GlareMode::Convolution {
            // One kernel: the glass on the view axis (+z in the eye frame).
            let kernel = crossing(state, DVec3::Z, &air).map(|c| {
                let swept = swept(state, c.uv);
                let record = track(state, camera, c.inputs(SourceSpectrumKind::Equal, key), swept, &settings);
                seen.insert(camera);
                VisibleSource {
                    entity: camera,
                    ndc: Vec2::ZERO,
                    glass_uv_m: c.uv,
                    incidence_rad: c.incidence_rad,
                    intensity: 0.0,
                    transmittance: c.transmittance,
                    psf: record.psf.clone(),
                }
            });
            visible.kernel = kernel;
            state.sources.retain(|e, _| seen.contains(e));
            continue;
        }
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
            let Some(c) = crossing(state, d, &air) else {
                stats.sources_culled += 1; // not seen through the glass
                continue;
            };
            if d.length() <= c.outer_hit_distance_m {
                stats.sources_culled += 1; // inside the car: its light never crosses the glass
                continue;
            }
            let spectrum = marker.map(|g| g.spectrum).unwrap_or(SourceSpectrumKind::Halogen);
            let swept = swept(state, c.uv);
            let record = track(state, entity, c.inputs(spectrum, key), swept, &settings);
            seen.insert(entity);
            stats.sources_visible += 1;
            visible.sources.push(VisibleSource {
                entity,
                ndc,
                glass_uv_m: c.uv,
                incidence_rad: c.incidence_rad,
                intensity,
                transmittance: c.transmittance,
                psf: record.psf.clone(),
            });
        }
        // Sources out of view: drop their cache (and cancel their tasks).
        state.sources.retain(|e, _| seen.contains(e));
    }
}
