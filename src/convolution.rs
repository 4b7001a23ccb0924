//! [`GlareMode::Convolution`](crate::GlareMode::Convolution): the whole
//! HDR frame convolved with one glare kernel, on the GPU, in the `Core3d`
//! schedule before bloom and tonemapping.
//!
//! Main world: the PSF of the glass on the view axis (computed like any
//! source's, [`crate::sources`]) becomes a [`ConvolutionGlare`] on the
//! camera, extracted to the render world. Render world: per view a
//! [`GlareConvolver`] on the finest grid that fits `convolution_max_n`
//! ([`plan_grid`]), its kernel spectrum recomputed only when the PSF, the
//! gain, the projection or the grid change; then each frame bright pass →
//! FFT → × kernel spectrum → FFT → additive composite.
//!
//! Order: after the main passes (the frame is complete), before bloom (the
//! windshield scatters light before it reaches the lens or eye whose
//! scatter bloom stands for; bloom then spreads the glare too, as it does
//! the per-source quads drawn in the transparent pass) and before
//! tonemapping (glare is light, added in linear HDR). Auto-exposure and the
//! effect stack order themselves only against tonemapping, so they may run
//! either side of it.
//!
//! Radiometry as [`crate::draw`]'s: a pixel of luminance L over solid angle
//! Ω gives the pupil E = L·Ω; sample i of the unit-sum PSF sends E·g·pᵢ
//! into the cell it falls in, g = T·τ (the glass's transmittance times the
//! patch's transmitted fraction), so the kernel is g·Σ pᵢ per cell. Each
//! colour channel's kernel is normalised to its own sum over the PSF: the
//! PSF (equal-energy spectrum) gives the spread per channel, the frame the
//! colour. Shift-invariant: off-axis sources get the view centre's patch
//! and incidence (the per-source mode keeps them apart).

use crate::draw::{MAX_GLARE_HDR_VALUE, glare_weights};
use crate::psf::GlarePsf;
use crate::render::convolution::{ConvolutionGrid, ConvolutionParams, GlareConvolver, plan_grid};
use crate::settings::GlareMode;
use crate::sources::VisibleGlare;
use crate::state::WindshieldState;
use bevy::camera::Exposure;
use bevy::core_pipeline::schedule::{Core3d, Core3dSystems};
use bevy::core_pipeline::tonemapping::tonemapping;
use bevy::ecs::query::QueryItem;
use bevy::platform::collections::HashSet;
use bevy::post_process::bloom::bloom;
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::diagnostic::RecordDiagnostics;
use bevy::render::extract_component::{ExtractComponent, ExtractComponentPlugin};
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::sync_component::SyncComponent;
use bevy::render::view::{ExtractedView, ViewTarget};
use bevy::render::{Render, RenderApp, RenderSystems};
use std::sync::Arc;

/// The kernel a camera's frame is convolved with: on cameras whose
/// windshield is in [`GlareMode::Convolution`] once its PSF exists
/// (managed by the plugin; extracted to the render world).
#[derive(Component, Clone, Debug)]
pub struct ConvolutionGlare {
    /// The PSF of the glass on the view axis.
    pub psf: Arc<GlarePsf>,
    /// Glass transmittance × the patch's transmitted fraction.
    pub gain: f32,
    /// Luminance in HDR target units (nits × exposure) below which a pixel
    /// makes no glare.
    pub threshold_hdr: f32,
    /// Largest FFT side.
    pub max_n: u32,
}

impl PartialEq for ConvolutionGlare {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.psf, &o.psf)
            && self.gain == o.gain
            && self.threshold_hdr == o.threshold_hdr
            && self.max_n == o.max_n
    }
}

impl SyncComponent for ConvolutionGlare {
    type Target = (Self, ConvolutionView);
}

impl ExtractComponent for ConvolutionGlare {
    type QueryData = &'static Self;
    type QueryFilter = ();
    type Out = Self;

    fn extract_component(glare: QueryItem<'_, '_, Self::QueryData>) -> Option<Self> {
        Some(glare.clone())
    }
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

/// Present when the app renders (the plugin was added after the render
/// plugin): without it no [`ConvolutionGlare`] is made, since there is no
/// render world to take it.
#[derive(Resource)]
pub(crate) struct ConvolutionRenders;

impl Plugin for ConvolutionPlugin {
    fn build(&self, app: &mut App) {
        if app.get_sub_app(RenderApp).is_none() {
            return; // e.g. MinimalPlugins: the main-world systems still run
        }
        app.add_plugins(ExtractComponentPlugin::<ConvolutionGlare>::default()).insert_resource(ConvolutionRenders);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app.add_systems(Render, prepare_convolution.in_set(RenderSystems::PrepareResources)).add_systems(
            Core3d,
            convolution_glare.before(bloom).before(tonemapping).in_set(Core3dSystems::PostProcess),
        );
    }
}

/// The kernel of `psf` on cells of `cells_per_rad` (x right, y down) per
/// radian of view angle, N×N in wrap-around order, as the two complex
/// fields `[R + iG, B + i0]` of [`GlareConvolver::set_kernel`]: each PSF
/// sample (core removed, tapered: [`glare_weights`]) splatted bilinearly
/// into the cells around its angle, each channel scaled to `gain` × its
/// share outside the core. Small-angle (the window spans a few degrees).
pub fn convolution_kernel(psf: &GlarePsf, gain: f32, cells_per_rad: [f32; 2], n: usize) -> [Vec<[f32; 2]>; 2] {
    let mut k = [vec![[0.0f32; 2]; n * n], vec![[0.0f32; 2]; n * n]];
    let weights = glare_weights(psf);
    // Each channel's total over the whole PSF, core included.
    let mut total = [0.0f64; 3];
    match &psf.rgb {
        Some(rgb) => rgb.iter().for_each(|v| (0..3).for_each(|c| total[c] += v[c] as f64)),
        None => total = [psf.intensity.iter().map(|v| *v as f64).sum::<f64>(); 3],
    }
    let scale = total.map(|t| if t > 0.0 && t.is_finite() { gain as f64 / t } else { 0.0 });
    let (m, c) = (psf.n, (psf.n / 2) as f64);
    let pitch = psf.angular_pitch_rad;
    let wrap = |v: i64| v.rem_euclid(n as i64) as usize;
    for (i, w) in weights.iter().enumerate() {
        if w.iter().all(|v| *v <= 0.0 || !v.is_finite()) {
            continue;
        }
        let fx = ((i % m) as f64 - c) * pitch * cells_per_rad[0] as f64;
        let fy = ((i / m) as f64 - c) * pitch * cells_per_rad[1] as f64;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        for (dx, dy, share) in
            [(0, 0, (1.0 - ax) * (1.0 - ay)), (1, 0, ax * (1.0 - ay)), (0, 1, (1.0 - ax) * ay), (1, 1, ax * ay)]
        {
            let cell = wrap(y0 as i64 + dy) * n + wrap(x0 as i64 + dx);
            let v = |ch: usize| (w[ch].max(0.0) as f64 * scale[ch] * share) as f32;
            k[0][cell][0] += v(0);
            k[0][cell][1] += v(1);
            k[1][cell][0] += v(2);
        }
    }
    k
}

/// Texels per radian of view angle at the view's centre, (x, y), for a
/// perspective projection; None for orthographic or degenerate ones.
fn texels_per_rad(clip_from_view: Mat4, size: UVec2) -> Option<[f32; 2]> {
    if clip_from_view.w_axis.w == 1.0 {
        return None; // orthographic: no angles to scatter over
    }
    let t = [clip_from_view.x_axis.x * size.x as f32 / 2.0, clip_from_view.y_axis.y * size.y as f32 / 2.0];
    t.iter().all(|v| v.is_finite() && *v > 0.0).then_some(t)
}

/// Keeps each windshield camera's [`ConvolutionGlare`] in step with its
/// settings and its kernel PSF (main world, after the PSFs are collected).
pub(crate) fn sync_convolution_glare(
    mut commands: Commands,
    cameras: Query<(Entity, &WindshieldState, &VisibleGlare, Option<&ConvolutionGlare>, Option<&Exposure>)>,
    renders: Option<Res<ConvolutionRenders>>,
) {
    if renders.is_none() {
        return;
    }
    for (camera, state, visible, current, exposure) in &cameras {
        let settings = state.settings();
        let wanted = (settings.glare && settings.glare_mode == GlareMode::Convolution)
            .then_some(visible.kernel.as_ref())
            .flatten()
            .and_then(|k| k.psf.clone().map(|psf| (psf, k.transmittance)))
            .map(|(psf, transmittance)| ConvolutionGlare {
                gain: transmittance * psf.transmitted_fraction,
                psf,
                threshold_hdr: settings.convolution_threshold_nits * exposure.copied().unwrap_or_default().exposure(),
                max_n: settings.convolution_max_n,
            });
        match (wanted, current) {
            (Some(w), Some(c)) if w == *c => {}
            (Some(w), _) => {
                commands.entity(camera).insert(w);
            }
            (None, Some(_)) => {
                commands.entity(camera).remove::<ConvolutionGlare>();
            }
            (None, None) => {}
        }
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
    mut warned: Local<HashSet<String>>,
) {
    let wgpu_device = device.wgpu_device();
    let queue: &wgpu::Queue = &queue;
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
            _ => match GlareConvolver::new(wgpu_device, grid, view.target_format) {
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
fn convolution_glare(view: ViewQuery<(&ExtractedCamera, &ViewTarget, &ConvolutionView)>, mut ctx: RenderContext) {
    let (camera, target, convolution) = view.into_inner();
    if !camera.hdr || convolution.kernel_key.is_none() {
        return;
    }
    let device = ctx.render_device().wgpu_device().clone();
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "windshield/convolution_glare");
    let encoder = ctx.command_encoder();
    encoder.push_debug_group("windshield:convolution_glare");
    let hdr = target.main_texture_view();
    convolution.convolver.encode(&device, encoder, hdr, hdr);
    encoder.pop_debug_group();
    span.end(ctx.command_encoder());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn psf(n: usize, rgb: bool) -> GlarePsf {
        // A streak along x through the centre, plus a faint floor.
        let c = n / 2;
        let mut intensity: Vec<f32> =
            (0..n * n).map(|i| if i / n == c { 1.0 / (1.0 + (i % n).abs_diff(c) as f32) } else { 1e-6 }).collect();
        intensity[c * n + c] = 50.0; // the core
        let total: f32 = intensity.iter().sum();
        intensity.iter_mut().for_each(|v| *v /= total);
        let rgb = rgb.then(|| intensity.iter().map(|v| [*v * 1.2, *v, *v * 0.8]).collect());
        GlarePsf::new(n, 1e-4, intensity, rgb, 0.9)
    }

    /// The kernel's channels each sum to gain × the share of the light
    /// outside the core (the splat neither loses nor makes light), none at
    /// the origin, and a streak along x stays along x.
    #[test]
    fn kernels_keep_the_scattered_energy_and_the_streak_direction() {
        for rgb in [false, true] {
            let p = psf(128, rgb);
            let weights = glare_weights(&p);
            let n = 256;
            // 0.37 cells per sample: splats land between cells.
            let k = convolution_kernel(&p, 0.8, [3700.0, 3700.0], n);
            let sums = [
                k[0].iter().map(|z| z[0] as f64).sum::<f64>(),
                k[0].iter().map(|z| z[1] as f64).sum::<f64>(),
                k[1].iter().map(|z| z[0] as f64).sum::<f64>(),
            ];
            for (ch, sum) in sums.iter().enumerate() {
                let (outside, all) = match &p.rgb {
                    Some(rgb) => (
                        weights.iter().map(|w| w[ch] as f64).sum::<f64>(),
                        rgb.iter().map(|v| v[ch] as f64).sum::<f64>(),
                    ),
                    None => (weights.iter().map(|w| w[ch] as f64).sum(), p.intensity.iter().map(|v| *v as f64).sum()),
                };
                let want = 0.8 * outside / all;
                assert!((sum - want).abs() <= 1e-5 * want, "rgb {rgb} channel {ch}: {sum} vs {want}");
            }
            assert!(k[1].iter().all(|z| z[1] == 0.0), "B + i0");
            assert_eq!(k[0][0], [0.0, 0.0], "the core is the scene's own image");
            let (mut along, mut across) = (0.0, 0.0);
            for (i, z) in k[0].iter().enumerate() {
                let (x, y) = ((i % n) as i64, (i / n) as i64);
                let (x, y) =
                    (if x > n as i64 / 2 { x - n as i64 } else { x }, if y > n as i64 / 2 { y - n as i64 } else { y });
                along += z[1] as f64 * (x * x) as f64;
                across += z[1] as f64 * (y * y) as f64;
            }
            assert!(along > 20.0 * across, "streak along x: {along} vs {across}");
        }
    }

    #[test]
    fn opaque_and_broken_psfs_give_empty_kernels() {
        let mut p = psf(64, false);
        p.intensity.iter_mut().for_each(|v| *v = 0.0);
        let k = convolution_kernel(&p, 1.0, [1000.0; 2], 64);
        assert!(k.iter().flatten().all(|z| *z == [0.0, 0.0]));
        let mut p = psf(64, false);
        p.intensity[3] = f32::NAN;
        let k = convolution_kernel(&p, 1.0, [1000.0; 2], 64);
        assert!(k.iter().flatten().all(|z| z[0].is_finite() && z[1].is_finite()), "a NaN sample poisons nothing");
    }

    #[test]
    fn angles_come_from_perspective_projections_only() {
        let p = Mat4::perspective_infinite_reverse_rh(std::f32::consts::FRAC_PI_3, 16.0 / 9.0, 0.1);
        let t = texels_per_rad(p, UVec2::new(1280, 720)).unwrap();
        // f = 360 / tan(30°) = 623.5 texels per radian, both axes.
        assert!((t[0] - 623.5).abs() < 0.1 && (t[1] - 623.5).abs() < 0.1, "{t:?}");
        assert_eq!(texels_per_rad(Mat4::orthographic_rh(-1.0, 1.0, -1.0, 1.0, 0.0, 1.0), UVec2::new(10, 10)), None);
        assert_eq!(texels_per_rad(Mat4::ZERO, UVec2::new(10, 10)), None);
    }
}
