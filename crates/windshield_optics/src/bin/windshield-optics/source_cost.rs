//! One source's glare as the plugin pays for it on the CPU, for `bench
//! --what pipeline` and the accuracy sweep's whole-cost column: the
//! multi-scale far field at the source's glass point (its patch and streak
//! rows sampled, transformed and merged), seen along the source's oblique
//! ray, peak-normalised and baked into an Rgba16Float texture with its mip
//! chain. In colour (the balanced preset's 8 wavelengths), as the plugin's
//! colour PSF: the far field at the band's shortest wavelength, rescaled per
//! wavelength into X, Y and Z, each seen along the ray, and Rec.709 texels.

use windshield_optics::OpticsError;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::spectral::cie::xyz_to_linear_rec709;
use windshield_optics::spectral::rescale::rescaled_xyz;
use windshield_optics::spectral::{Band, SourceSpectrum, xyz_weights};
use windshield_optics::storage::rgba16f_mip_chain;
use windshield_optics::wiper::WiperSystem;

/// What one source's work produced: the texture's bytes and the 2-D FFTs
/// it took.
pub struct DrawnSource {
    pub texture: Vec<u8>,
    pub ffts: usize,
}

/// The whole per-source pipeline (see the module docs); `colour` the band
/// and the source's spectrum of a colour PSF, None for monochrome.
pub fn drawn_source(
    glass: &WiperSystem,
    center_m: [f64; 2],
    ms: &MultiScale,
    view: ObliqueView,
    colour: Option<(&Band, &SourceSpectrum)>,
) -> Result<DrawnSource, OpticsError> {
    let ms = match colour {
        Some((band, _)) => MultiScale { wavelength_m: band.start_m(), ..*ms },
        None => *ms,
    };
    let grid = multiscale_psf(glass, center_m, &ms)?;
    let rgb: Vec<[f64; 3]> = match colour {
        None => {
            let (density, _) = foreshorten_glare(&grid.psf_sr, grid.n, grid.angular_pitch_rad, view)?;
            density.into_iter().map(|v| [v; 3]).collect()
        }
        Some((band, source)) => {
            let (xyz, _) = rescaled_xyz(&grid.psf_sr, grid.n, ms.wavelength_m, &xyz_weights(band, source));
            let mut seen = Vec::with_capacity(3);
            for channel in &xyz {
                seen.push(foreshorten_glare(channel, grid.n, grid.angular_pitch_rad, view)?.0);
            }
            (0..grid.n * grid.n).map(|k| xyz_to_linear_rec709([seen[0][k], seen[1][k], seen[2][k]])).collect()
        }
    };
    Ok(DrawnSource { texture: peak_normalised_texture(grid.n, |k| rgb[k]), ffts: grid.ffts })
}

/// The Rgba16Float texture with its mip chain of the `n`² colours `rgb(k)`
/// divided by their brightest channel, as the plugin bakes a PSF (the core
/// sample is 0 here). The colours are read where they lie, not copied: a
/// grey 1024² copy in f64 would be 24 MiB allocated and written per source.
fn peak_normalised_texture(n: usize, rgb: impl Fn(usize) -> [f64; 3]) -> Vec<u8> {
    let peak = (0..n * n).flat_map(&rgb).fold(0.0f64, f64::max);
    let inv = if peak > 0.0 { 1.0 / peak } else { 0.0 };
    let rgb: Vec<[f32; 3]> = (0..n * n).map(|k| rgb(k).map(|v| (v * inv) as f32)).collect();
    rgba16f_mip_chain(&rgb, n)
}

/// One single-window source's Rgba16Float texture with its mip chain, as
/// the plugin bakes a luminance PSF: `intensity` (`n`² samples) divided by
/// its peak, grey.
pub fn grey_texture(intensity: &[f64], n: usize) -> Vec<u8> {
    peak_normalised_texture(n, |k| [intensity[k]; 3])
}
