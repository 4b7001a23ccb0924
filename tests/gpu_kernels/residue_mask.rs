//! The windshield-wide mask made on the GPU against the optics crate: the
//! texels `TextureLayout::amplitude_at` gives in f64 and the CPU's
//! `ResidueTexture`, parked and mid-stroke, for the whole texture and for a
//! drive's worth of frames that each evaluate only their swept rectangles;
//! what the bus carries, and the refusals.

use super::support::device;
use bevy_windshield_diffraction::gpu::{GpuKernels, GpuResidueMask, MAX_MASK_RECTS};
use std::sync::Arc;
use windshield_optics::wiper::texture::ResidueTexture;
use windshield_optics::wiper::texture_layout::{TextureLayout, TexturePass};
use windshield_optics::wiper::{WiperMode, WiperSystem};

const W: u32 = 256;
const H: u32 = 128;

fn mask_texture(kernels: &GpuKernels) -> wgpu::Texture {
    kernels.device().create_texture(&wgpu::TextureDescriptor {
        label: Some("test mask"),
        size: wgpu::Extent3d { width: W, height: H, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::R32Float,
        usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

fn read_mask(kernels: &GpuKernels, queue: &wgpu::Queue, texture: &wgpu::Texture) -> Vec<f32> {
    let device = kernels.device();
    let row = (4 * W).next_multiple_of(256);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * H) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: None },
        },
        wgpu::Extent3d { width: W, height: H, depth_or_array_layers: 1 },
    );
    queue.submit([encoder.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = buffer.slice(..).get_mapped_range().to_vec();
    (0..(W * H) as usize)
        .map(|i| {
            let o = (i / W as usize) * row as usize + 4 * (i % W as usize);
            f32::from_le_bytes(data[o..o + 4].try_into().unwrap())
        })
        .collect()
}

fn run(
    mask: &mut GpuResidueMask,
    kernels: &GpuKernels,
    queue: &wgpu::Queue,
    layout: &Arc<TextureLayout>,
    pass: Option<TexturePass>,
    rects: &[[u32; 4]],
    texture: &wgpu::Texture,
) -> bevy_windshield_diffraction::gpu::GpuWork {
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let work = mask.encode(queue, &mut encoder, layout, pass, rects, texture).unwrap();
    queue.submit([encoder.finish()]);
    work
}

/// Whether texel `i` lies within `margin` of sweep fraction of an edge the
/// residue jumps at, for some wiper: the stroke in progress's blade or
/// either end of the sweep. There an f32 angle may fall on the other side
/// than the f64 one (a texel's fraction is exact in f32 to about 1e-7),
/// and either value is right.
fn at_an_edge(glass: &WiperSystem, i: usize, margin: f64) -> bool {
    let reached = TextureLayout::pass_of(glass).map(|p| p.reached);
    let size = glass.glass_size_m();
    let (row, col) = ((i / W as usize) as f64, (i % W as usize) as f64);
    let p = [(col + 0.5) * size[0] / W as f64, size[1] - (row + 0.5) * size[1] / H as f64];
    glass.wipers().iter().any(|w| {
        let s = w.arm.polar(p).1;
        [Some(0.0), Some(1.0), reached].into_iter().flatten().any(|edge| (s - edge).abs() < margin)
    })
}

/// The largest difference from `want` over texels away from the blade,
/// and how many were left out.
fn worst(gpu: &[f32], want: impl Fn(usize) -> f64, glass: &WiperSystem) -> (f64, usize) {
    let (mut worst, mut skipped) = (0.0f64, 0);
    for (i, g) in gpu.iter().enumerate() {
        assert!(g.is_finite(), "texel {i}: {g}");
        if at_an_edge(glass, i, 2e-5) {
            skipped += 1;
            continue;
        }
        worst = worst.max((*g as f64 - want(i)).abs());
    }
    (worst, skipped)
}

#[test]
fn the_whole_mask_is_the_layouts_parked_and_mid_stroke() {
    let Some((kernels, queue)) = device() else { return };
    let mut mask = GpuResidueMask::new(&kernels);
    let texture = mask_texture(&kernels);
    for (moving, seconds) in [(false, 0.0), (true, 0.31), (true, 1.07)] {
        let mut glass = WiperSystem::night_after_rain(3);
        glass.set_mode(if moving { WiperMode::Low } else { WiperMode::Off }).unwrap();
        glass.advance(seconds);
        let cpu = ResidueTexture::try_new(&glass, W as usize, H as usize).unwrap();
        let layout = Arc::new(cpu.layout(&glass));
        let work = run(&mut mask, &kernels, &queue, &layout, layout.pass, &[[0, 0, W, H]], &texture);
        assert_eq!(work.dispatches, 1);
        let gpu = read_mask(&kernels, &queue, &texture);
        let streaked = gpu.iter().filter(|&&a| a < 0.999).count();
        assert!(streaked > 3000, "the glass is streaked: {streaked} texels");
        let (e_layout, skipped) = worst(&gpu, |i| layout.amplitude_at(i / W as usize, i % W as usize), &glass);
        let (e_cpu, _) = worst(&gpu, |i| cpu.amplitude()[i] as f64, &glass);
        eprintln!(
            "moving {moving} {seconds} s: layout {e_layout:e}, CPU texture {e_cpu:e}, {skipped} texels at an edge"
        );
        assert!(e_layout < 1e-5 && e_cpu < 1e-5, "moving {moving}, {seconds} s: {e_layout:e}, {e_cpu:e}");
        assert!(skipped < (W + H) as usize, "{skipped} texels left out at the edges");
    }
}

/// A drive: the whole mask once, then 40 frames of wiping that each
/// evaluate only the rectangles the CPU's texture says the blades swept;
/// at the end the GPU's mask is the CPU's texture evaluated afresh, and
/// only a stroke's start or end wrote tables.
#[test]
fn frames_of_swept_rectangles_keep_the_mask_whole() {
    let Some((kernels, queue)) = device() else { return };
    let mut mask = GpuResidueMask::new(&kernels);
    let texture = mask_texture(&kernels);
    let mut glass = WiperSystem::night_after_rain(11);
    let mut cpu = ResidueTexture::try_new(&glass, W as usize, H as usize).unwrap();
    let layout = Arc::new(cpu.layout(&glass));
    let first = run(&mut mask, &kernels, &queue, &layout, None, &[[0, 0, W, H]], &texture);
    glass.set_mode(WiperMode::Low).unwrap();
    let mut last = layout;
    let (mut table_writes, mut frames_with_rects) = (0, 0);
    for _ in 0..40 {
        let segments = glass.advance(1.0 / 30.0);
        let rects: Vec<[u32; 4]> = cpu
            .swept_rects(&glass, &segments)
            .iter()
            .map(|r| [r.x0 as u32, r.y0 as u32, r.x1 as u32, r.y1 as u32])
            .collect();
        // The layout remade only when a stroke starts or ends, as the
        // plugin remakes it; the pass each frame.
        let layout = if TextureLayout::key_of(&glass) == last.key {
            last.clone()
        } else {
            table_writes += 1;
            Arc::new(cpu.layout(&glass))
        };
        let work = run(&mut mask, &kernels, &queue, &layout, TextureLayout::pass_of(&glass), &rects, &texture);
        if !rects.is_empty() {
            frames_with_rects += 1;
            assert_eq!(work.dispatches, 1);
            assert!(
                work.upload_bytes < 8 * 1024,
                "a frame uploads its uniform and at most the chatter cells: {}",
                work.upload_bytes
            );
        }
        last = layout;
    }
    assert!(
        frames_with_rects > 30 && table_writes >= 1,
        "{frames_with_rects} frames wiped, {table_writes} new strokes"
    );
    assert!(first.upload_bytes > 8 * 1024, "the first frame wrote the profiles: {}", first.upload_bytes);
    cpu.recompute_full(&glass);
    let gpu = read_mask(&kernels, &queue, &texture);
    let (e, skipped) = worst(&gpu, |i| cpu.amplitude()[i] as f64, &glass);
    eprintln!("after 40 frames: {e:e}, {skipped} texels at an edge");
    assert!(e < 1e-5, "after 40 frames of swept rectangles: {e:e}");
}

#[test]
fn bad_rectangles_and_too_many_are_handled() {
    let Some((kernels, queue)) = device() else { return };
    let mut mask = GpuResidueMask::new(&kernels);
    let texture = mask_texture(&kernels);
    let glass = WiperSystem::night_after_rain(3);
    let cpu = ResidueTexture::try_new(&glass, W as usize, H as usize).unwrap();
    let layout = Arc::new(cpu.layout(&glass));
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    for bad in [[0, 0, W + 1, H], [5, 5, 5, 9], [0, 7, 3, 2]] {
        let e = mask.encode(&queue, &mut encoder, &layout, None, &[bad], &texture).unwrap_err();
        assert!(e.contains("outside") || e.contains("empty"), "{e}");
    }
    // Twenty small rectangles, evaluated each (the texture's other texels
    // keep their zeros); then more than the pass takes, merged into their
    // bounding rectangle, every texel of which is the layout's.
    let many: Vec<[u32; 4]> = (0..20).map(|k| [10 * k, 3 * k, 10 * k + 4, 3 * k + 5]).collect();
    let work = mask.encode(&queue, &mut encoder, &layout, None, &many, &texture).unwrap();
    assert_eq!(work.dispatches, 1);
    queue.submit([encoder.finish()]);
    let gpu = read_mask(&kernels, &queue, &texture);
    let check = |gpu: &[f32], inside: &dyn Fn(u32, u32) -> bool| {
        let (mut e, mut count) = (0.0f64, 0);
        for y in 0..H {
            for x in 0..W {
                let g = gpu[(y * W + x) as usize] as f64;
                if !inside(x, y) {
                    assert_eq!(g, 0.0, "texel ({x}, {y}) outside every rectangle was written");
                } else if !at_an_edge(&glass, (y * W + x) as usize, 2e-5) {
                    e = e.max((g - layout.amplitude_at(y as usize, x as usize)).abs());
                    count += 1;
                }
            }
        }
        assert!(e < 1e-5, "{count} texels inside: {e:e}");
        count
    };
    let n = check(&gpu, &|x, y| many.iter().any(|r| x >= r[0] && x < r[2] && y >= r[1] && y < r[3]));
    assert_eq!(n, 20 * 20, "every texel of the twenty rectangles");
    let fresh = mask_texture(&kernels);
    let tiny: Vec<[u32; 4]> =
        (0..MAX_MASK_RECTS as u32 + 1).map(|k| [k % 200, k % 61, k % 200 + 1, k % 61 + 1]).collect();
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    mask.encode(&queue, &mut encoder, &layout, None, &tiny, &fresh).unwrap();
    queue.submit([encoder.finish()]);
    let gpu = read_mask(&kernels, &queue, &fresh);
    check(&gpu, &|x, y| x < 200 && y < 61);
}
