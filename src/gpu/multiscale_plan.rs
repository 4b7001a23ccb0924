//! A multi-scale batch's buffers and FFT plans ([`Plan`]): every per-PSF
//! buffer of one [`Shape`] sized for a chunk of PSFs, each PSF's part
//! after the one before (`multiscale.wgsl`'s header gives the strides).

use super::fft::GpuFft2;
use super::fft_mixed::{GpuLineFft, LineLayout};
use super::kernels::GpuKernels;
use super::multiscale_item::{MAX_WAVELENGTHS, Shape};
use super::params::MsParams;

/// Slots of a PSF's statistics (`multiscale.wgsl` names them).
pub(super) const STATS: usize = 16;

/// Buffers and plans of one [`Shape`] for `capacity` PSFs, each PSF's part
/// after the one before (`multiscale.wgsl`'s header gives the strides).
pub(super) struct Plan {
    pub(super) shape: Shape,
    pub(super) capacity: usize,
    pub(super) fft0: GpuFft2,
    pub(super) params: wgpu::Buffer,
    pub(super) stats: wgpu::Buffer,
    pub(super) lambdas: wgpu::Buffer,
    /// The residue rows, every PSF's directions one block after another,
    /// then every PSF's level-0 patch.
    pub(super) patches: wgpu::Buffer,
    pub(super) rows_a: wgpu::Buffer,
    pub(super) rows_b: wgpu::Buffer,
    pub(super) row_fft: Option<GpuLineFft>,
    pub(super) column_fft: Option<GpuLineFft>,
    pub(super) row_half: wgpu::Buffer,
    pub(super) energy0: wgpu::Buffer,
    pub(super) energy_rows: wgpu::Buffer,
    pub(super) glass: wgpu::Buffer,
    pub(super) view: wgpu::Buffer,
    pub(super) xyz_glass: wgpu::Buffer,
    pub(super) rgb_view: wgpu::Buffer,
}

impl Plan {
    /// The first sample of PSF `slot`'s level-0 patch in [`Plan::patches`],
    /// after every PSF's rows.
    pub(super) fn level0_patch_at(&self, slot: usize) -> usize {
        let Shape { n0, m, k, dirs, .. } = self.shape;
        self.capacity * (m * k * dirs).max(1) + slot * n0 * n0
    }
}

/// Buffers and FFT plans for `capacity` PSFs of `shape`.
pub(super) fn make_plan(k: &GpuKernels, shape: Shape, capacity: usize) -> Result<Plan, String> {
    use wgpu::BufferUsages as U;
    let Shape { n0, out_n, m, k: rows, dirs } = shape;
    let row_samples = (m * rows * dirs).max(1) * capacity;
    // The patches: every PSF's rows, then every PSF's level 0.
    let patch_samples = row_samples + n0 * n0 * capacity;
    let limit = k.device().limits().max_storage_buffer_binding_size;
    if (patch_samples * 8) as u64 > limit {
        return Err(format!(
            "{capacity} × ({dirs} × {rows} rows of {m} samples and {n0}² more) exceed the device's storage binding \
             limit {limit}"
        ));
    }
    let fft0 = GpuFft2::new_batched_resident(k, n0, capacity)?;
    let rows_a = k.buffer(row_samples * 8, U::STORAGE, "windshield:multiscale:rows_a");
    let rows_b = k.buffer(row_samples * 8, U::STORAGE, "windshield:multiscale:rows_b");
    let (row_fft, column_fft) = if dirs == 0 {
        (None, None)
    } else {
        let block = m * rows * dirs;
        let along_layout = LineLayout {
            n: m,
            lines: rows * dirs,
            line_stride: m,
            elem_stride: 1,
            batches: capacity,
            batch_stride: block,
        };
        let along = GpuLineFft::new(k, along_layout, &rows_a, &rows_b)?;
        let (first, second) = if along.ends_in_second() { (&rows_b, &rows_a) } else { (&rows_a, &rows_b) };
        // The columns of every PSF's every direction's block of rows, a batch each.
        let layout = LineLayout {
            n: rows,
            lines: m,
            line_stride: 1,
            elem_stride: m,
            batches: dirs * capacity,
            batch_stride: m * rows,
        };
        (Some(along), Some(GpuLineFft::new(k, layout, first, second)?))
    };
    let f32_buffer = |len: usize, label| k.buffer(len.max(1) * 4, U::STORAGE | U::COPY_SRC | U::COPY_DST, label);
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
        row_fft,
        column_fft,
        row_half: k.buffer(rows.max(1) * capacity * 8, U::STORAGE | U::COPY_DST, "windshield:multiscale:row_half"),
        energy0: f32_buffer(n0 * n0 * capacity, "windshield:multiscale:energy0"),
        energy_rows: f32_buffer(row_samples, "windshield:multiscale:energy_rows"),
        glass: f32_buffer(grid, "windshield:multiscale:glass"),
        view: f32_buffer(grid, "windshield:multiscale:view"),
        xyz_glass: f32_buffer(4 * grid, "windshield:multiscale:xyz_glass"),
        rgb_view: f32_buffer(3 * grid, "windshield:multiscale:rgb_view"),
    })
}
