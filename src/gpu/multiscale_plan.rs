//! A multi-scale batch's buffers and FFT plans ([`Plan`]): every per-PSF
//! buffer of one [`Shape`] sized for a chunk of PSFs, each PSF's part
//! after the one before (`multiscale.wgsl`'s header gives the strides),
//! and each row group's transforms ([`GroupPlan`]) over row buffers the
//! groups share, one group after another.

use super::fft::GpuFft2;
use super::fft_mixed::{GpuLineFft, LineLayout};
use super::kernels::GpuKernels;
use super::multiscale_item::{MAX_WAVELENGTHS, Shape};
use super::multiscale_sub::{SubPlan, make_sub_plan};
use super::params::{MAX_ROW_SETS, MsParams};

/// Slots of a PSF's statistics (`multiscale.wgsl` names them).
pub(super) const STATS: usize = 16;

/// One row group's transforms, over the plan's shared row buffers (the
/// groups run one after another), and its uniforms.
pub(super) struct GroupPlan {
    pub(super) along: GpuLineFft,
    pub(super) across: GpuLineFft,
    /// Every PSF's uniform for this group; the first group's is the plan's
    /// [`Plan::params`].
    pub(super) params: Option<wgpu::Buffer>,
    /// The group's first sample in [`Plan::patches`].
    pub(super) patch_base: usize,
}

impl GroupPlan {
    /// The buffer holding the rows once transformed along them (the
    /// energies read the spectrum after the transform across).
    pub(super) fn spectrum<'a>(&self, plan: &'a Plan) -> &'a wgpu::Buffer {
        let (first, second) = (&plan.rows_a, &plan.rows_b);
        let after_rows = if self.along.ends_in_second() { second } else { first };
        let other = if self.along.ends_in_second() { first } else { second };
        if self.across.ends_in_second() { other } else { after_rows }
    }
}

/// Buffers and plans of one [`Shape`] for `capacity` PSFs, each PSF's part
/// after the one before (`multiscale.wgsl`'s header gives the strides).
pub(super) struct Plan {
    pub(super) shape: Shape,
    pub(super) capacity: usize,
    pub(super) fft0: GpuFft2,
    pub(super) params: wgpu::Buffer,
    pub(super) stats: wgpu::Buffer,
    pub(super) lambdas: wgpu::Buffer,
    /// The residue rows, group after group (in each, every PSF's sets one
    /// block after another), then every PSF's level-0 patch, then every
    /// PSF's sub-patches.
    pub(super) patches: wgpu::Buffer,
    /// One group's rows at a time, loaded and transformed.
    pub(super) rows_a: wgpu::Buffer,
    pub(super) rows_b: wgpu::Buffer,
    pub(super) groups: Vec<GroupPlan>,
    /// Every group's half chords, group after group (`capacity·k` each).
    pub(super) row_half: wgpu::Buffer,
    /// Each PSF's sets' own mean fields (the focused observer's rows).
    pub(super) set_means: wgpu::Buffer,
    pub(super) energy0: wgpu::Buffer,
    /// One group's row energies at a time.
    pub(super) energy_rows: wgpu::Buffer,
    pub(super) glass: wgpu::Buffer,
    pub(super) view: wgpu::Buffer,
    pub(super) xyz_glass: wgpu::Buffer,
    pub(super) rgb_view: wgpu::Buffer,
    /// The sub-patch levels' buffers, where the shape has them.
    pub(super) sub: Option<SubPlan>,
}

impl Plan {
    /// The first sample of PSF `slot`'s level-0 patch in [`Plan::patches`],
    /// after every PSF's rows.
    pub(super) fn level0_patch_at(&self, slot: usize) -> usize {
        let Shape { n0, .. } = self.shape;
        self.capacity * self.shape.row_samples().max(1) + slot * n0 * n0
    }

    /// The first sample of PSF `slot`'s sub-patches in [`Plan::patches`],
    /// after every PSF's level 0.
    pub(super) fn sub_patch_at(&self, slot: usize) -> usize {
        self.level0_patch_at(self.capacity) + slot * self.shape.sub.samples()
    }
}

/// Buffers and FFT plans for `capacity` PSFs of `shape`.
pub(super) fn make_plan(k: &GpuKernels, shape: Shape, capacity: usize) -> Result<Plan, String> {
    use wgpu::BufferUsages as U;
    let Shape { n0, out_n, k: rows, .. } = shape;
    let row_samples = shape.row_samples().max(1) * capacity;
    let group_samples = shape.most_group_samples().max(1) * capacity;
    // The patches: every group's rows, then every PSF's level 0, then its
    // sub-patches.
    let patch_samples = row_samples + (n0 * n0 + shape.sub.samples()) * capacity;
    let limit = k.device().limits().max_storage_buffer_binding_size;
    if (patch_samples * 8) as u64 > limit {
        return Err(format!(
            "{capacity} × ({} residue row samples, {n0}² and {} more) exceed the device's storage binding limit {limit}",
            shape.row_samples(),
            shape.sub.samples()
        ));
    }
    let fft0 = GpuFft2::new_batched_resident(k, n0, capacity)?;
    let sub = make_sub_plan(k, shape.sub, out_n, capacity)?;
    let rows_a = k.buffer(group_samples * 8, U::STORAGE, "windshield:multiscale:rows_a");
    let rows_b = k.buffer(group_samples * 8, U::STORAGE, "windshield:multiscale:rows_b");
    let mut groups = Vec::new();
    let mut patch_base = 0;
    for (g, (m, sets)) in shape.row_groups().enumerate() {
        let block = m * rows * sets;
        let along_layout = LineLayout {
            n: m,
            lines: rows * sets,
            line_stride: m,
            elem_stride: 1,
            batches: capacity,
            batch_stride: block,
        };
        let along = GpuLineFft::new(k, along_layout, &rows_a, &rows_b)?;
        let (first, second) = if along.ends_in_second() { (&rows_b, &rows_a) } else { (&rows_a, &rows_b) };
        // The columns of every PSF's every set's block of rows, a batch each.
        let layout = LineLayout {
            n: rows,
            lines: m,
            line_stride: 1,
            elem_stride: m,
            batches: sets * capacity,
            batch_stride: m * rows,
        };
        let across = GpuLineFft::new(k, layout, first, second)?;
        let params = (g > 0).then(|| {
            k.buffer(capacity * size_of::<MsParams>(), U::STORAGE | U::COPY_DST, "windshield:multiscale:group_params")
        });
        groups.push(GroupPlan { along, across, params, patch_base });
        patch_base += block * capacity;
    }
    let f32_buffer = |len: usize, label| k.buffer(len.max(1) * 4, U::STORAGE | U::COPY_DST | U::COPY_SRC, label);
    let grid = out_n * out_n * capacity;
    Ok(Plan {
        shape,
        capacity,
        fft0,
        params: k.buffer(capacity * size_of::<MsParams>(), U::STORAGE | U::COPY_DST, "windshield:multiscale:params"),
        stats: f32_buffer(capacity * STATS, "windshield:multiscale:stats"),
        lambdas: k.buffer(capacity * MAX_WAVELENGTHS * 32, U::STORAGE | U::COPY_DST, "windshield:multiscale:lambdas"),
        patches: k.buffer(patch_samples * 8, U::STORAGE, "windshield:multiscale:patches"),
        rows_a,
        rows_b,
        row_half: k.buffer(
            (rows * groups.len()).max(1) * capacity * 8,
            U::STORAGE | U::COPY_DST,
            "windshield:multiscale:row_half",
        ),
        set_means: k.buffer(capacity * MAX_ROW_SETS * 8, U::STORAGE, "windshield:multiscale:set_means"),
        groups,
        energy0: f32_buffer(n0 * n0 * capacity, "windshield:multiscale:energy0"),
        energy_rows: f32_buffer(group_samples, "windshield:multiscale:energy_rows"),
        glass: f32_buffer(grid, "windshield:multiscale:glass"),
        view: f32_buffer(grid, "windshield:multiscale:view"),
        xyz_glass: f32_buffer(4 * grid, "windshield:multiscale:xyz_glass"),
        rgb_view: f32_buffer(3 * grid, "windshield:multiscale:rgb_view"),
        sub,
    })
}
