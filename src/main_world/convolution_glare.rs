//! [`crate::GlareMode::Convolution`]: the whole
//! HDR frame convolved with one glare kernel, on the GPU, in the `Core3d`
//! schedule before bloom and tonemapping.
//!
//! Main world: the PSF of the glass on the view axis (computed like any
//! source's, [`super::sources`]) becomes a [`ConvolutionGlare`] on the
//! camera, extracted to the render world. Render world: per view a
//! [`crate::gpu::GlareConvolver`] on the finest grid that fits `convolution_max_n`
//! ([`crate::gpu::plan_grid`]), its kernel spectrum recomputed only when the PSF, the
//! gain, the projection or the grid change; then each frame bright pass →
//! FFT → × kernel spectrum → FFT → additive composite.
//!
//! Order: after the main passes (the frame is complete), before bloom (the
//! windshield scatters light before it reaches the lens or eye whose
//! scatter bloom stands for; bloom then spreads the glare too, as it does
//! the per-source glare pass's) and before
//! tonemapping (glare is light, added in linear HDR). Auto-exposure and the
//! effect stack order themselves only against tonemapping, so they may run
//! either side of it.
//!
//! Radiometry as [`super::per_source_glare`]'s: a pixel of luminance L over solid angle
//! Ω gives the pupil E = L·Ω; sample i of the unit-sum PSF sends E·g·pᵢ
//! into the cell it falls in, g = T·τ (the glass's transmittance times the
//! patch's transmitted fraction), so the kernel is g·Σ pᵢ per cell. Each
//! colour channel's kernel is normalised to its own sum over the PSF: the
//! PSF (equal-energy spectrum) gives the spread per channel, the frame the
//! colour. Shift-invariant: off-axis sources get the view centre's patch
//! and incidence (the per-source mode keeps them apart).

use super::sources::VisibleGlare;
use crate::maths::GlarePsf;
use crate::settings::{GlareMode, Windshield};
use bevy::camera::Exposure;
use bevy::ecs::query::QueryItem;
use bevy::prelude::*;
use bevy::render::extract_component::ExtractComponent;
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

impl ExtractComponent for ConvolutionGlare {
    type QueryData = &'static Self;
    type QueryFilter = ();
    type Out = Self;

    fn extract_component(glare: QueryItem<'_, '_, Self::QueryData>) -> Option<Self> {
        Some(glare.clone())
    }
}

/// Present when the app renders (the plugin was added after the render
/// plugin): without it no [`ConvolutionGlare`] is made, since there is no
/// render world to take it.
#[derive(Resource)]
pub(crate) struct ConvolutionRenders;

/// Keeps each windshield camera's [`ConvolutionGlare`] in step with its
/// settings and its kernel PSF (main world, after the PSFs are collected).
#[allow(clippy::type_complexity)]
pub(crate) fn sync_convolution_glare(
    mut commands: Commands,
    cameras: Query<(Entity, &Windshield, &VisibleGlare, Option<&ConvolutionGlare>, Option<&Exposure>)>,
    renders: Option<Res<ConvolutionRenders>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    if renders.is_none() {
        return;
    }
    for (camera, settings, visible, current, exposure) in &cameras {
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
                commands.entity(camera).try_insert(w);
            }
            (None, Some(_)) => {
                commands.entity(camera).try_remove::<ConvolutionGlare>();
            }
            (None, None) => {}
        }
    }
}
