//! The convolution glare on the GPU (`src/gpu/convolution.wgsl`) against a
//! direct convolution in f64 of the same f16 texels.

use super::support::device;
use bevy_windshield_diffraction::gpu::{ConvolutionGrid, ConvolutionParams, GlareConvolver, GpuKernels, plan_grid};
use bevy_windshield_diffraction::windshield_optics::rng::SplitMix64;
use half::f16;

#[test]
fn grids_leave_no_wrap_around_and_downsample_only_when_needed() {
    let g = plan_grid([320, 180], 31.0, 1024);
    assert_eq!((g.n, g.downsample, g.cells), (512, 1, [320, 180]));
    let g = plan_grid([1280, 720], 31.0, 1024);
    assert_eq!((g.n, g.downsample, g.cells), (1024, 2, [640, 360]));
    for (view, r, max_n) in [([1920, 1080], 90.0, 1024), ([7, 3], 0.0, 64), ([4000, 100], 500.0, 2048)] {
        let g = plan_grid(view, r, max_n);
        let cells = g.cells[0].max(g.cells[1]) as usize;
        assert!(g.n <= max_n && g.n.is_power_of_two());
        assert!(g.n >= cells + (r / g.downsample as f32).ceil() as usize + 1, "{view:?} r {r}: {g:?} wraps");
    }
    // Nonsense radii plan as a point kernel rather than panic.
    assert_eq!(plan_grid([100, 100], f32::NAN, 1024).downsample, 1);
    assert_eq!(plan_grid([0, 0], -5.0, 0).n, 64);
}

/// A kernel as taps (dx, dy, rgb): a streak along `dir`, each channel its
/// own length (as a spectral PSF is), and a weak halo.
fn taps(dir: [f32; 2], radius: i32) -> Vec<(i32, i32, [f32; 3])> {
    let mut t = Vec::new();
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            if dx == 0 && dy == 0 {
                continue; // the core is the direct image, not glare
            }
            let along = dx as f32 * dir[0] + dy as f32 * dir[1];
            let across = -(dx as f32) * dir[1] + dy as f32 * dir[0];
            let r = ((dx * dx + dy * dy) as f32).sqrt();
            let streak = |len: f32| (-(across * across) / 0.8).exp() * (-(along.abs()) / len).exp();
            let halo = 1e-3 / (1.0 + r * r);
            t.push((dx, dy, [0.02 * streak(4.0) + halo, 0.02 * streak(3.0) + halo, 0.02 * streak(2.0) + halo]));
        }
    }
    t
}

fn kernel_fields(taps: &[(i32, i32, [f32; 3])], n: usize) -> [Vec<[f32; 2]>; 2] {
    let mut k = [vec![[0.0f32; 2]; n * n], vec![[0.0f32; 2]; n * n]];
    for (dx, dy, c) in taps {
        let i = dy.rem_euclid(n as i32) as usize * n + dx.rem_euclid(n as i32) as usize;
        k[0][i] = [c[0], c[1]];
        k[1][i] = [c[2], 0.0];
    }
    k
}

/// An HDR frame: a dim random backdrop and a few headlights up to 2e4.
fn frame(w: usize, h: usize, seed: u64) -> Vec<[f16; 4]> {
    let mut rng = SplitMix64::new(seed);
    let mut px: Vec<[f16; 4]> = (0..w * h)
        .map(|_| {
            let v = 0.05 * rng.next_f64() as f32;
            [f16::from_f32(v), f16::from_f32(0.8 * v), f16::from_f32(0.6 * v), f16::ONE]
        })
        .collect();
    for (x, y, v) in [(10, 12, 2e4f32), (w - 3, h / 2, 5e3), (w / 2, 2, 800.0), (w / 3, h - 1, 1.0e4)] {
        px[y * w + x] = [f16::from_f32(v), f16::from_f32(0.9 * v), f16::from_f32(0.7 * v), f16::ONE];
    }
    px
}

pub(crate) fn texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    w: usize,
    h: usize,
    px: &[[f16; 4]],
) -> wgpu::Texture {
    let tex = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("test:hdr"),
        size: wgpu::Extent3d { width: w as u32, height: h as u32, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba16Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::COPY_DST
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let bytes: Vec<u8> = px.iter().flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes())).collect();
    queue.write_texture(
        tex.as_image_copy(),
        &bytes,
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(8 * w as u32), rows_per_image: None },
        tex.size(),
    );
    tex
}

pub(crate) fn read_texture(device: &wgpu::Device, queue: &wgpu::Queue, tex: &wgpu::Texture) -> Vec<[f32; 4]> {
    let (w, h) = (tex.width() as usize, tex.height() as usize);
    let row = (8 * w).next_multiple_of(256);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test:readback"),
        size: (row * h) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        tex.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row as u32), rows_per_image: None },
        },
        tex.size(),
    );
    queue.submit([encoder.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = buffer.slice(..).get_mapped_range().to_vec();
    (0..w * h)
        .map(|i| {
            let o = (i / w) * row + (i % w) * 8;
            std::array::from_fn(|c| f16::from_le_bytes([data[o + 2 * c], data[o + 2 * c + 1]]).to_f32())
        })
        .collect()
}

/// The cells of `grid` (s×s block means of finite texels at or above
/// `threshold` in luminance, reduced by it), convolved directly in f64.
fn reference(
    px: &[[f16; 4]],
    w: usize,
    h: usize,
    grid: &ConvolutionGrid,
    taps: &[(i32, i32, [f32; 3])],
    threshold: f64,
) -> Vec<[f64; 3]> {
    let s = grid.downsample as usize;
    let [cw, ch] = grid.cells.map(|c| c as usize);
    let mut cells = vec![[0.0f64; 3]; cw * ch];
    for (i, cell) in cells.iter_mut().enumerate() {
        let (cx, cy) = (i % cw, i / cw);
        let mut count = 0;
        for y in cy * s..((cy + 1) * s).min(h) {
            for x in cx * s..((cx + 1) * s).min(w) {
                for c in 0..3 {
                    let v = px[y * w + x][c].to_f64();
                    cell[c] += if v.is_finite() { v.clamp(0.0, 65504.0) } else { 0.0 };
                }
                count += 1;
            }
        }
        let l = 0.2126 * cell[0] + 0.7152 * cell[1] + 0.0722 * cell[2];
        let scale = if l / count as f64 > threshold { (l / count as f64 - threshold) / l } else { 0.0 };
        *cell = cell.map(|v| v * scale);
    }
    let mut out = vec![[0.0f64; 3]; cw * ch];
    for (i, o) in out.iter_mut().enumerate() {
        let (x, y) = ((i % cw) as i32, (i / cw) as i32);
        for (dx, dy, k) in taps {
            let (sx, sy) = (x - dx, y - dy);
            if sx >= 0 && sy >= 0 && (sx as usize) < cw && (sy as usize) < ch {
                let v = cells[sy as usize * cw + sx as usize];
                for c in 0..3 {
                    o[c] += v[c] * k[c] as f64;
                }
            }
        }
    }
    out
}

fn errors(got: &[[f32; 3]], want: &[[f64; 3]]) -> (f64, f64) {
    let peak = want.iter().flat_map(|v| *v).fold(0.0, f64::max);
    let (mut num, mut den, mut max) = (0.0, 0.0, 0.0f64);
    for (g, w) in got.iter().zip(want) {
        for c in 0..3 {
            let d = g[c] as f64 - w[c];
            num += d * d;
            den += w[c] * w[c];
            max = max.max(d.abs());
        }
    }
    ((num / den).sqrt(), max / peak)
}

fn run(
    kernels: &GpuKernels,
    queue: &wgpu::Queue,
    px: &[[f16; 4]],
    (w, h): (usize, usize),
    grid: ConvolutionGrid,
    taps: &[(i32, i32, [f32; 3])],
    threshold: f32,
) -> (GlareConvolver, wgpu::Texture) {
    let device = kernels.device();
    let mut conv = GlareConvolver::new(kernels, grid, wgpu::TextureFormat::Rgba16Float).expect("plans");
    conv.enable_timestamps(queue);
    let source = texture(device, queue, w, h, px);
    let target = texture(device, queue, w, h, px);
    let mut encoder = device.create_command_encoder(&Default::default());
    conv.set_kernel(queue, &mut encoder, &kernel_fields(taps, grid.n)).expect("kernel");
    conv.set_params(
        queue,
        &ConvolutionParams { origin: [0, 0], view: [w as u32, h as u32], threshold, max_value: 65504.0 },
    );
    conv.encode(&mut encoder, &source.create_view(&Default::default()), &target.create_view(&Default::default()));
    queue.submit([encoder.finish()]);
    (conv, target)
}

/// Full resolution: the f32 grid within 1e-5 (relative L2 and × peak) of
/// the f64 direct convolution, three channels with three kernels through
/// two complex transforms; the composite adds it to the frame within two
/// f16 roundings of the sum plus 1e-6 × the glare's peak.
#[test]
fn convolution_matches_direct_sum_and_composite_adds_it() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let (w, h) = (100, 60);
    let px = frame(w, h, 7);
    let taps = taps([0.6, 0.8], 10);
    let grid = plan_grid([w as u32, h as u32], 10.0, 1024);
    assert_eq!((grid.n, grid.downsample), (128, 1));
    let (conv, target) = run(&kernels, &queue, &px, (w, h), grid, &taps, 0.0);
    let got = conv.read_result_blocking(&queue).expect("readback");
    let want = reference(&px, w, h, &grid, &taps, 0.0);
    let (rel_l2, max_rel) = errors(&got, &want);
    eprintln!("convolution vs direct: rel-L2 {rel_l2:.2e}, max {max_rel:.2e} x peak");
    assert!(rel_l2 <= 1e-5 && max_rel <= 1e-5, "rel-L2 {rel_l2:.2e}, max {max_rel:.2e} x peak");
    if let Ok(Some(t)) = conv.read_times_blocking() {
        eprintln!("GPU stages at {}²: {t:?}", grid.n);
        assert!(t.total_s() > 0.0 && t.total_s().is_finite());
    }
    let out = read_texture(device, &queue, &target);
    let glare_peak = want.iter().flat_map(|v| *v).fold(0.0, f64::max);
    let (mut worst_ulps, mut worst_abs) = (0.0f64, 0.0f64);
    for (i, o) in out.iter().enumerate() {
        for c in 0..3 {
            let sum = px[i][c].to_f64() + want[i][c];
            let err = (o[c] as f64 - sum).abs();
            // Two f16 roundings (the fragment's output, then the blend).
            let rounding = 2.0 * sum * 2f64.powi(-11);
            worst_ulps = worst_ulps.max(err / (sum * 2f64.powi(-11)));
            worst_abs = worst_abs.max((err - rounding).max(0.0) / glare_peak);
        }
        assert_eq!(o[3], 1.0, "alpha kept");
    }
    // Lavapipe's f16 blend rounds coarser than f16 at small values (measured:
    // 8 half-ulps at 3e-3), a few 1e-8 of the glare's peak.
    eprintln!("composite: worst {worst_ulps:.1} f16 half-ulps, {worst_abs:.1e} x glare peak beyond two roundings");
    assert!(worst_abs <= 1e-6, "composite off by {worst_abs:.2e} x glare peak beyond f16 rounding");
}

/// Half resolution with a threshold, a NaN and an Inf in the frame: the
/// grid matches the reference of 2×2 means of the finite texels above it.
#[test]
fn downsampled_thresholded_convolution_ignores_non_finite_texels() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let (w, h) = (150, 90);
    let mut px = frame(w, h, 11);
    px[5 * w + 140] = [f16::NAN, f16::ONE, f16::ONE, f16::ONE];
    px[80 * w + 7] = [f16::INFINITY, f16::INFINITY, f16::NEG_INFINITY, f16::ONE];
    let taps = taps([1.0, 0.0], 12);
    let grid = plan_grid([w as u32, h as u32], 24.0, 128);
    assert_eq!((grid.n, grid.downsample, grid.cells), (128, 2, [75, 45]));
    let (conv, target) = run(&kernels, &queue, &px, (w, h), grid, &taps, 0.02);
    let got = conv.read_result_blocking(&queue).expect("readback");
    let want = reference(&px, w, h, &grid, &taps, 0.02);
    let (rel_l2, max_rel) = errors(&got, &want);
    eprintln!("downsampled convolution vs direct: rel-L2 {rel_l2:.2e}, max {max_rel:.2e} x peak");
    assert!(rel_l2 <= 1e-5 && max_rel <= 1e-5, "rel-L2 {rel_l2:.2e}, max {max_rel:.2e} x peak");
    let out = read_texture(device, &queue, &target);
    for (i, o) in out.iter().enumerate() {
        let bad = i == 5 * w + 140 || i == 80 * w + 7;
        if !bad {
            assert!(o.iter().all(|v| v.is_finite()), "texel {i} not finite: {o:?}");
            assert!((0..3).all(|c| o[c] >= px[i][c].to_f32()), "texel {i}: glare only adds light");
        }
    }
}

#[test]
fn bad_kernels_and_grids_are_refused() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let bad = ConvolutionGrid { n: 100, downsample: 1, cells: [10, 10] };
    let err = GlareConvolver::new(&kernels, bad, wgpu::TextureFormat::Rgba16Float).err().expect("refused");
    assert!(err.contains("n = 100"), "{err}");
    let too_many = ConvolutionGrid { n: 64, downsample: 1, cells: [64, 10] };
    assert!(GlareConvolver::new(&kernels, too_many, wgpu::TextureFormat::Rgba16Float).is_err());
    let grid = plan_grid([40, 30], 4.0, 64);
    let conv = GlareConvolver::new(&kernels, grid, wgpu::TextureFormat::Rgba16Float).expect("plans");
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut k = kernel_fields(&taps([1.0, 0.0], 3), grid.n);
    k[1][5] = [f32::NAN, 0.0];
    assert!(conv.set_kernel(&queue, &mut encoder, &k).unwrap_err().contains("channel 1 cell 5"));
    let short = [vec![[0.0; 2]; 10], vec![[0.0; 2]; 10]];
    assert!(conv.set_kernel(&queue, &mut encoder, &short).unwrap_err().contains("expected 4096"));
}

/// `max_value` bounds what the glare adds to a texel (the f16 target's
/// headroom; the plugin passes `MAX_GLARE_HDR_VALUE`): with a tiny bound
/// and 2e4 headlights, no texel gains more than it, none becomes non-finite.
#[test]
fn max_value_bounds_the_added_glare() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let (w, h) = (100, 60);
    let px = frame(w, h, 3);
    let taps = taps([0.0, 1.0], 8);
    let grid = plan_grid([w as u32, h as u32], 8.0, 1024);
    let conv = GlareConvolver::new(&kernels, grid, wgpu::TextureFormat::Rgba16Float).expect("plans");
    let source = texture(device, &queue, w, h, &px);
    let target = texture(device, &queue, w, h, &px);
    let mut encoder = device.create_command_encoder(&Default::default());
    conv.set_kernel(&queue, &mut encoder, &kernel_fields(&taps, grid.n)).expect("kernel");
    let bound = 0.5f32;
    conv.set_params(
        &queue,
        &ConvolutionParams { origin: [0, 0], view: [w as u32, h as u32], threshold: 0.0, max_value: bound },
    );
    conv.encode(&mut encoder, &source.create_view(&Default::default()), &target.create_view(&Default::default()));
    queue.submit([encoder.finish()]);
    let out = read_texture(device, &queue, &target);
    let mut most = 0.0f32;
    for (i, o) in out.iter().enumerate() {
        for c in 0..3 {
            let before = px[i][c].to_f32();
            let added = o[c] - before;
            assert!(o[c].is_finite(), "texel {i} not finite");
            // Two f16 roundings of the sum on top of the bound.
            assert!(added <= bound + 2.0 * (before + bound) * 2f32.powi(-11), "texel {i} gained {added}");
            most = most.max(added);
        }
    }
    eprintln!("largest gain {most} with max_value {bound}");
    assert!(most > 0.9 * bound, "the bound is reached near the headlights ({most})");
}
