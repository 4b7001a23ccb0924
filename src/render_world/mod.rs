//! Render-world systems: what runs in Bevy's render sub-app on extracted
//! data, recording the Bevy-free kernels of [`crate::gpu`] into the frame.
//!
//! - [`convolution`]: the convolution glare's prepare step and its `Core3d`
//!   pass, before bloom and tonemapping.
//! - [`glare_pass`]: the PSF atlas, each view's instances and the `Core3d`
//!   pass that draws per-source glare from it, before bloom and tonemapping.
//! - [`mask_upload`]: the mask's changed rectangles, copied to its texture.
//! - [`mask_gpu`]: or evaluated there from the wiper state, where the GPU
//!   makes the mask.

pub(crate) mod convolution;
pub mod glare_pass;
pub(crate) mod mask_gpu;
pub(crate) mod mask_upload;
