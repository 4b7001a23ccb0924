//! The multi-scale PSF's sub-patch levels on the GPU: where no blade has
//! streaked the glass and residue lies under the sub-patches the optics
//! crate's `multiscale_psf` averages beyond level 0, the same average,
//! recorded after level 0's gather so that the colour, the foreshortening
//! and the sums read the whole PSF. What the CPU plans per PSF
//! ([`prepare_sub`]: every sub-patch's residue layout, its azimuth, each
//! level's pitch and norm, computed in f64 and rounded once), the plan's
//! buffers ([`SubPlan`]), their uniforms ([`write_sub_params`]) and the
//! passes ([`record_sub`]; `multiscale_sub.wgsl` lists them).

use super::fft::GpuFft2;
use super::kernels::{GpuKernels, Kernel, record_in};
use super::param_stage::ParamStage;
use super::params::{MAX_SUB_LEVELS, MsSubParams};
use windshield_optics::multiscale::{BLEND_START, MultiScale};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch_layout::PatchLayout;

/// The sizes of a PSF's sub-patch levels (all zero: none).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub(super) struct SubShape {
    /// Levels beyond level 0.
    pub levels: usize,
    /// Samples per side of a sub-patch.
    pub m: usize,
    /// Sub-patches a level.
    pub count: usize,
}

impl SubShape {
    /// Sub-patches of one PSF.
    pub fn patches(&self) -> usize {
        self.levels * self.count
    }

    /// Samples of one PSF's sub-patches.
    pub fn samples(&self) -> usize {
        self.patches() * self.m * self.m
    }
}

/// One PSF's sub-patch levels, planned.
pub(super) struct PreparedSub {
    pub shape: SubShape,
    /// Its uniform, less where its samples start in the batch's buffers.
    pub params: MsSubParams,
    /// Each sub-patch's azimuth on the glass, radians in [0, 2π).
    pub azimuths: Vec<f32>,
    /// Each sub-patch's residue layout, level by level.
    pub layouts: Vec<PatchLayout>,
}

/// Plans `ms`'s sub-patch levels at `center_m` of `wipers` as the CPU's
/// `multiscale_psf` takes them (each centre moved onto the glass, as its
/// sampler moves it), refusing more levels than [`MAX_SUB_LEVELS`].
pub(super) fn prepare_sub(wipers: &WiperSystem, center_m: [f64; 2], ms: &MultiScale) -> Result<PreparedSub, String> {
    use std::f64::consts::{PI, TAU};
    let levels = ms.sub_patch_levels(center_m);
    if levels.len() > MAX_SUB_LEVELS {
        return Err(format!(
            "{} levels of sub-patches beyond level 0: the GPU takes at most {MAX_SUB_LEVELS}",
            levels.len()
        ));
    }
    let m = ms.sub_n;
    let [w, h] = wipers.glass_size_m();
    let edges = ms.level_edges_rad();
    let out_pitch = 2.0 * ms.reach_rad / ms.out_n as f64;
    // The CPU's separable Hann window: its sum and the sum of its squares.
    let hann: Vec<f64> = (0..m).map(|j| (PI * (j as f64 + 0.5) / m as f64).sin().powi(2)).collect();
    let hann_sum = hann.iter().sum::<f64>().powi(2);
    let w2sum = hann.iter().map(|v| v * v).sum::<f64>().powi(2);
    let kappa = ms.sub_patch_concentration();
    let mut params = MsSubParams {
        levels: levels.len() as u32,
        m: m as u32,
        count: ms.sub_patches as u32,
        out_n: ms.out_n as u32,
        von_mises: u32::from(kappa.is_some()),
        kappa: kappa.unwrap_or(0.0) as f32,
        hann_sum: hann_sum as f32,
        pi_over_m: (PI / m as f64) as f32,
        blend_start: BLEND_START as f32,
        ..MsSubParams::default()
    };
    for (l, e) in edges.iter().enumerate() {
        params.edges[l / 4][l % 4] = (e / out_pitch) as f32;
    }
    let mut azimuths = Vec::with_capacity(levels.len() * ms.sub_patches);
    let mut layouts = Vec::with_capacity(levels.len() * ms.sub_patches);
    for (i, level) in levels.iter().enumerate() {
        let pitch_rad = ms.wavelength_m / level.size_m;
        params.pitch[i / 4][i % 4] = (pitch_rad / out_pitch) as f32;
        params.norm[i / 4][i % 4] = (1.0 / ((m * m) as f64 * w2sum * pitch_rad * pitch_rad)) as f32;
        for &(c, a) in &level.patches {
            let c = [c[0].clamp(0.0, w), c[1].clamp(0.0, h)];
            layouts.push(wipers.micro_patch_layout(c, level.size_m, m).map_err(|e| e.to_string())?);
            azimuths.push(a.rem_euclid(TAU) as f32);
        }
    }
    let shape = SubShape { levels: levels.len(), m, count: ms.sub_patches };
    Ok(PreparedSub { shape, params, azimuths, layouts })
}

/// A plan's sub-patch buffers for `capacity` PSFs of one [`SubShape`]:
/// their transforms (the windowed patches, then their densities), every
/// PSF's uniform and azimuths.
pub(super) struct SubPlan {
    pub fft: GpuFft2,
    /// The drawn grid's samples per side.
    pub out_n: u32,
    pub params: wgpu::Buffer,
    pub azimuths: wgpu::Buffer,
}

/// Buffers for `capacity` PSFs of `shape` drawn on `out_n`² grids (None
/// where it has no levels).
pub(super) fn make_sub_plan(
    k: &GpuKernels,
    shape: SubShape,
    out_n: usize,
    capacity: usize,
) -> Result<Option<SubPlan>, String> {
    use wgpu::BufferUsages as U;
    if shape.levels == 0 {
        return Ok(None);
    }
    Ok(Some(SubPlan {
        fft: GpuFft2::new_batched_resident(k, shape.m, capacity * shape.patches())?,
        out_n: out_n as u32,
        params: k.buffer(capacity * size_of::<MsSubParams>(), U::STORAGE | U::COPY_DST, "windshield:multiscale:sub"),
        azimuths: k.buffer(capacity * shape.patches() * 4, U::STORAGE | U::COPY_DST, "windshield:multiscale:azimuths"),
    }))
}

/// Where a chunk's sub-patches lie: the plan's patch buffer and the drawn
/// grids they add into.
pub(super) struct SubTargets<'a> {
    pub patches: &'a wgpu::Buffer,
    pub glass: &'a wgpu::Buffer,
}

/// Writes the uniforms and azimuths of a chunk's PSFs' sub-patch levels
/// (`subs`, in their slots' order, every one of `shape`, their patches
/// from sample `patch_base` of the plan's patch buffer) through `stage`:
/// before the pass that [`record_sub`] records into opens. Returns the
/// bytes staged.
pub(super) fn write_sub_params(
    stage: &mut ParamStage,
    encoder: &mut wgpu::CommandEncoder,
    plan: &SubPlan,
    shape: SubShape,
    subs: &[&PreparedSub],
    patch_base: usize,
) -> Result<u64, String> {
    let per_psf = shape.samples();
    let params: Vec<MsSubParams> = subs
        .iter()
        .enumerate()
        .map(|(slot, s)| MsSubParams {
            patch_base: (patch_base + slot * per_psf) as u32,
            fft_base: (slot * per_psf) as u32,
            ..s.params
        })
        .collect();
    let azimuths: Vec<f32> = subs.iter().flat_map(|s| s.azimuths.iter().copied()).collect();
    Ok(stage.write(encoder, &plan.params, 0, bytemuck::cast_slice(&params))?
        + stage.write(encoder, &plan.azimuths, 0, bytemuck::cast_slice(&azimuths))?)
}

/// A kernel's pipeline and its group 0 over (binding, buffer) pairs, as
/// the caller's bind cache makes them.
pub(super) type Bind<'k, 'b> =
    dyn FnMut(Kernel, &[(u32, &wgpu::Buffer)]) -> (&'k wgpu::ComputePipeline, wgpu::BindGroup) + 'b;

/// Records the sub-patch levels of a chunk's `count` PSFs into `pass`,
/// after their patches' pass and level 0's gather and with their uniforms
/// written ([`write_sub_params`]): the load, the transforms, the densities
/// and the gather. Returns the dispatches recorded.
pub(super) fn record_sub(
    bind: &mut Bind,
    pass: &mut wgpu::ComputePass,
    plan: &SubPlan,
    shape: SubShape,
    count: usize,
    targets: &SubTargets,
) -> u32 {
    let b = count as u32;
    let patches = shape.patches() as u32;
    let spectra = plan.fft.data();
    let load = bind(Kernel::MsSubLoad, &[(0, &plan.params), (1, targets.patches), (2, spectra)]);
    record_in(pass, &[(load, [patches, 1, b])]);
    plan.fft.encode_batch_in(pass, count * shape.patches());
    let density = bind(Kernel::MsSubDensity, &[(0, &plan.params), (2, spectra)]);
    let samples = ((shape.m * shape.m) as u32).div_ceil(256);
    let side = plan.out_n.div_ceil(16);
    let gather = bind(Kernel::MsSubGather, &[(0, &plan.params), (2, spectra), (3, &plan.azimuths), (4, targets.glass)]);
    record_in(pass, &[(density, [samples, patches, b]), (gather, [side, side, b])]);
    3 + plan.fft.dispatches()
}
