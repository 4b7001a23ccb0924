//! Pure CPU maths the plugin adds to the optics crate: no ECS, no GPU.
//! Every function here is a plain function of its arguments, unit-tested
//! beside its code.
//!
//! - [`glass`]: the windshield's geometry from the settings; where a line of
//!   sight crosses the glass, at what incidence and transmittance.
//! - [`glare_psf`]: [`GlarePsf`], a source's PSF as the plugin draws it.
//! - [`psf_texture`]: the drawn glare of a PSF (core removed, window
//!   tapered) and its Rgba16Float texture with mips.
//! - [`convolution_kernel`]: a PSF splatted onto the convolution's grid.

pub mod convolution_kernel;
pub mod glare_psf;
pub mod glass;
pub mod psf_texture;

pub use glare_psf::GlarePsf;
