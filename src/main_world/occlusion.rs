//! Occlusion of glare sources: how much of each light the eye sees past the
//! scene's opaque meshes, smoothed over frames.
//!
//! Lens-flare systems fade a flare by the visible fraction of its light,
//! measured with occlusion queries or a few depth samples in a small disc
//! around the light (e.g. Unreal's lens flares, Unity's SRP lens flare
//! occlusion). Here the samples are rays, cast on the CPU from the eye to
//! points spread over the light's disc (a Vogel spiral: Vogel 1979, "A
//! better way to construct the sunflower head", Math. Biosci. 44), against
//! the triangles of every opaque mesh whose bounds the ray crosses
//! (Möller & Trumbore 1997, "Fast, minimum storage ray-triangle
//! intersection", J. Graphics Tools 2(1)). Rays, not depth, because the
//! answer is needed before the PSFs are scheduled, so a hidden source costs
//! no PSF, and because it is the same in an app without a renderer.
//!
//! What hides a light: a mesh with a `StandardMaterial` that is opaque or
//! alpha-masked and emits nothing (an emissive mesh is a lamp, whose own
//! housing does not hide its light), or a mesh with any other material;
//! not the source's own mesh, a hidden entity, or an entity
//! marked [`NoGlareOcclusion`]. Hits in the last `margin` of a ray (the
//! light's radius, at least [`MIN_MARGIN_M`]) are not counted, so that a
//! light set just inside its lamp's surface still shines.
//!
//! Cost: per source, one pass over the occluders' world bounds; per ray,
//! the bounds that passed, and the triangles of the meshes the ray enters.
//! `WindshieldStats::occlusion_rays` and `occlusion_time_s` report it.

use bevy::camera::primitives::{Aabb, MeshAabb};
use bevy::math::Affine3A;
use bevy::mesh::{Indices, PrimitiveTopology, VertexAttributeValues};
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

/// Marks a mesh that never hides a glare source (e.g. an app's own
/// windshield glass drawn opaque, or a helper volume).
#[derive(Component, Debug, Clone, Copy, Default, PartialEq, Eq, Reflect)]
#[reflect(Component)]
pub struct NoGlareOcclusion;

/// The least length at the end of a ray where hits are not counted, metres.
pub const MIN_MARGIN_M: f32 = 0.02;

/// Per camera: each source's visible fraction, smoothed over frames.
#[derive(Component, Debug, Clone, Default)]
pub struct OcclusionHistory {
    by_source: HashMap<Entity, f32>,
}

impl OcclusionHistory {
    /// The smoothed visible fraction of `source` (0 hidden … 1 in full view)
    /// as of the last frame it was seen; None for a source not seen.
    pub fn visible_fraction(&self, source: Entity) -> Option<f32> {
        self.by_source.get(&source).copied()
    }

    /// Sources with a visible share kept (those in view).
    pub fn sources_tracked(&self) -> usize {
        self.by_source.len()
    }

    /// Moves `source`'s fraction towards `target` with time constant
    /// `fade_s` over `dt_s` (first order: `1 − e^{−dt/τ}` of the way), and
    /// returns it. A source seen for the first time starts at `target`.
    pub(crate) fn smooth(&mut self, source: Entity, target: f32, dt_s: f32, fade_s: f32) -> f32 {
        let step = if fade_s > 0.0 { 1.0 - (-dt_s.max(0.0) / fade_s).exp() } else { 1.0 };
        let v = self.by_source.entry(source).or_insert(target);
        *v += (target - *v) * step;
        *v
    }

    /// Forgets the sources not in `keep`.
    pub(crate) fn retain(&mut self, keep: impl Fn(&Entity) -> bool) {
        self.by_source.retain(|e, _| keep(e));
    }
}

struct Occluder {
    entity: Entity,
    local_from_world: Affine3A,
    local: Aabb,
    world_min: Vec3,
    world_max: Vec3,
    mesh: AssetId<Mesh>,
}

/// What [`OcclusionScene::gather`] reads of each mesh entity.
pub(crate) type OccluderItem<'a> = (
    Entity,
    &'a Mesh3d,
    &'a GlobalTransform,
    Option<&'a Aabb>,
    Option<&'a InheritedVisibility>,
    Option<&'a MeshMaterial3d<StandardMaterial>>,
);

/// This frame's occluders, gathered once for every camera, and one
/// source's candidates among them; kept by the system from frame to frame so
/// that neither list is allocated anew each frame.
#[derive(Default)]
pub(crate) struct OcclusionScene {
    occluders: Vec<Occluder>,
    /// Indices into `occluders` near the source being tested.
    near: Vec<usize>,
}

/// What the occlusion of one source cost.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct OcclusionCost {
    pub rays: usize,
}

impl OcclusionScene {
    /// The occluders among `items` (see the module's rules; the caller
    /// leaves out [`NoGlareOcclusion`] meshes).
    pub(crate) fn gather<'q>(
        &mut self,
        items: impl IntoIterator<Item = OccluderItem<'q>>,
        meshes: &Assets<Mesh>,
        materials: Option<&Assets<StandardMaterial>>,
    ) {
        self.occluders.clear();
        for (entity, mesh, gt, aabb, visibility, material) in items {
            if visibility.is_some_and(|v| !v.get()) {
                continue;
            }
            if let Some(m) = material.and_then(|m| materials.and_then(|mats| mats.get(&m.0))) {
                let see_through = !matches!(m.alpha_mode, AlphaMode::Opaque | AlphaMode::Mask(_));
                let emits = m.emissive.red > 0.0 || m.emissive.green > 0.0 || m.emissive.blue > 0.0;
                if see_through || emits {
                    continue;
                }
            }
            let Some(local) = aabb.copied().or_else(|| meshes.get(&mesh.0).and_then(|m| m.compute_aabb())) else {
                continue;
            };
            let world_from_local = gt.affine();
            if !world_from_local.is_finite() || world_from_local.matrix3.determinant() == 0.0 {
                continue;
            }
            let (world_min, world_max) = world_bounds(&world_from_local, &local);
            self.occluders.push(Occluder {
                entity,
                local_from_world: world_from_local.inverse(),
                local,
                world_min,
                world_max,
                mesh: mesh.0.id(),
            });
        }
    }

    /// The fraction of `samples` rays from `eye` to points on a disc of
    /// `radius_m` about `light` (facing the eye) that reach it; `skip` (the
    /// source's own mesh) is not an occluder. All world metres.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn visible_fraction(
        &mut self,
        meshes: &Assets<Mesh>,
        eye: Vec3,
        light: Vec3,
        radius_m: f32,
        samples: u32,
        skip: Entity,
        cost: &mut OcclusionCost,
    ) -> f32 {
        let axis = light - eye;
        let distance = axis.length();
        if samples == 0 || !(distance > 0.0) || !distance.is_finite() {
            return 1.0;
        }
        let radius = if radius_m.is_finite() { radius_m.clamp(0.0, 0.5 * distance) } else { 0.0 };
        let margin = radius.max(MIN_MARGIN_M);
        let (u, v) = (axis / distance).any_orthonormal_pair();
        // Candidates: the occluders whose bounds meet the box around the
        // eye and the light's disc.
        let lo = eye.min(light - Vec3::splat(radius));
        let hi = eye.max(light + Vec3::splat(radius));
        self.near.clear();
        let meets = |o: &Occluder| o.entity != skip && o.world_min.cmple(hi).all() && o.world_max.cmpge(lo).all();
        self.near.extend(self.occluders.iter().enumerate().filter(|(_, o)| meets(o)).map(|(k, _)| k));
        let mut seen = 0;
        for i in 0..samples {
            // Vogel's spiral: equal areas per sample over the disc.
            let r = radius * ((i as f32 + 0.5) / samples as f32).sqrt();
            let a = i as f32 * 2.399_963_3; // the golden angle, rad
            let target = light + r * (a.cos() * u + a.sin() * v);
            cost.rays += 1;
            let to = target - eye;
            let len = to.length();
            let t_max = (len - margin).max(0.0);
            if !self.near.iter().any(|&k| hits(meshes, &self.occluders[k], eye, to / len, t_max)) {
                seen += 1;
            }
        }
        seen as f32 / samples as f32
    }
}

/// Whether the ray `origin + t·dir` (world, `dir` unit) meets a triangle of
/// `o` at 0 < t < t_max. A mesh whose data is not in the main world
/// (extracted to the renderer only) counts by its bounds.
fn hits(meshes: &Assets<Mesh>, o: &Occluder, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
    let p = o.local_from_world.transform_point3(origin);
    let d = o.local_from_world.transform_vector3(dir);
    // t is kept in world units: the local direction is not renormalised.
    if !slab(p, d, &o.local, t_max) {
        return false;
    }
    let Some(mesh) = meshes.get(o.mesh) else { return true };
    if mesh.primitive_topology() != PrimitiveTopology::TriangleList {
        return false;
    }
    let Ok(VertexAttributeValues::Float32x3(positions)) = mesh.try_attribute(Mesh::ATTRIBUTE_POSITION) else {
        return true;
    };
    let hit = |a: usize, b: usize, c: usize| match (positions.get(a), positions.get(b), positions.get(c)) {
        (Some(a), Some(b), Some(c)) => triangle(p, d, Vec3::from(*a), Vec3::from(*b), Vec3::from(*c), t_max),
        _ => false,
    };
    match mesh.try_indices() {
        Ok(Indices::U16(ix)) => ix.chunks_exact(3).any(|t| hit(t[0] as usize, t[1] as usize, t[2] as usize)),
        Ok(Indices::U32(ix)) => ix.chunks_exact(3).any(|t| hit(t[0] as usize, t[1] as usize, t[2] as usize)),
        Err(_) => (0..positions.len() / 3).any(|t| hit(3 * t, 3 * t + 1, 3 * t + 2)),
    }
}

/// The world-space box around `local` moved by `m` (Arvo 1990, "Transforming
/// axis-aligned bounding boxes", Graphics Gems).
fn world_bounds(m: &Affine3A, local: &Aabb) -> (Vec3, Vec3) {
    let c = m.transform_point3a(local.center);
    let h = local.half_extents;
    let e = m.matrix3.x_axis.abs() * h.x + m.matrix3.y_axis.abs() * h.y + m.matrix3.z_axis.abs() * h.z;
    (Vec3::from(c - e), Vec3::from(c + e))
}

/// Whether the ray meets the box at some 0 ≤ t ≤ t_max (the slab method;
/// Kay & Kajiya 1986).
fn slab(p: Vec3, d: Vec3, b: &Aabb, t_max: f32) -> bool {
    let (lo, hi) = (Vec3::from(b.min()), Vec3::from(b.max()));
    let (mut t0, mut t1) = (0.0f32, t_max);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return false;
            }
            continue;
        }
        let inv = 1.0 / d[k];
        let (a, b) = ((lo[k] - p[k]) * inv, (hi[k] - p[k]) * inv);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// Möller–Trumbore, both faces: whether the ray meets triangle abc at
/// 0 < t < t_max.
fn triangle(p: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3, t_max: f32) -> bool {
    let (e1, e2) = (b - a, c - a);
    let q = d.cross(e2);
    let det = e1.dot(q);
    if det.abs() < 1e-12 {
        return false;
    }
    let inv = 1.0 / det;
    let s = p - a;
    let u = s.dot(q) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let r = s.cross(e1);
    let v = d.dot(r) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(r) * inv;
    t > 0.0 && t < t_max
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_meets_the_triangles_it_crosses_and_no_others() {
        let (a, b, c) = (Vec3::new(-1.0, -1.0, 5.0), Vec3::new(1.0, -1.0, 5.0), Vec3::new(0.0, 1.0, 5.0));
        assert!(triangle(Vec3::ZERO, Vec3::Z, a, b, c, 10.0));
        assert!(!triangle(Vec3::ZERO, Vec3::Z, a, b, c, 4.9), "beyond t_max");
        assert!(!triangle(Vec3::ZERO, -Vec3::Z, a, b, c, 10.0), "behind the origin");
        assert!(!triangle(Vec3::new(2.0, 0.0, 0.0), Vec3::Z, a, b, c, 10.0), "beside it");
        assert!(triangle(Vec3::new(0.0, 0.0, 10.0), -Vec3::Z, a, b, c, 10.0), "the back face counts too");
    }

    #[test]
    fn the_slab_test_sees_a_box_on_the_segment_only() {
        let b = Aabb::from_min_max(Vec3::new(-1.0, -1.0, 4.0), Vec3::new(1.0, 1.0, 6.0));
        assert!(slab(Vec3::ZERO, Vec3::Z, &b, 10.0));
        assert!(!slab(Vec3::ZERO, Vec3::Z, &b, 3.0));
        assert!(!slab(Vec3::new(0.0, 2.0, 0.0), Vec3::Z, &b, 10.0));
        assert!(slab(Vec3::new(0.0, 0.0, 5.0), Vec3::X, &b, 10.0), "starting inside");
    }

    #[test]
    fn smoothing_moves_a_fixed_share_of_the_way_each_frame() {
        let mut h = OcclusionHistory::default();
        let e = Entity::from_raw_u32(7).unwrap();
        assert_eq!(h.smooth(e, 1.0, 1.0 / 60.0, 0.05), 1.0, "a new source starts where it is");
        let step = 1.0 - (-1.0f32 / 60.0 / 0.05).exp();
        let v = h.smooth(e, 0.0, 1.0 / 60.0, 0.05);
        assert!((v - (1.0 - step)).abs() < 1e-6, "{v}");
        assert_eq!(h.smooth(e, 0.0, 1.0 / 60.0, 0.0), 0.0, "no fade: at once");
        assert_eq!(h.smooth(e, 0.5, 0.0, 0.05), 0.0, "no time, no change");
    }
}
