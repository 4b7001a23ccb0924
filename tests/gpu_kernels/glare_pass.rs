//! The glare atlas and the instanced glare pass (`src/gpu/glare_atlas.rs`,
//! `src/gpu/glare_pass.rs`) against what they must draw, worked out here
//! from the texels alone: a quad that covers the target texel for pixel
//! draws each texel's value × its brightness; a quad drawn small keeps its
//! light; a turned quad turns its texture; a full page grows without
//! losing what it held.

use super::convolution::{read_texture, texture};
use super::support::device;
use bevy_windshield_diffraction::gpu::glare_atlas::mip_chain_bytes;
use bevy_windshield_diffraction::gpu::params::{GlareInstance, GlareView};
use bevy_windshield_diffraction::gpu::{GlareAtlas, GlareViewPass};
use bevy_windshield_diffraction::windshield_optics::rng::SplitMix64;
use bevy_windshield_diffraction::windshield_optics::storage::rgba16f_mip_chain;
use half::f16;

/// A view whose clip space is view x and y (depth 0.5): a quad centred at
/// the origin with half side 1 covers the target exactly.
fn flat_view(max_value: f32) -> GlareView {
    GlareView {
        clip_from_view: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0; 4], [0.0, 0.0, 0.5, 1.0]],
        max_value,
        ..Default::default()
    }
}

/// A side-`n` PSF texture: random texels from 1e-5 to 1 with a peak of 1,
/// each channel its own (as a spectral PSF is).
fn psf_texels(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix64::new(seed);
    let mut t: Vec<[f32; 3]> =
        (0..n * n).map(|_| std::array::from_fn(|_| 10f64.powf(-5.0 * rng.next_f64()) as f32)).collect();
    t[n + 1] = [1.0; 3];
    t
}

/// Level 0 of a mip chain as f32 RGB (what the GPU samples at LOD 0).
fn level0(chain: &[u8], n: usize) -> Vec<[f32; 3]> {
    (0..n * n)
        .map(|i| std::array::from_fn(|c| f16::from_le_bytes([chain[8 * i + 2 * c], chain[8 * i + 2 * c + 1]]).to_f32()))
        .collect()
}

fn instance(half_side: f32, color: [f32; 3], luminance: f32, layer: u32) -> GlareInstance {
    GlareInstance { centre: [0.0, 0.0, -1.0], half_side, color, luminance, axis: [1.0, 0.0], layer, _pad0: 0 }
}

/// Draws `instances` into a fresh black n×n Rgba16Float target.
fn draw(
    kernels: &bevy_windshield_diffraction::gpu::GpuKernels,
    queue: &wgpu::Queue,
    atlas: &GlareAtlas,
    view: &GlareView,
    instances: &[(usize, GlareInstance)],
    n: usize,
) -> Vec<[f32; 4]> {
    let device = kernels.device();
    let target = texture(device, queue, n, n, &vec![[f16::ZERO, f16::ZERO, f16::ZERO, f16::ONE]; n * n]);
    let mut pass = GlareViewPass::new(kernels, wgpu::TextureFormat::Rgba16Float).unwrap();
    let work = pass.prepare(queue, atlas, view, instances);
    assert_eq!(work.readbacks, 0);
    assert_eq!(work.dispatches, 0);
    let drawn = instances.iter().filter(|(p, _)| atlas.page(*p).is_some()).count();
    assert_eq!(work.upload_bytes, if drawn == 0 { 0 } else { 48 * drawn as u64 + 80 }, "the frame's only upload");
    let mut encoder = device.create_command_encoder(&Default::default());
    pass.encode(&mut encoder, &target.create_view(&Default::default()), None, None);
    queue.submit([encoder.finish()]);
    read_texture(device, queue, &target)
}

#[test]
fn a_quad_texel_for_pixel_draws_each_texel_times_its_brightness() {
    let Some((kernels, queue)) = device() else { return };
    let n = 64;
    let texels = psf_texels(n, 7);
    let chain = rgba16f_mip_chain(&texels, n);
    let mut atlas = GlareAtlas::new(kernels.device());
    let scale = 2.5e-3;
    let (slot, work) = atlas.insert(&queue, n as u32, &chain, scale).unwrap();
    assert_eq!(work.upload_bytes, mip_chain_bytes(n as u32) + 4);
    assert_eq!((slot.layer, atlas.occupied()), (0, 1));
    let (color, luminance) = ([1.2, 0.9, 0.4], 300.0);
    let got =
        draw(&kernels, &queue, &atlas, &flat_view(16_384.0), &[(slot.page, instance(1.0, color, luminance, 0))], n);
    let want_level = level0(&chain, n);
    let brightness = luminance * scale;
    let mut worst = 0.0f32;
    for (i, (g, t)) in got.iter().zip(&want_level).enumerate() {
        for c in 0..3 {
            let want = brightness * color[c] * t[c];
            // f16 output: half an ulp (2^-11 relative) and the subnormals' step.
            let err = (g[c] - want).abs();
            assert!(err <= want * 1e-3 + 1e-7, "pixel {i} channel {c}: {} vs {want}", g[c]);
            worst = worst.max(err / want.max(1e-7));
        }
        assert_eq!(g[3], 1.0, "the target's alpha is kept");
    }
    println!("texel-for-pixel: worst relative error {worst:.2e}");
}

#[test]
fn a_quad_drawn_small_keeps_its_light_and_a_turned_quad_turns_its_texture() {
    let Some((kernels, queue)) = device() else { return };
    let (n, target) = (64, 64);
    // A horizontal streak along texture row 32, 1 texel thick.
    let mut texels = vec![[0.0f32; 3]; n * n];
    for x in 4..60 {
        texels[32 * n + x] = [1.0, 0.5, 0.25];
    }
    let chain = rgba16f_mip_chain(&texels, n);
    let mut atlas = GlareAtlas::new(kernels.device());
    let (slot, _) = atlas.insert(&queue, n as u32, &chain, 1.0).unwrap();
    let light = |px: &[[f32; 4]]| px.iter().map(|p| p[0] as f64).sum::<f64>();
    let texel_light: f64 = texels.iter().map(|t| t[0] as f64).sum();
    // A quarter the side: 16 pixels for 64 texels, sampled from level 2 (4×4
    // means), at an off-centre spot: each pixel is 16 texels' worth.
    let mut small = instance(0.25, [1.0; 3], 1.0, slot.layer);
    small.centre = [0.3, -0.2, -1.0];
    let got = draw(&kernels, &queue, &atlas, &flat_view(16_384.0), &[(slot.page, small)], target);
    let drawn = light(&got) * 16.0;
    assert!((drawn - texel_light).abs() <= 0.02 * texel_light, "light kept: {drawn} vs {texel_light}");
    // The streak lies along the screen's x: nearly all its light in 2 rows.
    let rows: Vec<f64> = (0..target).map(|y| (0..target).map(|x| got[y * target + x][0] as f64).sum()).collect();
    let mut sorted = rows.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    assert!(sorted[0] + sorted[1] >= 0.95 * light(&got), "a horizontal streak: rows {rows:?}");
    // Turned a quarter: the same streak along the screen's y.
    small.axis = [0.0, 1.0];
    let got = draw(&kernels, &queue, &atlas, &flat_view(16_384.0), &[(slot.page, small)], target);
    let cols: Vec<f64> = (0..target).map(|x| (0..target).map(|y| got[y * target + x][0] as f64).sum()).collect();
    let mut sorted = cols.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    assert!(sorted[0] + sorted[1] >= 0.95 * light(&got), "a vertical streak: columns {cols:?}");
    let turned = light(&got) * 16.0;
    assert!((turned - texel_light).abs() <= 0.02 * texel_light, "light kept turned: {turned} vs {texel_light}");
}

#[test]
fn brightness_is_clamped_and_non_finite_light_draws_nothing() {
    let Some((kernels, queue)) = device() else { return };
    let n = 16;
    let chain = rgba16f_mip_chain(&vec![[1.0f32; 3]; n * n], n);
    let mut atlas = GlareAtlas::new(kernels.device());
    let (slot, _) = atlas.insert(&queue, n as u32, &chain, 1.0).unwrap();
    // Far over the limit: the brightest channel lands on it exactly.
    let got =
        draw(&kernels, &queue, &atlas, &flat_view(1000.0), &[(slot.page, instance(1.0, [2.0, 1.0, 0.5], 1e30, 0))], n);
    for p in &got {
        assert_eq!((p[0], p[1], p[2]), (1000.0, 500.0, 250.0));
    }
    let got =
        draw(&kernels, &queue, &atlas, &flat_view(1000.0), &[(slot.page, instance(1.0, [1.0; 3], f32::NAN, 0))], n);
    assert!(got.iter().all(|p| p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0), "NaN light adds nothing");
    // A frame that changes nothing writes nothing; a changed instance writes
    // the instances alone.
    let mut pass = GlareViewPass::new(&kernels, wgpu::TextureFormat::Rgba16Float).unwrap();
    let one = [(slot.page, instance(1.0, [1.0; 3], 2.0, 0))];
    assert_eq!(pass.prepare(&queue, &atlas, &flat_view(1000.0), &one).upload_bytes, 48 + 80);
    assert_eq!(pass.prepare(&queue, &atlas, &flat_view(1000.0), &one).upload_bytes, 0);
    let brighter = [(slot.page, instance(1.0, [1.0; 3], 3.0, 0))];
    assert_eq!(pass.prepare(&queue, &atlas, &flat_view(1000.0), &brighter).upload_bytes, 48);
    assert_eq!((pass.instance_count(), pass.draw_count()), (1, 1));
    assert_eq!(pass.prepare(&queue, &atlas, &flat_view(1000.0), &[]).upload_bytes, 0);
    assert_eq!((pass.instance_count(), pass.draw_count()), (0, 0), "nothing to draw: no pass");
    // An instance of a page the atlas lacks is dropped, and nothing is drawn.
    let got = draw(&kernels, &queue, &atlas, &flat_view(1000.0), &[(5, instance(1.0, [1.0; 3], 1.0, 0))], n);
    assert!(got.iter().all(|p| p[0] == 0.0));
}

#[test]
fn pages_grow_on_the_gpu_and_slots_are_recycled() {
    let Some((kernels, queue)) = device() else { return };
    let n = 32;
    let mut atlas = GlareAtlas::new(kernels.device());
    let chains: Vec<Vec<u8>> = (0..6).map(|k| rgba16f_mip_chain(&psf_texels(n, 100 + k), n)).collect();
    let mut slots = Vec::new();
    for (k, chain) in chains.iter().enumerate() {
        let (slot, work) = atlas.insert(&queue, n as u32, chain, 1.0 + k as f32).unwrap();
        // Growth copies on the GPU: the upload is the new PSF alone.
        assert_eq!(work.upload_bytes, mip_chain_bytes(n as u32) + 4);
        slots.push(slot);
    }
    assert_eq!(slots.iter().map(|s| s.layer).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4, 5]);
    assert_eq!((atlas.occupied(), atlas.capacity()), (6, 8));
    // Every slot, the ones made before the page grew too, draws its own
    // texels and its own scale.
    for (k, slot) in slots.iter().enumerate() {
        let got = draw(
            &kernels,
            &queue,
            &atlas,
            &flat_view(16_384.0),
            &[(slot.page, instance(1.0, [1.0; 3], 1.0, slot.layer))],
            n,
        );
        let want = level0(&chains[k], n);
        for (g, t) in got.iter().zip(&want) {
            let w = (1.0 + k as f32) * t[1];
            assert!((g[1] - w).abs() <= w * 1e-3 + 1e-7, "slot {k}: {} vs {w}", g[1]);
        }
    }
    // Freed slots are handed out again, lowest first; a second free is ignored.
    atlas.remove(slots[4]);
    atlas.remove(slots[1]);
    atlas.remove(slots[1]);
    assert_eq!(atlas.occupied(), 4);
    let (again, _) = atlas.insert(&queue, n as u32, &chains[0], 1.0).unwrap();
    assert_eq!(again.layer, 1);
    // Another side gets a page of its own.
    let other = atlas.insert(&queue, 8, &rgba16f_mip_chain(&vec![[1.0; 3]; 64], 8), 1.0).unwrap().0;
    assert_ne!(other.page, again.page);
    assert_eq!(atlas.side(other.page), Some(8));
}

#[test]
fn bad_slots_are_refused_by_name() {
    let Some((kernels, queue)) = device() else { return };
    let mut atlas = GlareAtlas::new(kernels.device());
    let chain = rgba16f_mip_chain(&vec![[1.0; 3]; 64], 8);
    let e = atlas.insert(&queue, 12, &chain, 1.0).unwrap_err();
    assert!(e.contains("side 12") && e.contains("power of two"), "{e}");
    let e = atlas.insert(&queue, 8, &chain[..100], 1.0).unwrap_err();
    assert!(e.contains("100 bytes") && e.contains(&mip_chain_bytes(8).to_string()), "{e}");
    for bad in [f32::NAN, -1.0, f32::INFINITY] {
        let e = atlas.insert(&queue, 8, &chain, bad).unwrap_err();
        assert!(e.contains("scale"), "{e}");
    }
    assert_eq!((atlas.occupied(), atlas.capacity()), (0, 0), "nothing was allocated");
}
