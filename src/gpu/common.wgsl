// Shared by every kernel of this folder (prepended to each shader by
// kernels.rs): complex numbers as vec2<f32> (x real, y imaginary), and the
// uniform structs, each mirrored field for field by a #[repr(C)] struct in
// params.rs (tests/shaders.rs checks both layouts with naga).

fn cmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

fn conj(z: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(z.x, -z.y);
}

// i·z
fn mul_i(z: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(-z.y, z.x);
}

// One line transform of fft.wgsl. Rows: line_stride = N, elem_stride = 1;
// columns: line_stride = 1, elem_stride = N.
struct FftParams {
    n: u32,
    log2_n: u32,
    line_stride: u32,
    elem_stride: u32,
    inverse: u32,
    // Samples between the transforms of a batch (N²); workgroup y picks one.
    batch_stride: u32,
    _pad0: u32,
    _pad1: u32,
}

// One global-memory stage of fft_global.wgsl (p = 2^stage).
struct StageParams {
    n: u32,
    p: u32,
    line_stride: u32,
    elem_stride: u32,
    // Samples between the transforms of a batch (N²); z picks one.
    batch_stride: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// The PSF passes of psf.wgsl.
struct PsfParams {
    n: u32,
    // (Δx²/(λd))², the Fresnel scale of |·|².
    scale: f32,
    // Wavelengths of the spectral accumulation (0 outside it).
    wavelengths: u32,
    _pad0: u32,
}

// One wavelength of the spectral accumulation: the index ratio λ_min/λ,
// the gain (λc/λ)² and the XYZ weight.
struct SpectralWeight {
    ratio: f32,
    gain: f32,
    _pad0: f32,
    _pad1: f32,
    xyz: vec4<f32>,
}

// Every pass of convolution.wgsl.
struct ConvParams {
    // FFT side.
    n: u32,
    // Texels per grid cell along each axis.
    downsample: u32,
    // Grid cells the view covers (ceil(view / downsample)).
    width: u32,
    height: u32,
    // The view's viewport in target texels.
    origin_x: u32,
    origin_y: u32,
    view_w: u32,
    view_h: u32,
    // Luminance (HDR units) below which a cell makes no glare.
    threshold: f32,
    // The glare added to a texel is clamped to this (the f16 target's headroom).
    max_value: f32,
    // 1 / N².
    inv_n2: f32,
    _pad0: f32,
}

