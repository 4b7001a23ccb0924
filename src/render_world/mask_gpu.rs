//! The mask's changed rectangles evaluated on the GPU ([`crate::MaskCompute`]):
//! each frame the rectangles a windshield's blades swept, with the layout of
//! its residue, are taken during extraction, and after Bevy has prepared
//! its images one dispatch per mask writes them into the mask's texture
//! from the wiper state ([`crate::gpu::GpuResidueMask`]). No texel is
//! evaluated on the CPU or crosses the bus.
//!
//! A mask whose texture does not exist yet waits, its rectangles merged
//! (the evaluation depends on the state alone, so the newest layout serves
//! for every rectangle that waited). Where the pass fails (a device error
//! in its scope, a texture without storage use), it warns once and sets
//! [`GpuMaskFailed`]: the main world then makes the masks on the CPU again,
//! the whole texture once.

use crate::gpu::{GpuKernels, GpuResidueMask, GpuWork};
use crate::main_world::residue::{GpuMaskFailed, GpuMaskState, MaskChanges, WindshieldMask, WindshieldResidue};
use crate::stats::PluginWork;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::render::renderer::{RenderDevice, RenderQueue};
use bevy::render::texture::GpuImage;
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderSystems};

/// Adds the mask pass (only in apps that render).
pub(crate) struct MaskGpuPlugin;

impl Plugin for MaskGpuPlugin {
    fn build(&self, app: &mut App) {
        let failed = GpuMaskFailed::default();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app
            .insert_resource(failed.clone())
            .init_resource::<PendingMaskEvaluations>()
            .add_systems(ExtractSchedule, extract_mask_evaluations)
            .add_systems(Render, evaluate_masks.in_set(RenderSystems::PrepareResources));
        app.insert_resource(failed);
    }
}

/// A mask's rectangles waiting for the pass, and what to evaluate them from.
struct Waiting {
    state: GpuMaskState,
    rects: Vec<URect>,
}

#[derive(Resource, Default)]
struct PendingMaskEvaluations {
    masks: HashMap<AssetId<Image>, Waiting>,
    /// The pass on the render device (made on first use).
    pass: Option<(GpuKernels, GpuResidueMask)>,
}

/// Takes each GPU-made mask's rectangles of this frame (render world,
/// during extraction).
fn extract_mask_evaluations(
    masks: Extract<Query<(&WindshieldMask, &MaskChanges, &WindshieldResidue)>>,
    images: Extract<Res<Assets<Image>>>,
    mut pending: ResMut<PendingMaskEvaluations>,
    work: Option<Res<PluginWork>>,
) {
    let _span = work.as_ref().map(|w| w.span());
    pending.masks.retain(|id, _| images.contains(*id));
    for (mask, changes, residue) in &masks {
        let Some(state) = residue.gpu_mask.as_ref().filter(|_| changes.on_gpu && !changes.rects.is_empty()) else {
            continue;
        };
        let waiting =
            pending.masks.entry(mask.image.id()).or_insert_with(|| Waiting { state: state.clone(), rects: Vec::new() });
        waiting.state = state.clone();
        waiting.rects.extend_from_slice(&changes.rects);
    }
}

/// Evaluates the waiting rectangles into the masks' textures (render world,
/// after Bevy prepared its images), one dispatch and one submission a mask.
fn evaluate_masks(
    mut pending: ResMut<PendingMaskEvaluations>,
    gpu_images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    failed: Res<GpuMaskFailed>,
    work: Option<Res<PluginWork>>,
) {
    let _span = work.as_ref().map(|w| w.span());
    if pending.masks.is_empty() || failed.get() {
        pending.masks.clear();
        return;
    }
    let pending = &mut *pending;
    let (kernels, pass) = pending.pass.get_or_insert_with(|| {
        let kernels = GpuKernels::new(device.wgpu_device());
        let pass = GpuResidueMask::new(&kernels);
        (kernels, pass)
    });
    let mut total = GpuWork::default();
    let mut error = None;
    pending.masks.retain(|id, waiting| {
        let Some(gpu) = gpu_images.get(*id) else { return true };
        let d = &gpu.texture_descriptor;
        let layout = &waiting.state.layout;
        if d.format != TextureFormat::R32Float || !d.usage.contains(TextureUsages::STORAGE_BINDING) {
            error = Some(format!(
                "the mask texture is {:?} with {:?}: it needs R32Float with storage use",
                d.format, d.usage
            ));
            return false;
        }
        if (d.size.width as usize, d.size.height as usize) != (layout.width, layout.height) {
            return false; // resized since: the new image was made whole on the CPU
        }
        let rects: Vec<[u32; 4]> = waiting.rects.iter().map(|r| [r.min.x, r.min.y, r.max.x, r.max.y]).collect();
        let device = kernels.device();
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder =
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("windshield:residue_mask") });
        let result = pass.encode(&queue, &mut encoder, layout, waiting.state.pass, &rects, &gpu.texture);
        if result.is_ok() {
            queue.submit([encoder.finish()]);
        }
        let reported = bevy::tasks::block_on(validation.pop()).or(bevy::tasks::block_on(oom.pop()));
        match (result, reported) {
            (Ok(w), None) => total += w,
            (Err(e), _) => error = Some(e),
            (_, Some(e)) => error = Some(format!("the GPU reported an error: {e}")),
        }
        false
    });
    if let Some(e) = error {
        warn!("windshield mask: made on the CPU from now on, the GPU's mask pass failed: {e}");
        failed.set();
    }
    if let Some(work) = &work {
        work.add_gpu(total);
    }
}
