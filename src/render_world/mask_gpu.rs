//! The mask's changed rectangles evaluated on the GPU ([`crate::MaskCompute`]):
//! each frame the rectangles a windshield's blades swept, with the layout of
//! its residue, are taken during extraction, and after Bevy has prepared
//! its images each mask's dispatch is readied ([`crate::gpu::GpuResidueMask`]:
//! its uniform and, when a stroke starts or ends, its tables written) and
//! recorded into the frame's own encoder in the `RenderGraph` schedule,
//! before the cameras render. No texel is evaluated on the CPU or crosses
//! the bus, and the mask costs no submission of its own.
//!
//! A mask whose texture does not exist yet waits, its rectangles merged
//! (the evaluation depends on the state alone, so the newest layout serves
//! for every rectangle that waited). Where the pass cannot run (a texture
//! without storage use or of another format, more wipers than it holds),
//! it warns once and sets
//! [`GpuMaskFailed`]: the main world then makes the masks on the CPU again,
//! the whole texture once.

use crate::gpu::{GpuKernels, GpuResidueMask, GpuWork};
use crate::main_world::residue::{GpuMaskFailed, GpuMaskState, MaskChanges, WindshieldMask, WindshieldResidue};
use crate::stats::PluginWork;
use bevy::core_pipeline::schedule::camera_driver;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::render::renderer::{RenderContext, RenderDevice, RenderGraph, RenderQueue};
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
            .add_systems(Render, prepare_mask_evaluations.in_set(RenderSystems::PrepareResources))
            .add_systems(RenderGraph, record_mask_evaluations.before(camera_driver));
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
    /// The render device's kernels (made on first use).
    kernels: Option<GpuKernels>,
    /// Each mask's pass (its own uniform and tables: several windshields'
    /// masks are written in one submission), freed with its image.
    passes: HashMap<AssetId<Image>, GpuResidueMask>,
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
    pending.passes.retain(|id, _| images.contains(*id));
    for (mask, changes, residue) in &masks {
        let Some(state) = residue.gpu_mask().filter(|_| changes.on_gpu && !changes.rects.is_empty()) else {
            continue;
        };
        let waiting =
            pending.masks.entry(mask.image.id()).or_insert_with(|| Waiting { state: state.clone(), rects: Vec::new() });
        waiting.state = state.clone();
        waiting.rects.extend_from_slice(&changes.rects);
    }
}

/// Readies each waiting mask's dispatch (render world, after Bevy prepared
/// its images): the queue writes and the bind group, after checking what
/// could fail. The dispatches are recorded into the frame's own encoder
/// by [`record_mask_evaluations`].
fn prepare_mask_evaluations(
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
    let kernels = pending.kernels.get_or_insert_with(|| GpuKernels::new(device.wgpu_device()));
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
        let pass = pending.passes.entry(*id).or_insert_with(|| GpuResidueMask::new(kernels));
        // No error scope here: wgpu's scopes are a stack per thread, this
        // system runs on the task pool's threads with every other system,
        // and a pop here once panicked in CI as out of order (the cause
        // not found). What could fail validation is checked first instead:
        // the texture's format, use and size above, the rectangles and the
        // wipers in `prepare`; its buffers are small.
        match pass.prepare(&queue, layout, waiting.state.pass, &rects, &gpu.texture) {
            Ok(w) => total += w,
            Err(e) => error = Some(e),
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

/// Records the readied dispatches into the frame's command encoder, before
/// the cameras render (camera-independent work, submitted with the frame).
fn record_mask_evaluations(
    mut ctx: RenderContext,
    mut pending: ResMut<PendingMaskEvaluations>,
    failed: Res<GpuMaskFailed>,
    work: Option<Res<PluginWork>>,
) {
    let _span = work.as_ref().map(|w| w.span());
    if failed.get() {
        return;
    }
    for pass in pending.passes.values_mut() {
        pass.record(ctx.command_encoder());
    }
}
