//! The render world's convolution glare ([`crate::GlareMode::Convolution`]):
//! each view's [`ConvolutionGlare`] is extracted, a [`GlareConvolver`] is
//! planned for its grid (with the device's shared pipelines: a resize
//! compiles no shader), its kernel spectrum refreshed when the PSF, gain,
//! projection or grid change, and the convolution recorded into the frame
//! in `Core3d`, before bloom and tonemapping.

use crate::gpu::{ConvolutionGrid, ConvolutionParams, GlareConvolver, GpuKernels, plan_grid};
use crate::main_world::convolution_glare::{ConvolutionGlare, ConvolutionRenders};
use crate::maths::convolution_kernel::{convolution_kernel, texels_per_rad};
use crate::maths::psf_texture::MAX_GLARE_HDR_VALUE;
use crate::stats::PluginWork;
use bevy::core_pipeline::schedule::{Core3d, Core3dSystems};
use bevy::core_pipeline::tonemapping::tonemapping;
use bevy::platform::collections::HashSet;
use bevy::post_process::bloom::bloom;
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::diagnostic::RecordDiagnostics;
use bevy::render::extract_component::ExtractComponentPlugin;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::sync_component::SyncComponent;
use bevy::render::view::{ExtractedView, ViewTarget};
use bevy::render::{Render, RenderApp, RenderSystems};
use std::sync::Arc;

impl SyncComponent for ConvolutionGlare {
    type Target = (Self, ConvolutionView);
}

/// The render world's convolution of one view.
#[derive(Component)]
pub struct ConvolutionView {
    convolver: GlareConvolver,
    /// What the kernel spectrum on the GPU was made from.
    kernel_key: Option<KernelKey>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct KernelKey {
    psf: usize,
    gain: f32,
    texels_per_rad: [f32; 2],
    grid: ConvolutionGrid,
}

/// Adds the convolution mode: extraction, preparation and the `Core3d` pass
/// (only in apps that render: add the windshield plugin after Bevy's).
pub(crate) struct ConvolutionPlugin;

/// The render device's kernels, made on the first view that needs them.
#[derive(Resource)]
struct ConvolutionKernels(GpuKernels);

impl Plugin for ConvolutionPlugin {
    fn build(&self, app: &mut App) {
        if app.get_sub_app(RenderApp).is_none() {
            return; // e.g. MinimalPlugins: the main-world systems still run
        }
        app.add_plugins(ExtractComponentPlugin::<ConvolutionGlare>::default()).insert_resource(ConvolutionRenders);
        let work = app.world().get_resource::<PluginWork>().cloned().unwrap_or_default();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app.insert_resource(work);
        render_app.add_systems(Render, prepare_convolution.in_set(RenderSystems::PrepareResources)).add_systems(
            Core3d,
            convolution_glare.before(bloom).before(tonemapping).in_set(Core3dSystems::PostProcess),
        );
    }
}

/// Plans each view's convolver and refreshes its kernel spectrum and
/// parameters (render world). Failures are logged once and the view gets
/// no convolution glare; nothing panics.
fn prepare_convolution(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut views: Query<(Entity, &ExtractedView, &ExtractedCamera, &ConvolutionGlare, Option<&mut ConvolutionView>)>,
    kernels: Option<Res<ConvolutionKernels>>,
    mut warned: Local<HashSet<String>>,
    work: Res<PluginWork>,
) {
    let _span = work.span();
    let wgpu_device = device.wgpu_device();
    let queue: &wgpu::Queue = &queue;
    let kernels = match kernels {
        // A recreated device (after a loss) gets its own pipelines.
        Some(k) if !device.is_changed() => k.0.clone(),
        _ => {
            let k = GpuKernels::new(wgpu_device);
            commands.insert_resource(ConvolutionKernels(k.clone()));
            k
        }
    };
    for (entity, view, camera, glare, mut existing) in &mut views {
        let size = view.viewport.zw();
        let Some(texels_per_rad) =
            texels_per_rad(view.clip_from_view, size).filter(|_| camera.hdr && size.min_element() > 0)
        else {
            continue;
        };
        let psf = &glare.psf;
        let radius = (psf.n / 2) as f32 * psf.angular_pitch_rad as f32 * texels_per_rad[0].max(texels_per_rad[1]);
        let grid = plan_grid(size.to_array(), radius, glare.max_n as usize);
        let mut created = None;
        let convolution = match existing.as_deref_mut() {
            Some(v) if v.convolver.grid() == grid && v.convolver.target_format() == view.target_format => v,
            _ => match GlareConvolver::new(&kernels, grid, view.target_format) {
                Ok(convolver) => created.insert(ConvolutionView { convolver, kernel_key: None }),
                Err(e) => {
                    if warned.insert(e.clone()) {
                        warn!("windshield convolution glare off for this view: {e}");
                    }
                    continue;
                }
            },
        };
        let key = KernelKey { psf: Arc::as_ptr(psf) as usize, gain: glare.gain, texels_per_rad, grid };
        if convolution.kernel_key != Some(key) {
            let s = grid.downsample as f32;
            let kernel = convolution_kernel(psf, glare.gain, texels_per_rad.map(|t| t / s), grid.n);
            let mut encoder = wgpu_device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("windshield:convolution:kernel"),
            });
            match convolution.convolver.set_kernel(queue, &mut encoder, &kernel) {
                Ok(()) => {
                    queue.submit([encoder.finish()]);
                    convolution.kernel_key = Some(key);
                    work.add_gpu(convolution.convolver.kernel_work());
                }
                Err(e) => {
                    if warned.insert(e.clone()) {
                        warn!("windshield convolution kernel refused: {e}");
                    }
                    convolution.kernel_key = None;
                }
            }
        }
        convolution.convolver.set_params(
            queue,
            &ConvolutionParams {
                origin: view.viewport.xy().to_array(),
                view: size.to_array(),
                threshold: glare.threshold_hdr,
                max_value: MAX_GLARE_HDR_VALUE,
            },
        );
        if let Some(c) = created {
            commands.entity(entity).insert(c);
        }
    }
}

/// The per-view pass: records the convolution into the frame, in a debug
/// group and a diagnostics time span (`windshield/convolution_glare`).
fn convolution_glare(
    view: ViewQuery<(&ExtractedCamera, &ViewTarget, &ConvolutionView)>,
    mut ctx: RenderContext,
    work: Res<PluginWork>,
) {
    let _span = work.span();
    let (camera, target, convolution) = view.into_inner();
    if !camera.hdr || convolution.kernel_key.is_none() {
        return;
    }
    work.add_gpu(convolution.convolver.frame_work());
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "windshield/convolution_glare");
    let encoder = ctx.command_encoder();
    encoder.push_debug_group("windshield:convolution_glare");
    let hdr = target.main_texture_view();
    convolution.convolver.encode(encoder, hdr, hdr);
    encoder.pop_debug_group();
    span.end(ctx.command_encoder());
}
