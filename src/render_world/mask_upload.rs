//! The mask's changed rectangles, copied to its texture. The main world
//! writes the mask image without change events (so Bevy never re-extracts
//! and uploads the whole of it on a wiping frame); each frame the texels of
//! [`MaskChanges`] are copied out during extraction and written into the
//! mask's `GpuImage` with one `write_texture` per rectangle, after Bevy
//! has prepared its images.
//!
//! A rectangle whose texture does not exist yet (a mask image made this
//! frame and not yet prepared) waits; the waiting bytes of one mask never
//! exceed one whole copy of it, so nothing grows without bound.

use crate::main_world::residue::{MaskChanges, MaskRectUploads, WindshieldMask};
use crate::stats::PluginWork;
use bevy::asset::RenderAssetUsages;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{
    Extent3d, Origin3d, TexelCopyBufferLayout, TexelCopyTextureInfo, TextureAspect, TextureUsages,
};
use bevy::render::renderer::RenderQueue;
use bevy::render::texture::GpuImage;
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderSystems};

/// Adds the rectangle copies (only in apps that render).
pub(crate) struct MaskUploadPlugin;

impl Plugin for MaskUploadPlugin {
    fn build(&self, app: &mut App) {
        if app.get_sub_app(RenderApp).is_none() {
            return; // no render world: the mask lives in the main world only
        }
        app.insert_resource(MaskRectUploads);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app
            .init_resource::<PendingMaskRects>()
            .add_systems(ExtractSchedule, extract_mask_rects)
            .add_systems(Render, write_mask_rects.in_set(RenderSystems::PrepareResources));
    }
}

/// One rectangle's texels, rows packed (`R32Float`, 4 bytes a texel).
struct MaskRect {
    rect: URect,
    bytes: Vec<u8>,
}

/// Rectangles copied out of the main world and not yet written, per mask.
#[derive(Resource, Default)]
struct PendingMaskRects(HashMap<AssetId<Image>, Vec<MaskRect>>);

/// Bytes of one texel of `image`, where it is a single-plane format whose
/// texels are whole bytes (the mask's `R32Float` is).
fn texel_bytes(image: &Image) -> Option<usize> {
    let format = image.texture_descriptor.format;
    (format.block_dimensions() == (1, 1)).then(|| format.block_copy_size(None)).flatten().map(|b| b as usize)
}

/// Copies the changed rectangles' texels out of each mask image (render
/// world, during extraction).
fn extract_mask_rects(
    masks: Extract<Query<(&WindshieldMask, &MaskChanges)>>,
    images: Extract<Res<Assets<Image>>>,
    mut pending: ResMut<PendingMaskRects>,
    work: Option<Res<PluginWork>>,
) {
    let _span = work.as_ref().map(|w| w.span());
    // Masks that are gone take what waited for them with them.
    pending.0.retain(|id, _| images.contains(*id));
    for (mask, changes) in &masks {
        let Some(image) = images.get(&mask.image) else { continue };
        if changes.rects.is_empty() || changes.on_gpu || !image.asset_usage.contains(RenderAssetUsages::RENDER_WORLD) {
            continue;
        }
        let (Some(data), Some(texel)) = (image.data.as_deref(), texel_bytes(image)) else { continue };
        let (w, h) = (image.width(), image.height());
        if data.len() < w as usize * h as usize * texel {
            continue; // an app that resized the data alone: Bevy's upload is the whole story
        }
        let waiting = pending.0.entry(mask.image.id()).or_default();
        for rect in &changes.rects {
            let rect = rect.intersect(URect::new(0, 0, w, h));
            if !rect.is_empty() {
                waiting.push(MaskRect { rect, bytes: copy_rect(data, w, texel, rect) });
            }
        }
        let waiting_bytes: usize = waiting.iter().map(|r| r.bytes.len()).sum();
        if waiting_bytes > data.len() {
            // Collapse into one copy of the whole mask (newest texels).
            let all = URect::new(0, 0, w, h);
            *waiting = vec![MaskRect { rect: all, bytes: data.to_vec() }];
        }
    }
}

/// The texels of `rect` in an image `width` texels wide, rows packed.
fn copy_rect(data: &[u8], width: u32, texel_bytes: usize, rect: URect) -> Vec<u8> {
    let row_bytes = rect.width() as usize * texel_bytes;
    let mut out = Vec::with_capacity(row_bytes * rect.height() as usize);
    for row in rect.min.y..rect.max.y {
        let start = (row as usize * width as usize + rect.min.x as usize) * texel_bytes;
        out.extend_from_slice(&data[start..start + row_bytes]);
    }
    out
}

/// Writes the waiting rectangles into the masks' textures, oldest first
/// (render world, after Bevy prepared its images).
fn write_mask_rects(
    mut pending: ResMut<PendingMaskRects>,
    gpu_images: Res<RenderAssets<GpuImage>>,
    queue: Res<RenderQueue>,
    work: Option<Res<PluginWork>>,
) {
    // The bytes are counted where they are written into the image.
    let _span = work.as_ref().map(|w| w.span());
    pending.0.retain(|id, rects| {
        let Some(gpu) = gpu_images.get(*id) else { return true };
        if !gpu.texture_descriptor.usage.contains(TextureUsages::COPY_DST) {
            return false; // an app that took the copy usage away: nothing to write into
        }
        let texel = gpu.texture_descriptor.format.block_copy_size(None).unwrap_or(4) as usize;
        for MaskRect { rect, bytes } in rects.drain(..) {
            let fits = rect.max.x <= gpu.texture_descriptor.size.width
                && rect.max.y <= gpu.texture_descriptor.size.height
                && bytes.len() == (rect.width() * rect.height()) as usize * texel;
            if !fits {
                continue; // the texture was resized since: Bevy uploaded it whole
            }
            queue.write_texture(
                TexelCopyTextureInfo {
                    texture: &gpu.texture,
                    mip_level: 0,
                    origin: Origin3d { x: rect.min.x, y: rect.min.y, z: 0 },
                    aspect: TextureAspect::All,
                },
                &bytes,
                TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(rect.width() * texel as u32),
                    rows_per_image: Some(rect.height()),
                },
                Extent3d { width: rect.width(), height: rect.height(), depth_or_array_layers: 1 },
            );
        }
        false
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rectangle_is_copied_row_by_row() {
        // A 4×3 image of 1-byte texels numbered in row-major order.
        let data: Vec<u8> = (0..12).collect();
        let got = copy_rect(&data, 4, 1, URect::new(1, 1, 3, 3));
        assert_eq!(got, vec![5, 6, 9, 10]);
        let got = copy_rect(&data, 2, 2, URect::new(1, 0, 2, 2));
        assert_eq!(got, vec![2, 3, 6, 7]);
    }
}
