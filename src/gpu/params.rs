//! The uniform structs of the kernels, field for field as `common.wgsl`
//! declares them (`#[repr(C)]`, 16-byte multiples, uploaded with
//! `bytemuck::bytes_of`). `tests/shaders.rs` checks every size and offset
//! against naga's layout of the WGSL.

use bytemuck::{Pod, Zeroable};

/// `FftParams`: one line transform of `fft.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct FftParams {
    /// Samples per line.
    pub n: u32,
    /// log2 of `n`.
    pub log2_n: u32,
    /// Samples between the first samples of neighbouring lines.
    pub line_stride: u32,
    /// Samples between neighbouring samples of one line.
    pub elem_stride: u32,
    /// 1 for the inverse transform's twiddles (conjugated).
    pub inverse: u32,
    /// Samples between the transforms of a batch (N²).
    pub batch_stride: u32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
    /// Padding to 16 bytes.
    pub _pad1: u32,
}

/// `StageParams`: one radix-2 stage of `fft_global.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct StageParams {
    /// Samples per line.
    pub n: u32,
    /// Half the butterfly span of this stage, 2^stage.
    pub p: u32,
    /// Samples between the first samples of neighbouring lines.
    pub line_stride: u32,
    /// Samples between neighbouring samples of one line.
    pub elem_stride: u32,
    /// Samples between the transforms of a batch (N²).
    pub batch_stride: u32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
    /// Padding to 16 bytes.
    pub _pad1: u32,
    /// Padding to 16 bytes.
    pub _pad2: u32,
}

/// `PsfParams`: the chirp, intensity and spectral passes of `psf.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PsfParams {
    /// Samples per side.
    pub n: u32,
    /// (Δx²/(λd))², computed in f64 and rounded once.
    pub scale: f32,
    /// Wavelengths of the spectral accumulation (0 outside it).
    pub wavelengths: u32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
}

/// `SpectralWeight`: one wavelength of the spectral accumulation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SpectralWeight {
    /// Index ratio λ_min/λ of the common grid.
    pub ratio: f32,
    /// Gain (λc/λ)² of the rescaled far field.
    pub gain: f32,
    /// Padding to the vec4's alignment.
    pub _pad0: f32,
    /// Padding to the vec4's alignment.
    pub _pad1: f32,
    /// CIE XYZ weight of the wavelength (w unused).
    pub xyz: [f32; 4],
}

/// `ConvParams`: every pass of `convolution.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ConvParams {
    /// FFT side.
    pub n: u32,
    /// Texels per grid cell along each axis.
    pub downsample: u32,
    /// Grid cells the view covers across.
    pub width: u32,
    /// Grid cells the view covers down.
    pub height: u32,
    /// Viewport origin in target texels, x.
    pub origin_x: u32,
    /// Viewport origin in target texels, y.
    pub origin_y: u32,
    /// Viewport width, texels.
    pub view_w: u32,
    /// Viewport height, texels.
    pub view_h: u32,
    /// Luminance (HDR units) below which a cell makes no glare.
    pub threshold: f32,
    /// Most glare added to one texel.
    pub max_value: f32,
    /// 1 / N².
    pub inv_n2: f32,
    /// Padding to 16 bytes.
    pub _pad0: f32,
}
