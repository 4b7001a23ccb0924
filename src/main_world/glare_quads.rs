//! The per-source glare as meshes ([`crate::PerSourceDrawing::Quads`]):
//! each of a camera's [`GlareInstances`] as an additive, camera-facing quad
//! just beyond the near plane, textured with its drawn glare, so that it
//! lands in the HDR target before bloom and tonemapping through Bevy's own
//! transparent pass. The glare pass of the render world draws the same list
//! from the PSF atlas in one instanced draw, and is the default; the quads
//! stay as the reference it is checked against.
//!
//! The app owns its entities: a quad it despawned (a level change that
//! clears every mesh) is forgotten and drawn anew, never written to.

use super::glare_instances::{GLARE_QUAD_DISTANCE_M, GlareInstances, glare_luminance_nits};
use super::psf::cache::PsfCache;
use super::sources::GlareSprite;
use crate::maths::GlarePsf;
use crate::maths::psf_texture::psf_image;
use crate::stats::WindshieldStats;
use bevy::camera::visibility::NoFrustumCulling;
use bevy::camera::visibility::RenderLayers;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use std::sync::Arc;

/// Frames a new PSF's image and material get to reach the GPU before the
/// quad switches to them. Bevy hides an entity whose material is being
/// re-prepared (its render assets drop the old version as soon as a new
/// one is extracted, and a material waits a frame for a just-changed
/// image), so editing the assets in place blanks a source whose PSF
/// changes every frame, e.g. a passing car. New assets, switched to when
/// ready, keep the old glare on screen meanwhile.
const SWAP_AFTER_FRAMES: u8 = 2;

struct SpriteAssets {
    image: Handle<Image>,
    material: Handle<StandardMaterial>,
    psf: Arc<GlarePsf>,
    /// The light at the pupil the material's brightness was set for, lux.
    illuminance_lux: f32,
    /// The source colour the material was tinted with.
    color: Vec3,
}

/// New assets also when the light at the pupil changed by more than this
/// fraction (a source approaching head-on keeps its PSF but brightens).
const RELATIVE_BRIGHTNESS_STEP: f32 = 0.1;

struct SpriteRecord {
    entity: Entity,
    /// The last frame its source was visible with a PSF.
    seen_frame: u32,
    shown: SpriteAssets,
    /// The next PSF's assets and the frames they have had to upload.
    pending: Option<(SpriteAssets, u8)>,
}

/// The glare quads of one camera.
#[derive(Component)]
pub struct GlareSprites {
    by_source: HashMap<Entity, SpriteRecord>,
    frame: u32,
    mesh: Option<Handle<Mesh>>,
    /// The render layer of this camera's quads, which this camera alone is
    /// given: another camera (a mirror, a second monitor) never sees them.
    layer: usize,
}

/// The first of the render layers the plugin gives glare quads, one per
/// windshield camera (`GLARE_LAYERS` of them, reused in turn): apps keep
/// the low layers for themselves.
pub const GLARE_LAYER_BASE: usize = 16;

/// How many cameras' quads get layers of their own before they are reused
/// (one 64-bit block of layers).
const GLARE_LAYERS: usize = 48;

impl Default for GlareSprites {
    fn default() -> Self {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed) % GLARE_LAYERS;
        Self { by_source: HashMap::new(), frame: 0, mesh: None, layer: GLARE_LAYER_BASE + k }
    }
}

/// Frees a record's image and material assets.
fn free_assets(r: &SpriteRecord, images: &mut Assets<Image>, materials: &mut Assets<StandardMaterial>) {
    for a in std::iter::once(&r.shown).chain(r.pending.as_ref().map(|(a, _)| a)) {
        images.remove(&a.image);
        materials.remove(&a.material);
    }
}

/// Spawns, updates and removes the glare quads of every windshield camera
/// whose glare the quads draw (and removes them where the glare pass took
/// over). Does nothing in apps without meshes and standard materials (no
/// PBR).
#[allow(clippy::type_complexity)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn draw_glare_quads(
    mut commands: Commands,
    mut cameras: Query<
        (
            Entity,
            &GlobalTransform,
            &GlareInstances,
            Option<&mut GlareSprites>,
            Option<&RenderLayers>,
            Option<&mut WindshieldStats>,
            Option<&mut PsfCache>,
        ),
        Without<GlareSprite>,
    >,
    mut transforms: Query<(&mut Transform, &mut GlobalTransform), With<GlareSprite>>,
    all_sprites: Query<(Entity, &GlareSprite)>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    materials: Option<ResMut<Assets<StandardMaterial>>>,
    images: Option<ResMut<Assets<Image>>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    let (Some(mut meshes), Some(mut materials), Some(mut images)) = (meshes, materials, images) else { return };
    // Quads whose camera lost its windshield go with it (their assets are
    // freed with their last handle).
    for (sprite, g) in &all_sprites {
        if cameras.get(g.camera).is_err() {
            commands.entity(sprite).try_despawn();
        }
    }
    for (camera, camera_gt, glare, sprites, layers, stats, mut cache) in &mut cameras {
        // Bytes of the glare textures made this frame (Bevy uploads each
        // whole, its mip chain with it).
        let mut texture_bytes = 0;
        let Some(mut sprites) = sprites else {
            if !glare.atlas_pass {
                commands.entity(camera).try_insert(GlareSprites::default());
            }
            continue;
        };
        if glare.atlas_pass {
            // The glare pass draws this camera's glare: no quads are left.
            for r in sprites.by_source.values() {
                commands.entity(r.entity).try_despawn();
                free_assets(r, &mut images, &mut materials);
            }
            sprites.by_source.clear();
            continue;
        }
        let max_nits = glare.max_hdr_value / glare.exposure.max(f32::MIN_POSITIVE);
        // The camera sees its own quads' layer, whatever layers the app
        // gives it (put back if the app replaces them).
        let layer = sprites.layer;
        let layers = layers.cloned().unwrap_or_default();
        if !layers.iter().any(|l| l == layer) {
            commands.entity(camera).try_insert(layers.with(layer));
        }
        // Quads the app despawned: their records go (with their assets), and
        // their sources get new quads below.
        sprites.by_source.retain(|_, r| {
            let alive = all_sprites.contains(r.entity);
            if !alive {
                free_assets(r, &mut images, &mut materials);
            }
            alive
        });
        let mesh = sprites.mesh.get_or_insert_with(|| meshes.add(Rectangle::new(1.0, 1.0))).clone();
        let eye = camera_gt.translation();
        // Records not stamped with this frame lost their source (no
        // per-frame collection: this runs every frame).
        sprites.frame = sprites.frame.wrapping_add(1);
        let frame = sprites.frame;
        for s in &glare.sources {
            // Baked on the GPU for the glare pass: a quad needs its texture on
            // the CPU, so the source's PSF is made again, read back.
            if s.psf.is_resident() {
                if let Some(cache) = cache.as_deref_mut() {
                    cache.recompute_resident(s.source);
                }
                continue;
            }
            let illuminance_lux = s.illuminance_lux;
            let mut make_assets = |psf: &Arc<GlarePsf>| {
                let (image, _) = psf_image(psf);
                let pitch = psf.angular_pitch_rad as f32;
                // Tinted by the source's colour (unit luminance), the
                // brightest channel kept under the clamp.
                let color = s.color;
                let nits = glare_luminance_nits(illuminance_lux, s.transmittance, s.psf_scale(), pitch)
                    .min(max_nits / color.max_element().max(1.0));
                texture_bytes += image.data.as_ref().map_or(0, Vec::len);
                let image = images.add(image);
                let material = materials.add(StandardMaterial {
                    base_color: Color::BLACK,
                    emissive: LinearRgba::rgb(nits * color.x, nits * color.y, nits * color.z),
                    emissive_texture: Some(image.clone()),
                    // Light is light: the camera's exposure scales the glare
                    // as it scales every lit surface (Bevy's default, 0,
                    // writes an emissive's nits into the HDR target as they
                    // are, which drew the glare 1/exposure too bright:
                    // 1000× at the default ev100 of 9.7).
                    emissive_exposure_weight: 1.0,
                    alpha_mode: AlphaMode::Add,
                    // Lit, because an unlit material ignores its emissive;
                    // black with no specular (F0 = 0.16·reflectance² = 0), so
                    // that the scene's lights add nothing to the quad (with
                    // the default reflectance the lamp's own highlight drew
                    // the whole quad as a faint square).
                    unlit: false,
                    reflectance: 0.0,
                    perceptual_roughness: 1.0,
                    ..default()
                });
                SpriteAssets { image, material, psf: psf.clone(), illuminance_lux, color }
            };
            let psf = &s.psf;
            match sprites.by_source.get_mut(&s.source) {
                None => {
                    let shown = make_assets(psf);
                    let entity = commands
                        .spawn((
                            GlareSprite { camera, source: s.source },
                            Mesh3d(mesh.clone()),
                            MeshMaterial3d(shown.material.clone()),
                            Transform::default(),
                            // Always in front of the camera, towards a source it sees.
                            NoFrustumCulling,
                            // Light, not a surface: it neither casts nor takes shadows.
                            bevy::light::NotShadowCaster,
                            bevy::light::NotShadowReceiver,
                            RenderLayers::layer(layer),
                        ))
                        .id();
                    sprites
                        .by_source
                        .insert(s.source, SpriteRecord { entity, seen_frame: frame, shown, pending: None });
                }
                Some(r) => match &mut r.pending {
                    Some((_, age)) if *age + 1 < SWAP_AFTER_FRAMES => *age += 1,
                    Some(_) => {
                        if let Some((next, _)) = r.pending.take() {
                            commands.entity(r.entity).try_insert(MeshMaterial3d(next.material.clone()));
                            let old = std::mem::replace(&mut r.shown, next);
                            images.remove(&old.image);
                            materials.remove(&old.material);
                        }
                    }
                    None => {
                        let ratio = illuminance_lux / r.shown.illuminance_lux.max(f32::MIN_POSITIVE);
                        let recoloured = (r.shown.color - s.color).abs().max_element() > 1e-3;
                        if !Arc::ptr_eq(&r.shown.psf, psf)
                            || (ratio - 1.0).abs() > RELATIVE_BRIGHTNESS_STEP
                            || recoloured
                        {
                            r.pending = Some((make_assets(psf), 0));
                        }
                    }
                },
            }
            let Some(r) = sprites.by_source.get_mut(&s.source) else { continue };
            r.seen_frame = frame;
            let (shown, pitch) = (&r.shown.psf, r.shown.psf.angular_pitch_rad as f32);
            let side = GLARE_QUAD_DISTANCE_M * shown.n as f32 * pitch;
            let transform = Transform {
                translation: eye + camera_gt.rotation() * s.direction_view * GLARE_QUAD_DISTANCE_M,
                rotation: camera_gt.rotation(),
                scale: Vec3::new(side, side, 1.0),
            };
            // Set the global transform too: this runs after transform
            // propagation, and the glare must not lag the camera a frame.
            match transforms.get_mut(r.entity) {
                Ok((mut t, mut g)) => {
                    *t = transform;
                    *g = GlobalTransform::from(transform);
                }
                Err(_) => {
                    commands.entity(r.entity).try_insert((transform, GlobalTransform::from(transform)));
                }
            }
        }
        sprites.by_source.retain(|_, r| {
            let keep = r.seen_frame == frame;
            if !keep {
                commands.entity(r.entity).try_despawn();
                free_assets(r, &mut images, &mut materials);
            }
            keep
        });
        if let Some(mut stats) = stats {
            stats.gpu_upload_bytes += texture_bytes;
        }
    }
}
