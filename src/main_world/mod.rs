//! Main-world components and systems, one concern a module, in the order
//! they run each frame (`PostUpdate`, after transform propagation):
//!
//! - `setup`: validates changed settings, makes and frees the per-camera
//!   components below.
//! - [`glass`]: [`glass::WindshieldGlass`], the glass geometry.
//! - [`residue`], [`wipers`]: the residue, its mask image, and the
//!   [`wipers::Wiper`]s that write it.
//! - [`sources`]: which lights are seen through the glass, and where, and
//!   ([`occlusion`]) how much of each the scene's opaque meshes leave in view.
//! - [`psf`]: the PSF cache and its jobs on the async compute pool (CPU or GPU).
//! - [`glare_instances`]: what [`crate::GlareMode::PerSource`] draws, per
//!   camera, for the render world's glare pass.
//! - [`convolution_glare`]: the kernel handed to the render world in
//!   [`crate::GlareMode::Convolution`].

pub mod convolution_glare;
pub mod glare_instances;
pub mod glass;
pub mod occlusion;
pub mod psf;
pub mod residue;
pub(crate) mod setup;
pub mod sources;
pub mod wipers;
