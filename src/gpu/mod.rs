//! Bevy-free GPU kernels: plain `wgpu` and WGSL, usable on any device
//! (Bevy's render device, a test's, a benchmark's). Nothing here imports
//! the plugin; the plugin's PSF jobs and its render-world pass use these.
//!
//! - [`kernels`]: the shader sources (`common.wgsl` + one file per pass)
//!   and their pipelines, compiled once per device ([`GpuKernels`]).
//! - [`fft`]: the planned 2-D FFT ([`GpuFft2`]), batched.
//! - [`fft_mixed`]: line FFTs of lengths 2^a·3^b·5^c ([`GpuLineFft`]).
//! - [`psf`]: the single-FFT Fresnel / far-field PSF and the spectral far
//!   field ([`GpuPsf`]).
//! - [`multiscale`]: the multi-scale far-field PSF from the wiper state
//!   to the glare along the ray ([`GpuMultiScale`]).
//! - [`pending_edge`]: a PSF's edge and peak read back without a wait ([`PendingEdge`]).
//! - [`residue`]: a micro patch's transmittance from the wiper state
//!   ([`GpuResidue`]), the same residue as the optics crate's CPU patch; a
//!   frame's patches ([`PatchJob`]) and masks ([`PupilJob`]) by the same
//!   passes, their uniforms made by `residue_params`.
//! - [`residue_mask`]: the windshield-wide mask texture from the wiper
//!   state, the changed rectangles only ([`GpuResidueMask`]), so that a
//!   wiping frame sends the GPU no texel.
//! - [`glare_atlas`]: the drawn glare PSFs in texture arrays on the GPU,
//!   one recycled slot per PSF ([`GlareAtlas`]).
//! - [`glare_bake`]: PSFs on the GPU baked into their atlas slots there
//!   (core, taper, peak, f16, mips, scale) ([`GlareBaker`]).
//! - [`glare_pass`]: one view's per-source glare drawn from the atlas by
//!   one instanced draw ([`GlareViewPass`]).
//! - [`convolution`]: the HDR frame convolved with a glare kernel ([`GlareConvolver`]).
//! - [`params`]: the uniform structs, as the WGSL declares them.
//! - [`param_stage`]: many passes' uniforms in one encoder and one upload
//!   ([`ParamStage`]).
//! - [`timestamps`]: named timestamp pairs and the pass times read from them.
//! - [`work`]: readbacks, uploaded bytes and dispatches of a piece of work.

mod bind_cache;
pub mod convolution;
pub mod fft;
pub mod fft_mixed;
pub mod glare_atlas;
pub mod glare_bake;
pub mod glare_pass;
pub mod kernels;
pub mod multiscale;
mod multiscale_item;
mod multiscale_params;
mod multiscale_plan;
mod multiscale_sub;
pub mod param_stage;
pub mod params;
pub mod pending_edge;
pub mod psf;
mod readback;
pub mod residue;
pub mod residue_mask;
mod residue_params;
pub mod timestamps;
pub mod work;

pub use convolution::{ConvolutionGrid, ConvolutionParams, ConvolutionTimes, GlareConvolver, plan_grid};
pub use fft::{GpuFft2, MAX_N, MAX_WORKGROUP_N, twiddles};
pub use fft_mixed::{GpuLineFft, LineLayout};
pub use glare_atlas::{AtlasSlot, GlareAtlas};
pub use glare_bake::{BakeJob, GlareBaker};
pub use glare_pass::GlareViewPass;
pub use kernels::GpuKernels;
pub use multiscale::{GpuGlare, GpuMultiScale, MAX_ROW_GROUPS, MsChunk, MsItem, MsRecorded, Seen};
pub use param_stage::ParamStage;
pub use pending_edge::PendingEdge;
pub use psf::GpuPsf;
pub use residue::{GpuResidue, PatchJob, PupilJob};
pub use residue_mask::{GpuResidueMask, MAX_MASK_RECTS};
pub use timestamps::{MaskTimes, PassTimes};
pub use work::GpuWork;
