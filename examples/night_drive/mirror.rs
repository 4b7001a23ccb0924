//! The rear-view mirror: a second camera under the roof, looking back,
//! rendering into its own image. It has no `Windshield` (what it sees comes
//! through the rear window, which this drive does not streak), so it must
//! show none of the driver's glare: the plugin draws a windshield's glare
//! for its own camera only. In a window the image is shown in an egui area
//! at the top of the view; headless, it is pasted into each frame.

use crate::scene::{DriverCamera, Ego, RenderTo};
use bevy::asset::RenderAssetUsages;
use bevy::camera::{Exposure, RenderTarget};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat, TextureUsages};

/// Width over height of the mirror's glass.
const MIRROR_ASPECT: f32 = 3.5;
/// Vertical field of view of the mirror, radians (an interior mirror shows
/// about 20° of the road behind across its width; this is its height's).
const MIRROR_FOV_RAD: f32 = 0.1;
/// Where the mirror hangs, in the own car's frame (metres; the car drives
/// along −z, the driver's eye is at (−0.35, 1.2, 0)).
const MIRROR_AT_M: Vec3 = Vec3::new(0.0, 1.32, -0.5);

/// The mirror camera.
#[derive(Component)]
pub struct MirrorCamera;

/// The image the mirror camera renders into.
#[derive(Resource, Clone)]
pub struct MirrorImage(pub Handle<Image>);

/// The mirror's size in a `frame`-sized view: a quarter of its width.
pub fn mirror_size(frame: UVec2) -> UVec2 {
    let w = (frame.x / 4).max(8);
    UVec2::new(w, ((w as f32 / MIRROR_ASPECT).round() as u32).max(2))
}

/// The mirror's top-left pixel in a `frame`-sized view (centred, near the top).
pub fn mirror_origin(frame: UVec2) -> UVec2 {
    UVec2::new((frame.x - mirror_size(frame).x) / 2, frame.y / 40)
}

/// Spawns the mirror camera and its image, sized for the driver's view.
pub fn spawn_mirror(
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
    ego: Single<Entity, With<Ego>>,
    exposure: Single<&Exposure, With<DriverCamera>>,
    target: Option<Res<RenderTo>>,
    windows: Query<&Window>,
) {
    let frame = match target.as_ref().and_then(|t| images.get(&t.0)) {
        Some(image) => image.size(),
        None => windows.iter().next().map_or(UVec2::new(1280, 720), |w| w.physical_size()),
    };
    let size = mirror_size(frame);
    let mut image = Image::new_fill(
        Extent3d { width: size.x, height: size.y, depth_or_array_layers: 1 },
        TextureDimension::D2,
        &[0, 0, 0, 255],
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    // A render target, sampled by egui, and read back by headless runs.
    image.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT | TextureUsages::COPY_SRC;
    let image = images.add(image);
    commands.insert_resource(MirrorImage(image.clone()));
    commands.spawn((
        MirrorCamera,
        Camera3d::default(),
        // Before the driver's camera, so that a frame shows this frame's mirror.
        Camera { order: -1, ..default() },
        RenderTarget::Image(image.into()),
        Projection::Perspective(PerspectiveProjection { fov: MIRROR_FOV_RAD, ..default() }),
        Exposure { ev100: exposure.ev100 },
        Transform::from_translation(MIRROR_AT_M).looking_to(Vec3::Z, Vec3::Y),
        ChildOf(*ego),
    ));
}

/// Shows the mirror at the top centre of the window (an egui area whose
/// image is flipped left to right, as a mirror's is).
pub fn show_mirror(
    mut contexts: bevy_egui::EguiContexts,
    mirror: Option<Res<MirrorImage>>,
    images: Res<Assets<Image>>,
    mut texture: Local<Option<bevy_egui::egui::TextureId>>,
) -> Result {
    use bevy_egui::egui;
    let Some(mirror) = mirror else { return Ok(()) };
    let Some(size) = images.get(&mirror.0).map(|i| i.size()) else { return Ok(()) };
    let id = *texture.get_or_insert_with(|| contexts.add_image(bevy_egui::EguiTextureHandle::Weak(mirror.0.id())));
    let ctx = contexts.ctx_mut()?;
    let points = egui::vec2(size.x as f32, size.y as f32) / ctx.pixels_per_point();
    egui::Area::new(egui::Id::new("rear-view mirror")).anchor(egui::Align2::CENTER_TOP, [0.0, 8.0]).show(ctx, |ui| {
        let flipped = egui::Rect::from_min_max(egui::pos2(1.0, 0.0), egui::pos2(0.0, 1.0));
        ui.add(egui::Image::new(egui::load::SizedTexture::new(id, points)).uv(flipped));
    });
    Ok(())
}

/// Pastes the mirror's `size` RGBA8 rows into a `frame`-sized RGBA8 frame,
/// mirrored left to right (a mirror shows the road behind reversed), with
/// a one-pixel dark rim.
pub fn paste_mirror(frame_rgba: &mut [u8], frame: UVec2, mirror_rgba: &[u8], size: UVec2) {
    let origin = mirror_origin(frame);
    let (fw, mw) = (frame.x as usize, size.x as usize);
    for y in 0..size.y as usize {
        for x in 0..mw {
            let (fx, fy) = (origin.x as usize + x, origin.y as usize + y);
            if fx >= fw || fy >= frame.y as usize {
                continue;
            }
            let rim = x == 0 || y == 0 || x + 1 == mw || y + 1 == size.y as usize;
            let src = 4 * (y * mw + (mw - 1 - x));
            let dst = 4 * (fy * fw + fx);
            let px =
                if rim { [8, 8, 8, 255] } else { [mirror_rgba[src], mirror_rgba[src + 1], mirror_rgba[src + 2], 255] };
            frame_rgba[dst..dst + 4].copy_from_slice(&px);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mirror_is_pasted_reversed_inside_its_rim() {
        let frame = UVec2::new(64, 40);
        let size = mirror_size(frame);
        assert_eq!(size, UVec2::new(16, 5));
        let mirror: Vec<u8> = (0..size.x * size.y).flat_map(|i| [(i % size.x) as u8, 0, 0, 255]).collect();
        let mut out = vec![0u8; (4 * frame.x * frame.y) as usize];
        paste_mirror(&mut out, frame, &mirror, size);
        let o = mirror_origin(frame);
        let at = |x: u32, y: u32| out[(4 * ((o.y + y) * frame.x + o.x + x)) as usize];
        assert_eq!(at(1, 2), 14, "column 1 shows the mirror's column 14");
        assert_eq!(at(14, 2), 1);
        assert_eq!(at(0, 2), 8, "rim");
    }
}
