// Shared by every kernel of this folder (prepended to each shader by
// kernels.rs): complex numbers as vec2<f32> (x real, y imaginary), and the
// uniform structs, each mirrored field for field by a #[repr(C)] struct in
// params.rs (tests/shaders.rs checks both layouts with naga), and the small
// helpers the multi-scale passes share (signed DFT indices, the levels'
// smoothstep, the tent's sinc⁴).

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

// The coverage of sample (x, y) of an n×n grid by its inscribed disc, in
// quarters: four sub-samples at offsets ±¼ from its centre, inside where
// (4dx)² + (4dy)² ≤ 4n² (all integers, exact for n ≤ 2048): the optics
// crate's masks::disc(n, n, 2).
fn disc_quarters(x: i32, y: i32, n: u32) -> f32 {
    let c = i32(n / 2u);
    let r2 = 4 * i32(n) * i32(n);
    var inside = 0;
    for (var sy = 0; sy < 2; sy++) {
        for (var sx = 0; sx < 2; sx++) {
            let dy = 4 * (y - c) + 2 * sy - 1;
            let dx = 4 * (x - c) + 2 * sx - 1;
            inside += select(0, 1, dx * dx + dy * dy <= r2);
        }
    }
    return f32(inside) * 0.25;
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
    // Bit 0: every PSF of the batch transforms the mask in slot 0; bit 1:
    // PSF b's chirp is table b (its own wavelength); bit 2: the spectral
    // pass adds to its output.
    flags: u32,
}

// One wavelength of the spectral accumulation: the index ratio λ_min/λ,
// the gain ((λc/λ)² rescaled, or the wavelength's own (Δx²/(λd))²), the
// batch slot of its intensity and the XYZ (or linear Rec.709) weight.
struct SpectralWeight {
    ratio: f32,
    gain: f32,
    slot: u32,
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


// Where one wiper's synced data lie for a batch of residue patches
// (residue.wgsl): its blade's 1 µm cell means in blade_cells and its
// completed strokes in chatter_terms. The same for the whole batch.
struct ResidueBlade {
    blade_offset: u32,
    blade_cells: u32,
    chatter_offset: u32,
    chatter_count: u32,
}

// One wiper's part of one residue patch (residue.wgsl; the optics crate's
// PatchWiper, reduced so that every f32 holds a small number: see
// residue.rs). Cells are the blade profile's 1 µm cells.
struct ResidueWiper {
    // Bits: 1 the blade reaches the patch (else the wiper adds nothing),
    // 2 a stroke is in progress, 4 it runs outwards.
    flags: u32,
    // Integer part of the patch centre's cell coordinate (r − inner)/1 µm.
    center_cell: i32,
    // Integer part of the first table point's chatter coordinate.
    chatter_cell_lo: i32,
    // The stroke in progress's chatter seed, low and high words.
    current_seed_lo: u32,
    current_seed_hi: u32,
    // Fractional part of the centre's cell coordinate.
    center_cell_frac: f32,
    // Cells along the centre's direction per sample index, split so that
    // index × hi is exact in f32 (hi + lo is the whole).
    along_j_hi: f32,
    along_j_lo: f32,
    along_i_hi: f32,
    along_i_lo: f32,
    // Cells across the centre's direction per sample index.
    across_j: f32,
    across_i: f32,
    // The centre's radius in cells.
    center_radius_cells: f32,
    // Table coordinate of the centre, and table points per sweep fraction.
    table_offset: f32,
    table_per_fraction: f32,
    // 1 / the signed sweep angle, rad⁻¹.
    inv_sweep: f32,
    // Sweep fraction relative to the centre's at the sweep's two ends (0, 1).
    fraction_min: f32,
    fraction_max: f32,
    // Sweep fraction the stroke in progress has reached, relative to the centre's.
    reached: f32,
    // Fractional part of the first table point's chatter coordinate, and
    // chatter cells per table point.
    chatter_frac_lo: f32,
    chatter_step: f32,
    // The stroke in progress: deposit and removal.
    current_deposit: f32,
    current_removal: f32,
    _pad0: f32,
}

// A residue patch of residue.wgsl: samples, tent, film (its wipers'
// parts are entries p·wipers … of ResidueBatch.wipers).
struct ResidueParams {
    // Samples per row and rows.
    n_along: u32,
    rows: u32,
    // Wipers, the same for every patch of a batch.
    wipers: u32,
    // 1: the film's phase is applied.
    film: u32,
    // Half-width of the tent filter in cells (≥ 1), and 1 / its square.
    half_width_cells: f32,
    inv_h2: f32,
    // Film phase in turns per unit of residue: (n − 1)·thickness / λ.
    film_turns: f32,
    // The patch's first sample in the output buffer.
    out_offset: u32,
}

// A dispatch's residue patches (residue.rs's UNIFORM_BATCH of them, and
// MAX_WIPERS wipers): only the wipers a patch has are sent, so the
// patches' wiper parts are packed, not an array of four a patch.
struct ResidueBatch {
    blades: array<ResidueBlade, 4>,
    patches: array<ResidueParams, 64>,
    wipers: array<ResidueWiper, 256>,
}

// The pupil and foreshortening pass of residue.wgsl: an n×n patch times
// the inscribed disc (2×2 supersampled), resampled bilinearly where the
// view's stretch takes each sample (the optics crate's masks::disc and
// glass::oblique::foreshorten). Output sample (x, y) from the centre reads
// the source at centre + (x·a + y·b, x·b + y·d); each coefficient is split
// so that index × hi is exact in f32.
struct MaskParams {
    n: u32,
    // First sample of the output mask in its buffer (a batch's slot).
    offset: u32,
    // First sample of the patch in its buffer.
    source_offset: u32,
    _pad1: u32,
    a_hi: f32,
    a_lo: f32,
    b_hi: f32,
    b_lo: f32,
    d_hi: f32,
    d_lo: f32,
    _pad2: f32,
    _pad3: f32,
}

// One source's glare (glare_pass.wgsl), an element of a storage array:
// an atlas layer's PSF around a direction, its samples a grid in the
// direction cosines about it, its light the slot's scale × luminance ×
// colour at a unit texel on the source's direction.
struct GlareInstance {
    // Unit view-space direction towards the source, and half the PSF's
    // side in direction cosines (N·pitch/2).
    direction: vec3<f32>,
    half_extent: f32,
    // Linear Rec.709 colour of unit luminance, and the HDR value of a
    // peak texel per unit of the slot's scale.
    color: vec3<f32>,
    luminance: f32,
    // The texture's u axis about the direction, (cos, sin) from the view's
    // +x projected off the direction.
    axis: vec2<f32>,
    layer: u32,
    // Texels per side, N.
    side: u32,
}

// The glare pass's per-view uniform.
struct GlareView {
    clip_from_view: mat4x4<f32>,
    // The brightest HDR value a glare quad writes.
    max_value: f32,
    // How far the quads' planes are from the eye, metres.
    quad_distance_m: f32,
    _pad1: f32,
    _pad2: f32,
}

// One PSF of the glare bake (glare_bake.wgsl), an element of a storage array.
struct GlareBake {
    // Samples per side at level 0.
    n: u32,
    // The PSF's first value in its intensity buffer.
    offset: u32,
    core_half_width: u32,
    // 1: the radial cos² taper of a single window.
    taper: u32,
    layer: u32,
    peak_index: u32,
    // The slot's scale per unit of peak intensity.
    scale_per_peak: f32,
    // Values a sample: 1 (intensity) or 3 (linear RGB).
    channels: u32,
}

// One pass of the glare bake over a group of PSFs of one side, channel
// count, intensity buffer and atlas page; workgroup z is the PSF within it.
struct BakePass {
    // This level's side (the PSFs' at level 0).
    n: u32,
    // Mip passes: the level above's and this level's first texel in a
    // PSF's scratch.
    src: u32,
    dst: u32,
    // The group's first PSF in the array; values between two PSFs' scratch.
    first_job: u32,
    scratch_stride: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// One mixed-radix Stockham stage of fft_mixed.wgsl: lines of n samples,
// this stage's radix (2, 3, 4 or 5), and the product of the radices of the
// stages before it; batches of lines, batch_stride samples apart.
struct MixedStage {
    n: u32,
    radix: u32,
    span: u32,
    lines: u32,
    line_stride: u32,
    elem_stride: u32,
    batches: u32,
    batch_stride: u32,
}

// The multi-scale PSF's passes (multiscale.wgsl). Angles are in samples of
// the drawn grid (its pitch), so that every weight and position is a
// small number.
struct MsParams {
    // Level 0's side, the drawn grid's side, a streak row's samples, rows.
    n0: u32,
    out_n: u32,
    m: u32,
    k: u32,
    // Sets of streak rows (0 … 8); 1: the mean field is removed; 1: the clean
    // pupil's Airy tail is added beyond level 0.
    dirs: u32,
    remove_mean: u32,
    airy_tail: u32,
    core_half_width: u32,
    // Level 0's pitch; 1/(n0²·Ω) with Ω the drawn sample's solid angle;
    // level 0's outer angle; the blend's start over an edge.
    g0: f32,
    c0: f32,
    e0: f32,
    blend_start: f32,
    // A row's pitch along and across; (Δx·Δy)²/(λ²·A)·(pitch_r·pitch_t/Ω)
    // with A the rows' area; the largest |column index| the rows keep.
    rho: f32,
    tau: f32,
    c_rows: f32,
    edge_column: f32,
    // π/n0 and π/m: the tent's argument per index at level 0 and along a row.
    pi_over_n0: f32,
    pi_over_m: f32,
    // The Airy tail's density at one drawn sample from the source, per unit
    // of |mean field|² (it falls as θ⁻³).
    airy_at_one: f32,
    // Drawn grid solid angle, sr.
    omega: f32,
    // The view: cos and sin of the plane of incidence's azimuth, cos of the
    // incidence (1: no foreshortening).
    cos_az: f32,
    sin_az: f32,
    squash: f32,
    // Wavelengths rescaled into colour (0: monochrome).
    wavelengths: u32,
    // The eye's own glare (CIE 146): 1 + (age/62.5)⁴, the pigmentation, the
    // view's pitch in degrees, and the least squared radius (samples²) at
    // 0.1° or more, the equation's range.
    eye_age: f32,
    eye_pigment: f32,
    view_pitch_deg: f32,
    eye_min_r2: u32,
    // The source's own X, Y, Z (1, 1, 1 when monochrome): the eye scatters
    // the source's colour. 1: the eye's glare is added.
    source_xyz: vec3<f32>,
    eye: u32,
    // Where this PSF's wavelengths start in the batch's table (vec4s: two
    // a wavelength), the batch's written back to back in one copy.
    lambda_base: u32,
    // This PSF's row group: its first residue row sample and half chord in
    // the batch's tables; 1: each set of rows has its own mean removed (the
    // focused observer's, off the pupil's footprint), 0: level 0's.
    patch_base: u32,
    half_base: u32,
    set_mean: u32,
    // The group's band of angles, drawn samples: the inner edge (the
    // weight rises over the blend below it), the outer, and 1 where the
    // band is the last (the weight ends at the outer edge, the reach). 1:
    // level 0 alone holds the reach (its weight ends at its edge).
    row_e_lo: f32,
    row_e_hi: f32,
    row_last: u32,
    level0_alone: u32,
    // Each set of rows: its direction, glass (u, v), in x and y; in z the
    // side of the source whose angles it holds along it (+1, −1; 0: both).
    dir: array<vec4<f32>, 8>,
}

// The multi-scale PSF's sub-patch levels (multiscale_sub.wgsl), one a PSF:
// on unstreaked glass with residue, levels 1…L are the mean of sub_n² sub-
// patches, Welch's averaged periodograms. Angles in drawn samples.
struct MsSubParams {
    // Levels beyond level 0, a sub-patch's side, sub-patches a level, the
    // drawn grid's side.
    levels: u32,
    m: u32,
    count: u32,
    out_n: u32,
    // This PSF's first sub-patch sample in the batch's patch buffer (its
    // patches one after another, level by level), and in the transforms'.
    patch_base: u32,
    fft_base: u32,
    // 1: each sub-patch weighted by exp(κ(cos(φ − a) − 1)) towards the
    // directions φ it looks along (the focused observer); 0: a plain mean.
    von_mises: u32,
    kappa: f32,
    // Σ of the Hann window over a sub-patch (its weighted mean's divisor);
    // π/m, the tent's argument per index; where a blend starts, as a
    // fraction of its edge.
    hann_sum: f32,
    pi_over_m: f32,
    blend_start: f32,
    _pad0: u32,
    // The levels' outer angles from level 0's (index 0) to the reach (index
    // levels), drawn samples, four a vec4.
    edges: array<vec4<f32>, 4>,
    // Per level (index l − 1): its DFT pitch, drawn samples, and
    // 1/(m²·Σw²·pitch²) with the pitch in radians, the periodogram's norm.
    pitch: array<vec4<f32>, 3>,
    norm: array<vec4<f32>, 3>,
}

// Signed DFT index of natural-order index k of n.
fn signed_index(k: u32, n: u32) -> i32 {
    return select(i32(k) - i32(n), i32(k), k < n / 2u);
}

// Smoothstep from 0 at a to 1 at b.
fn ramp(t: f32, a: f32, b: f32) -> f32 {
    if t <= a {
        return 0.0;
    }
    if t >= b {
        return 1.0;
    }
    let x = (t - a) / (b - a);
    return x * x * (3.0 - 2.0 * x);
}

// sinc⁴ of x radians (sin x / x), its Taylor series to x¹²: within 1e-9
// for |x| ≤ π/2, the most any pass asks (the tent's transfer, which the
// wiper patch's docs state, is divided out inside half its band only).
fn sinc4(x: f32) -> f32 {
    let u = x * x;
    let s = 1.0 + u * (-1.0 / 6.0 + u * (1.0 / 120.0 + u * (-1.0 / 5040.0 + u * (1.0 / 362880.0
        + u * (-1.0 / 39916800.0 + u * (1.0 / 6227020800.0))))));
    let s2 = s * s;
    return s2 * s2;
}
