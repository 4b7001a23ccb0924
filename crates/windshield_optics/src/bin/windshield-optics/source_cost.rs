//! One source's glare as the plugin pays for it on the CPU, for `bench
//! --what pipeline` and the accuracy sweep's whole-cost column: the
//! multi-scale far field at the source's glass point (its patch and streak
//! rows sampled, transformed and merged), seen along the source's oblique
//! ray, peak-normalised and baked into an Rgba16Float texture with its mip
//! chain. Monochrome: a spectral preset adds one bilinear rescale of the grid
//! per wavelength on top (the plugin's `multiscale_job`), not counted here.

use windshield_optics::OpticsError;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::storage::rgba16f_mip_chain;
use windshield_optics::wiper::WiperSystem;

/// What one source's work produced: the texture's bytes and the 2-D FFTs
/// it took.
pub struct DrawnSource {
    pub texture: Vec<u8>,
    pub ffts: usize,
}

/// The whole per-source pipeline (see the module docs).
pub fn drawn_source(
    glass: &WiperSystem,
    center_m: [f64; 2],
    ms: &MultiScale,
    view: ObliqueView,
) -> Result<DrawnSource, OpticsError> {
    let grid = multiscale_psf(glass, center_m, ms)?;
    let (density, _) = foreshorten_glare(&grid.psf_sr, grid.n, grid.angular_pitch_rad, view)?;
    // Peak-normalised as the plugin's texture is (the core sample is 0 here).
    let peak = density.iter().fold(0.0f64, |m, v| m.max(*v));
    let inv = if peak > 0.0 { 1.0 / peak } else { 0.0 };
    let rgb: Vec<[f32; 3]> = density.iter().map(|v| [(v * inv) as f32; 3]).collect();
    Ok(DrawnSource { texture: rgba16f_mip_chain(&rgb, grid.n), ffts: grid.ffts })
}
