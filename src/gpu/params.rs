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

/// `MixedStage`: one mixed-radix stage of `fft_mixed.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct MixedStage {
    /// Samples per line.
    pub n: u32,
    /// This stage's radix (2, 3, 4 or 5).
    pub radix: u32,
    /// The product of the radices of the stages before it.
    pub span: u32,
    /// Lines transformed.
    pub lines: u32,
    /// Samples between the first samples of neighbouring lines.
    pub line_stride: u32,
    /// Samples between neighbouring samples of one line.
    pub elem_stride: u32,
    /// Batches of `lines` lines.
    pub batches: u32,
    /// Samples between the first samples of neighbouring batches.
    pub batch_stride: u32,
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
    /// Bits: [`PsfParams::SHARED_MASK`], [`PsfParams::CHIRP_PER_SLOT`],
    /// [`PsfParams::ACCUMULATE`].
    pub flags: u32,
}

impl PsfParams {
    /// Every PSF of the batch transforms the mask in slot 0 (one mask at
    /// several wavelengths); without it PSF b transforms slot b.
    pub const SHARED_MASK: u32 = 1;
    /// PSF b's chirp is table b (its own wavelength); without it all share
    /// table 0.
    pub const CHIRP_PER_SLOT: u32 = 2;
    /// The spectral pass adds to its output (a band transformed in several
    /// batches); without it, it writes it.
    pub const ACCUMULATE: u32 = 4;
}

/// `SpectralWeight`: one wavelength of the spectral accumulation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SpectralWeight {
    /// Index ratio λ_min/λ of the common grid.
    pub ratio: f32,
    /// Gain: (λc/λ)² of the rescaled far field, or the scale (Δx²/(λd))²
    /// of a wavelength transformed on its own (the intensity pass then
    /// scales by 1).
    pub gain: f32,
    /// The batch slot whose intensity this wavelength reads (0 for the
    /// rescaled far field's one transform).
    pub slot: u32,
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

/// `ResidueBlade`: where one wiper's synced data lie for a batch of
/// residue patches (`residue.wgsl`): its blade's 1 µm cell means in the
/// cell buffer and its completed strokes in the chatter buffer. The same
/// for every patch of a batch, so sent once a batch, not once a patch.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct ResidueBlade {
    /// First cell of this blade in the cell buffer.
    pub blade_offset: u32,
    /// Cells of this blade.
    pub blade_cells: u32,
    /// First chatter term of this wiper.
    pub chatter_offset: u32,
    /// Chatter terms of this wiper.
    pub chatter_count: u32,
}

/// `ResidueWiper`: one wiper's part of one residue patch (`residue.wgsl`).
/// Cells are the blade profile's 1 µm cells; see `residue.rs` for how each
/// value is reduced from the optics crate's `PatchWiper`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ResidueWiper {
    /// Bits: [`RESIDUE_SWEPT`], [`RESIDUE_HAS_CURRENT`], [`RESIDUE_OUTWARD`].
    pub flags: u32,
    /// Integer part of the centre's cell coordinate.
    pub center_cell: i32,
    /// Integer part of the first table point's chatter coordinate.
    pub chatter_cell_lo: i32,
    /// Low word of the stroke in progress's chatter seed.
    pub current_seed_lo: u32,
    /// High word of that seed.
    pub current_seed_hi: u32,
    /// Fractional part of the centre's cell coordinate.
    pub center_cell_frac: f32,
    /// Cells along the centre's direction per sample along a row (exact part).
    pub along_j_hi: f32,
    /// The rest of it.
    pub along_j_lo: f32,
    /// Cells along the centre's direction per row (exact part).
    pub along_i_hi: f32,
    /// The rest of it.
    pub along_i_lo: f32,
    /// Cells across the centre's direction per sample along a row.
    pub across_j: f32,
    /// Cells across the centre's direction per row.
    pub across_i: f32,
    /// The centre's radius in cells.
    pub center_radius_cells: f32,
    /// Table coordinate of the centre.
    pub table_offset: f32,
    /// Table points per unit of sweep fraction.
    pub table_per_fraction: f32,
    /// 1 / the signed sweep angle, rad⁻¹.
    pub inv_sweep: f32,
    /// Sweep fraction 0 relative to the centre's.
    pub fraction_min: f32,
    /// Sweep fraction 1 relative to the centre's.
    pub fraction_max: f32,
    /// Sweep fraction the stroke in progress has reached, relative to the centre's.
    pub reached: f32,
    /// Fractional part of the first table point's chatter coordinate.
    pub chatter_frac_lo: f32,
    /// Chatter cells per table point.
    pub chatter_step: f32,
    /// The stroke in progress: its deposit.
    pub current_deposit: f32,
    /// The stroke in progress: its removal.
    pub current_removal: f32,
    /// Padding to 16 bytes.
    pub _pad0: f32,
}

/// [`ResidueWiper::flags`]: the blade reaches the patch (else the wiper
/// adds nothing).
pub const RESIDUE_SWEPT: u32 = 1;
/// [`ResidueWiper::flags`]: a stroke is in progress.
pub const RESIDUE_HAS_CURRENT: u32 = 2;
/// [`ResidueWiper::flags`]: that stroke runs outwards.
pub const RESIDUE_OUTWARD: u32 = 4;

/// `ResidueParams`: one residue patch of `residue.wgsl` (its wipers'
/// parts follow in the batch's wiper array, `wipers` of them a patch).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ResidueParams {
    /// Samples per row.
    pub n_along: u32,
    /// Rows.
    pub rows: u32,
    /// Wipers (1–4), the same for every patch of a batch.
    pub wipers: u32,
    /// 1: the film's phase is applied.
    pub film: u32,
    /// Half-width of the tent filter in cells (≥ 1).
    pub half_width_cells: f32,
    /// 1 / its square.
    pub inv_h2: f32,
    /// Film phase, turns per unit of residue: (n − 1)·thickness / λ.
    pub film_turns: f32,
    /// The patch's first sample in its output buffer.
    pub out_offset: u32,
}

/// `MaskParams`: the pupil and foreshortening pass of `residue.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MaskParams {
    /// Samples per side.
    pub n: u32,
    /// First sample of the output mask in its buffer.
    pub offset: u32,
    /// First sample of the patch in its buffer.
    pub source_offset: u32,
    /// Padding to 16 bytes.
    pub _pad1: u32,
    /// Source x per output x (exact part).
    pub a_hi: f32,
    /// The rest of it.
    pub a_lo: f32,
    /// Source x per output y, and source y per output x (exact part).
    pub b_hi: f32,
    /// The rest of it.
    pub b_lo: f32,
    /// Source y per output y (exact part).
    pub d_hi: f32,
    /// The rest of it.
    pub d_lo: f32,
    /// Padding to 16 bytes.
    pub _pad2: f32,
    /// Padding to 16 bytes.
    pub _pad3: f32,
}

/// `GlareInstance`: one source's glare in `glare_pass.wgsl` (an element of
/// a storage array: 16-byte multiple, no padding between elements). The
/// PSF's samples are a grid in the direction cosines (α, β) about the
/// source's direction s, along the axes e_u, e_v (see `axis`): sample
/// (column c, row r) is drawn at the direction α·e_u + β·e_v + γ·s with
/// α = (c − N/2)·pitch, β = (N/2 − r)·pitch, γ = √(1 − α² − β²).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GlareInstance {
    /// The unit direction towards the source in view space (Bevy's view
    /// space: +x right, +y up, the camera looking along −z).
    pub direction: [f32; 3],
    /// Half the PSF's side in direction cosines: N · pitch / 2 (pitch in
    /// radians, a direction cosine per sample at small angles).
    pub half_extent: f32,
    /// The source's colour (unit luminance), linear Rec.709.
    pub color: [f32; 3],
    /// HDR value per unit of the slot's scale at a peak texel: the light
    /// at the pupil × the glass's transmittance / the PSF's pitch² × the
    /// camera's exposure.
    pub luminance: f32,
    /// The texture's u axis about the direction, (cos, sin) from e_x, the
    /// view's +x with its component along the direction removed (e_y =
    /// e_x × s: the view's +y for a source straight ahead).
    pub axis: [f32; 2],
    /// The atlas layer of its PSF.
    pub layer: u32,
    /// Texels per side of its PSF, N.
    pub side: u32,
}

/// `GlareView`: the glare pass's per-view uniform.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GlareView {
    /// The view's projection, column-major (`clip_from_view`).
    pub clip_from_view: [[f32; 4]; 4],
    /// The brightest HDR value a glare quad writes.
    pub max_value: f32,
    /// How far from the eye the quads' planes are, metres: neither the
    /// glare's angles nor its clipping depend on it (the pass sets each
    /// vertex's depth itself).
    pub quad_distance_m: f32,
    /// Padding to 16 bytes.
    pub _pad1: f32,
    /// Padding to 16 bytes.
    pub _pad2: f32,
}

/// `GlareBake`: one PSF of the glare bake (`glare_bake.wgsl`), an element
/// of a storage array.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GlareBake {
    /// Samples per side at level 0.
    pub n: u32,
    /// The PSF's first value in its intensity buffer.
    pub offset: u32,
    /// Half-width of the core left out, samples.
    pub core_half_width: u32,
    /// 1: the radial cos² taper of a single window.
    pub taper: u32,
    /// The atlas layer written.
    pub layer: u32,
    /// Which of the bake's peaks is this PSF's.
    pub peak_index: u32,
    /// The slot's scale per unit of peak intensity.
    pub scale_per_peak: f32,
    /// Values a sample: 1 (intensity) or 3 (linear RGB).
    pub channels: u32,
}

/// `BakePass`: one pass of the glare bake over a group of PSFs of one
/// side, channel count, intensity buffer and atlas page (workgroup z the
/// PSF within the group).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BakePass {
    /// This level's side (the PSFs' at level 0).
    pub n: u32,
    /// Mip passes: the level above's first texel in a PSF's scratch.
    pub src: u32,
    /// Mip passes: this level's first texel in a PSF's scratch.
    pub dst: u32,
    /// The group's first PSF in the bake's array of them.
    pub first_job: u32,
    /// Values between two PSFs' scratch (their whole mip chain).
    pub scratch_stride: u32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
    /// Padding to 16 bytes.
    pub _pad1: u32,
    /// Padding to 16 bytes.
    pub _pad2: u32,
}

/// `MsParams`: the multi-scale PSF's passes (`multiscale.wgsl`). Angles
/// are in samples of the drawn grid.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MsParams {
    /// Level 0's samples per side.
    pub n0: u32,
    /// The drawn grid's samples per side.
    pub out_n: u32,
    /// Samples per streak row.
    pub m: u32,
    /// Streak rows.
    pub k: u32,
    /// Sets of streak rows in this row group (0 … [`MAX_ROW_SETS`]; 0:
    /// level 0 alone holds the reach).
    pub dirs: u32,
    /// 1: the mean field is removed.
    pub remove_mean: u32,
    /// 1: the clean pupil's Airy tail is added beyond level 0.
    pub airy_tail: u32,
    /// Half-width of level 0's core, samples.
    pub core_half_width: u32,
    /// Level 0's pitch, drawn samples.
    pub g0: f32,
    /// 1/(n0²·Ω), Ω the drawn sample's solid angle, sr.
    pub c0: f32,
    /// Level 0's outer angle, drawn samples.
    pub e0: f32,
    /// Where a blend starts, as a fraction of its edge.
    pub blend_start: f32,
    /// A row spectrum's pitch along the rows, drawn samples.
    pub rho: f32,
    /// A row spectrum's pitch across the rows, drawn samples.
    pub tau: f32,
    /// (Δx·Δy)²/(λ²·A)·(pitch_r·pitch_t/Ω), A the rows' area.
    pub c_rows: f32,
    /// The largest |column index| the rows keep.
    pub edge_column: f32,
    /// π/n0: the tent's argument per level-0 index.
    pub pi_over_n0: f32,
    /// π/m: the tent's argument per column index of a row.
    pub pi_over_m: f32,
    /// The Airy tail's density one drawn sample from the source per unit
    /// of |mean field|², sr⁻¹.
    pub airy_at_one: f32,
    /// The drawn sample's solid angle, sr.
    pub omega: f32,
    /// cos of the plane of incidence's azimuth.
    pub cos_az: f32,
    /// sin of the plane of incidence's azimuth.
    pub sin_az: f32,
    /// cos of the incidence (1: no foreshortening).
    pub squash: f32,
    /// Wavelengths rescaled into colour (0: monochrome).
    pub wavelengths: u32,
    /// The eye's glare: 1 + (age/62.5)⁴.
    pub eye_age: f32,
    /// The eye's glare: the pigmentation.
    pub eye_pigment: f32,
    /// The view's pitch, degrees.
    pub view_pitch_deg: f32,
    /// The least squared radius, samples², at 0.1° or more.
    pub eye_min_r2: u32,
    /// The source's own X, Y, Z (1, 1, 1 when monochrome).
    pub source_xyz: [f32; 3],
    /// 1: the eye's glare is added.
    pub eye: u32,
    /// Where this PSF's wavelengths start in its batch's table, in
    /// `vec4<f32>`s (two a wavelength): a batch's are one write.
    pub lambda_base: u32,
    /// The first sample of this PSF's row group in the batch's residue
    /// rows (the groups' blocks lie one after another).
    pub patch_base: u32,
    /// The first of this PSF's row group's half chords in the batch's table.
    pub half_base: u32,
    /// 1: each set of rows has its own mean removed (rows off the pupil's
    /// footprint, the focused observer's); 0: level 0's mean field.
    pub set_mean: u32,
    /// The rows' band: its inner edge, drawn samples (their weight rises
    /// over the blend below it).
    pub row_e_lo: f32,
    /// The rows' band: its outer edge, drawn samples.
    pub row_e_hi: f32,
    /// 1: the band is the last (its weight ends at the outer edge, the
    /// reach); 0: it falls over the blend below the outer edge.
    pub row_last: u32,
    /// 1: level 0 alone holds the reach (its weight ends at its edge);
    /// 0: it falls over the blend below its edge, as levels beyond take over.
    pub level0_alone: u32,
    /// Each set of rows: its direction, glass (u, v), the side of the
    /// source whose angles it holds along the direction (+1, −1; 0: both),
    /// then one unused.
    pub dir: [[f32; 4]; MAX_ROW_SETS],
}

/// Most sets of streak rows one row group of a PSF holds: two sides of
/// each of four blades' directions.
pub const MAX_ROW_SETS: usize = 8;

/// Most sub-patch levels beyond level 0 one PSF takes (`MsSubParams`
/// holds their edges, pitches and norms in fixed arrays).
pub const MAX_SUB_LEVELS: usize = 12;

/// `MsSubParams`: the multi-scale PSF's sub-patch levels
/// (`multiscale_sub.wgsl`), one a PSF. Angles are in samples of the drawn
/// grid.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MsSubParams {
    /// Levels beyond level 0 (1 … [`MAX_SUB_LEVELS`]).
    pub levels: u32,
    /// A sub-patch's samples per side.
    pub m: u32,
    /// Sub-patches a level.
    pub count: u32,
    /// The drawn grid's samples per side.
    pub out_n: u32,
    /// This PSF's first sub-patch sample in the batch's patch buffer.
    pub patch_base: u32,
    /// This PSF's first sub-patch sample in the batch's transforms.
    pub fft_base: u32,
    /// 1: each sub-patch weighted towards the directions it looks along
    /// (the focused observer, von Mises); 0: a plain mean.
    pub von_mises: u32,
    /// The von Mises concentration κ.
    pub kappa: f32,
    /// Σ of the Hann window over a sub-patch.
    pub hann_sum: f32,
    /// π/m: the tent's argument per index.
    pub pi_over_m: f32,
    /// Where a blend starts, as a fraction of its edge.
    pub blend_start: f32,
    /// Padding to 16 bytes.
    pub _pad0: u32,
    /// The levels' outer angles, level 0's first, the reach last, drawn
    /// samples (index l of `[[f32; 4]; 4]` flattened).
    pub edges: [[f32; 4]; 4],
    /// Per level beyond 0 (index l − 1): its DFT pitch, drawn samples.
    pub pitch: [[f32; 4]; 3],
    /// Per level beyond 0: 1/(m²·Σw²·pitch²), pitch in radians.
    pub norm: [[f32; 4]; 3],
}
