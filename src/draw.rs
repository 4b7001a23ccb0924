//! Drawing the glare, interim CPU path: each visible source's PSF as an
//! additive, camera-facing quad just beyond the near plane, textured with
//! the PSF (so it lands in the HDR target before tonemapping, through
//! Bevy's own transparent pass). Shift-variant by construction: every
//! source has its own PSF. The render-world passes of issue 6 replace this.
//!
//! Radiometry (small angles): a point light of `I` lumens at distance r
//! gives the pupil an illuminance `E = I/(4π r²)` lux; sample i of a
//! unit-sum PSF of angular pitch Δθ then has luminance `E·T·τ·p_i/Δθ²`
//! nits (T: the glass's Fresnel transmittance, τ: the patch's transmitted
//! fraction). The central 5×5 samples (the Airy core, ±2.5 λ/D) are left
//! out: that is the direct image of the source, which the scene renders.

use crate::psf::GlarePsf;
use crate::sources::VisibleGlare;
use bevy::asset::RenderAssetUsages;
use bevy::camera::Exposure;
use bevy::camera::visibility::NoFrustumCulling;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use std::sync::Arc;

/// Distance of the glare quads from the eye, metres (beyond Bevy's default
/// 0.1 m near plane, in front of any cockpit geometry).
pub const GLARE_QUAD_DISTANCE_M: f32 = 0.12;

/// A glare quad drawn for `source` by camera `camera`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq)]
pub struct GlareSprite {
    /// The camera whose windshield makes this glare.
    pub camera: Entity,
    /// The light it belongs to.
    pub source: Entity,
}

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
}

/// Largest value a glare quad (or the convolution) writes into the HDR
/// target (after the camera's exposure). Bevy's HDR target is Rgba16Float
/// (max 65 504): a brighter sum stores Inf, which comes out of tonemapping
/// black. A quarter of the range leaves room for two overlapping clamped
/// quads and as much of the scene's own light again (half, 32 768, did not:
/// two such quads alone sum to 65 536, tests/plugin.rs); the display
/// saturates long before (1.0 is white).
pub const MAX_GLARE_HDR_VALUE: f32 = 16_384.0;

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
#[derive(Component, Default)]
pub struct GlareSprites {
    by_source: HashMap<Entity, SpriteRecord>,
    frame: u32,
    mesh: Option<Handle<Mesh>>,
}

/// Peak-normalised [`glare_weights`] as an Rgba16Float image, and the
/// peak's share of the light.
fn psf_image(psf: &GlarePsf) -> (Image, f32) {
    let n = psf.n as u32;
    let (data, peak) = match &psf.texture {
        // Made by the PSF's job on the pool, off the frame.
        Some(t) => (t.0.clone(), t.1),
        None => psf_texture(psf),
    };
    let size = Extent3d { width: n, height: n, depth_or_array_layers: 1 };
    let mut image = Image::default();
    image.texture_descriptor.size = size;
    image.texture_descriptor.dimension = TextureDimension::D2;
    image.texture_descriptor.format = TextureFormat::Rgba16Float;
    image.texture_descriptor.mip_level_count = mip_levels(psf.n) as u32;
    image.data = Some(data);
    image.asset_usage = RenderAssetUsages::RENDER_WORLD;
    // The whole chain, sampled trilinearly whatever the app's default.
    image.sampler = bevy::image::ImageSampler::linear();
    (image, peak)
}

/// Mip levels of an n×n PSF texture (n a power of two): n, n/2 … 1.
fn mip_levels(n: usize) -> usize {
    n.max(1).trailing_zeros() as usize + 1
}

/// The PSF's glare per sample, linear RGB, with the unit-sum normalisation
/// of [`GlarePsf`]: the Airy core (central 5×5, the direct image the scene
/// renders) removed, and a radial cos² taper over the window's outer 40 %
/// (zero beyond the inscribed circle) so that its square edge never shows.
pub(crate) fn glare_weights(psf: &GlarePsf) -> Vec<[f32; 3]> {
    let n = psf.n;
    let c = n / 2;
    let taper = |i: usize| {
        let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
        let r = (x * x + y * y).sqrt() / c as f32;
        if r <= 0.6 {
            1.0
        } else if r >= 1.0 {
            0.0
        } else {
            (std::f32::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
        }
    };
    let core = |i: usize| (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
    let weight = |i: usize, v: [f32; 3]| {
        let t = if core(i) { 0.0 } else { taper(i) };
        [v[0] * t, v[1] * t, v[2] * t]
    };
    match &psf.rgb {
        Some(rgb) => rgb.iter().enumerate().map(|(i, v)| weight(i, *v)).collect(),
        None => psf.intensity.iter().enumerate().map(|(i, v)| weight(i, [*v; 3])).collect(),
    }
}

/// The Rgba16Float bytes of [`psf_image`] (the [`glare_weights`] over
/// their peak) with their mip chain, and the peak. Each level is the 2×2
/// mean of the one above: a 1024² PSF drawn on a quad 20 pixels wide is
/// then sampled from a level near its footprint, and keeps the light of
/// streaks thinner than a pixel (sampled from level 0 alone it speckled
/// and lost a third of its light in `tests/render.rs`).
pub(crate) fn psf_texture(psf: &GlarePsf) -> (Vec<u8>, f32) {
    let weights = glare_weights(psf);
    // The peak of the untapered glare (the core left out), kept in f32.
    let (n, c) = (psf.n, psf.n / 2);
    let core = |i: usize| (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
    let peak = match &psf.rgb {
        Some(rgb) => rgb.iter().enumerate().filter(|(i, _)| !core(*i)).flat_map(|(_, v)| *v).fold(0.0f32, f32::max),
        None => psf.intensity.iter().enumerate().filter(|(i, _)| !core(*i)).map(|(_, v)| *v).fold(0.0f32, f32::max),
    };
    let inv = if peak > 0.0 { 1.0 / peak } else { 0.0 };
    let mut level: Vec<[f32; 3]> = weights.iter().map(|v| v.map(|c| (c * inv).max(0.0))).collect();
    let mut side = n;
    let mut data = Vec::with_capacity(weights.len() * 8 * 4 / 3 + 8);
    for _ in 0..mip_levels(n) {
        for v in &level {
            for ch in [v[0], v[1], v[2], 1.0] {
                data.extend_from_slice(&half::f16::from_f32(ch).to_le_bytes());
            }
        }
        if side == 1 {
            break;
        }
        let half_side = side / 2;
        level = (0..half_side * half_side)
            .map(|i| {
                let (y, x) = (2 * (i / half_side), 2 * (i % half_side));
                let at = |yy: usize, xx: usize| level[yy * side + xx];
                let q = [at(y, x), at(y, x + 1), at(y + 1, x), at(y + 1, x + 1)];
                std::array::from_fn(|c| 0.25 * (q[0][c] + q[1][c] + q[2][c] + q[3][c]))
            })
            .collect();
        side = half_side;
    }
    (data, peak)
}

/// Spawns, updates and removes the glare quads of every windshield camera.
/// Does nothing in apps without meshes and standard materials (no PBR).
#[allow(clippy::too_many_arguments)]
pub fn draw_glare_sprites(
    mut commands: Commands,
    mut cameras: Query<
        (Entity, &GlobalTransform, &VisibleGlare, Option<&mut GlareSprites>, Option<&Exposure>),
        Without<GlareSprite>,
    >,
    sources: Query<&GlobalTransform, Without<GlareSprite>>,
    mut transforms: Query<(&mut Transform, &mut GlobalTransform), With<GlareSprite>>,
    all_sprites: Query<(Entity, &GlareSprite)>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    materials: Option<ResMut<Assets<StandardMaterial>>>,
    images: Option<ResMut<Assets<Image>>>,
) {
    let (Some(mut meshes), Some(mut materials), Some(mut images)) = (meshes, materials, images) else { return };
    // Quads whose camera lost its windshield go with it (their assets are
    // freed with their last handle).
    for (sprite, g) in &all_sprites {
        if cameras.get(g.camera).is_err() {
            commands.entity(sprite).despawn();
        }
    }
    for (camera, camera_gt, glare, sprites, exposure) in &mut cameras {
        let max_nits = MAX_GLARE_HDR_VALUE / exposure.copied().unwrap_or_default().exposure();
        let Some(mut sprites) = sprites else {
            commands.entity(camera).insert(GlareSprites::default());
            continue;
        };
        let mesh = sprites.mesh.get_or_insert_with(|| meshes.add(Rectangle::new(1.0, 1.0))).clone();
        let eye = camera_gt.translation();
        // Records not stamped with this frame lost their source (no
        // per-frame collection: this runs every frame).
        sprites.frame = sprites.frame.wrapping_add(1);
        let frame = sprites.frame;
        for s in &glare.sources {
            let Some(psf) = &s.psf else { continue };
            let Ok(source_gt) = sources.get(s.entity) else { continue };
            let to_source = source_gt.translation() - eye;
            let r2 = to_source.length_squared().max(1e-6);
            let illuminance_lux = s.intensity / (4.0 * std::f32::consts::PI * r2);
            let mut make_assets = |psf: &Arc<GlarePsf>| {
                let (image, peak) = psf_image(psf);
                let pitch = psf.angular_pitch_rad as f32;
                let nits = (illuminance_lux * s.transmittance * psf.transmitted_fraction * peak / (pitch * pitch))
                    .min(max_nits);
                let image = images.add(image);
                let material = materials.add(StandardMaterial {
                    base_color: Color::BLACK,
                    emissive: LinearRgba::rgb(nits, nits, nits),
                    emissive_texture: Some(image.clone()),
                    alpha_mode: AlphaMode::Add,
                    unlit: false,
                    ..default()
                });
                SpriteAssets { image, material, psf: psf.clone(), illuminance_lux }
            };
            match sprites.by_source.get_mut(&s.entity) {
                None => {
                    let shown = make_assets(psf);
                    let entity = commands
                        .spawn((
                            GlareSprite { camera, source: s.entity },
                            Mesh3d(mesh.clone()),
                            MeshMaterial3d(shown.material.clone()),
                            Transform::default(),
                            // Always in front of the camera, towards a source it sees.
                            NoFrustumCulling,
                        ))
                        .id();
                    sprites
                        .by_source
                        .insert(s.entity, SpriteRecord { entity, seen_frame: frame, shown, pending: None });
                }
                Some(r) => match &mut r.pending {
                    Some((_, age)) if *age + 1 < SWAP_AFTER_FRAMES => *age += 1,
                    Some(_) => {
                        if let Some((next, _)) = r.pending.take() {
                            commands.entity(r.entity).insert(MeshMaterial3d(next.material.clone()));
                            let old = std::mem::replace(&mut r.shown, next);
                            images.remove(&old.image);
                            materials.remove(&old.material);
                        }
                    }
                    None => {
                        let ratio = illuminance_lux / r.shown.illuminance_lux.max(f32::MIN_POSITIVE);
                        if !Arc::ptr_eq(&r.shown.psf, psf) || (ratio - 1.0).abs() > RELATIVE_BRIGHTNESS_STEP {
                            r.pending = Some((make_assets(psf), 0));
                        }
                    }
                },
            }
            let Some(r) = sprites.by_source.get_mut(&s.entity) else { continue };
            r.seen_frame = frame;
            let (shown, pitch) = (&r.shown.psf, r.shown.psf.angular_pitch_rad as f32);
            let side = GLARE_QUAD_DISTANCE_M * shown.n as f32 * pitch;
            let transform = Transform {
                translation: eye + to_source.normalize_or_zero() * GLARE_QUAD_DISTANCE_M,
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
                    commands.entity(r.entity).insert((transform, GlobalTransform::from(transform)));
                }
            }
        }
        sprites.by_source.retain(|_, r| {
            let keep = r.seen_frame == frame;
            if !keep {
                commands.entity(r.entity).despawn();
                for a in std::iter::once(&r.shown).chain(r.pending.as_ref().map(|(a, _)| a)) {
                    images.remove(&a.image);
                    materials.remove(&a.material);
                }
            }
            keep
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PSF spanning 1e5 : 1 and more (the headlight-to-background ratio
    /// of issue 9) survives the Rgba16Float texture: no Inf or NaN, 1e-5 ×
    /// peak is not flushed to zero, and each texel is within f16's half
    /// ulp (2⁻¹¹ relative, 2⁻²⁵ absolute for subnormals) of value/peak ×
    /// taper. The peak's own scale stays in f32 (the material's emissive).
    #[test]
    fn psf_textures_keep_a_1e5_to_1_range_within_f16_rounding() {
        let n = 64;
        let mut intensity = vec![0.0f32; n * n];
        for (i, v) in intensity.iter_mut().enumerate() {
            // Decades from 1e-7 to 1 across the grid, one at 3e30.
            *v = 10f32.powf(-7.0 * ((i * 37) % (n * n)) as f32 / (n * n) as f32);
        }
        intensity[5] = 3e30;
        let psf = GlarePsf::new(n, 1e-4, intensity.clone(), None, 0.5);
        let (image, peak) = psf_image(&psf);
        assert_eq!(peak, 3e30, "the peak's scale is kept in f32");
        let data = image.data.as_ref().unwrap();
        let c = n / 2;
        for (i, v) in intensity.iter().enumerate() {
            let got = half::f16::from_le_bytes([data[8 * i], data[8 * i + 1]]).to_f32();
            assert!(got.is_finite() && got >= 0.0, "texel {i}: {got}");
            let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
            let r = (x * x + y * y).sqrt() / c as f32;
            let taper = if r <= 0.6 {
                1.0
            } else if r >= 1.0 {
                0.0
            } else {
                (std::f32::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
            };
            let core = (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
            let want = if core { 0.0 } else { v / peak * taper };
            assert!((got - want).abs() <= want * 2f32.powi(-11) + 2f32.powi(-25), "texel {i}: {got} vs {want}");
        }
        // Peak-normalised to the brightest texel (the usual case): 1e-5 of
        // it is an f16 subnormal (below 6.1e-5), kept to ±3e-8 × peak (0.3 %
        // of itself), never zero; far below the f32 bound of 2e-6 × peak.
        let mut psf = psf;
        psf.intensity[5] = 1.0;
        let (image, peak) = psf_image(&psf);
        assert_eq!(peak, 1.0);
        let data = image.data.as_ref().unwrap();
        for (i, v) in psf.intensity.iter().enumerate() {
            let got = half::f16::from_le_bytes([data[8 * i], data[8 * i + 1]]).to_f32();
            let (y, x) = ((i / n) as f32 - c as f32, (i % n) as f32 - c as f32);
            let core = (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2;
            if !core && (x * x + y * y).sqrt() / (c as f32) <= 0.6 && *v >= 1e-5 {
                assert!(got > 0.0 && (got - v).abs() <= v * 2f32.powi(-11) + 2f32.powi(-25), "texel {i}: {got} vs {v}");
            }
        }
        // The mip chain: every level down to 1×1, each keeping the light.
        let texels: usize = (0..mip_levels(n)).map(|k| (n >> k) * (n >> k)).sum();
        assert_eq!((data.len(), image.texture_descriptor.mip_level_count), (texels * 8, 7));
        let level_sum = |k: usize| {
            let start: usize = (0..k).map(|j| (n >> j) * (n >> j)).sum();
            let side = n >> k;
            (start..start + side * side)
                .map(|i| half::f16::from_le_bytes([data[8 * i + 2], data[8 * i + 3]]).to_f64())
                .sum::<f64>()
                * (1 << (2 * k)) as f64
        };
        for k in 1..7 {
            let (a, b) = (level_sum(0), level_sum(k));
            assert!((a - b).abs() <= 2e-3 * a, "level {k} keeps the light: {b} vs {a}");
        }
    }
}
