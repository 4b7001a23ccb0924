//! The glare atlas and the instanced glare pass (`src/gpu/glare_atlas.rs`,
//! `src/gpu/glare_pass.rs`) against what they must draw, worked out here
//! from the texels alone: a PSF whose samples fall one on each pixel's
//! direction draws each texel's value × its brightness; drawn small it
//! keeps its light; turned, its texture turns; a full page grows without
//! losing what it held. The views are narrow (±0.06°), where the pass's
//! direction cosines and the pixels' tangents agree to 10⁻⁶; the wide
//! angles are `tests/headless_render/glare_radiometry.rs`'s.

use super::convolution::{read_texture, texture};
use super::support::device;
use bevy_windshield_diffraction::gpu::glare_atlas::mip_chain_bytes;
use bevy_windshield_diffraction::gpu::params::{GlareInstance, GlareView};
use bevy_windshield_diffraction::gpu::{GlareAtlas, GlareViewPass};
use bevy_windshield_diffraction::windshield_optics::rng::SplitMix64;
use bevy_windshield_diffraction::windshield_optics::storage::rgba16f_mip_chain;
use half::f16;

/// The views' focal length, in units of the target's half side: the
/// target spans ±1/FOCAL in tangent (±0.057°).
const FOCAL: f32 = 1000.0;

/// A pinhole view of an `n`-pixel square target looking along −z (depth
/// 0.5 everywhere), shifted by half a pixel so that pixel (i, j)'s centre
/// looks along the direction cosines ((i − n/2)·p, (n/2 − j)·p), p =
/// 2/(n·FOCAL): a side-`n` PSF straight ahead with half extent 1/FOCAL
/// puts its sample (column i, row j) on pixel (i, j).
fn narrow_view(max_value: f32, n: usize) -> GlareView {
    let half_pixel = 1.0 / n as f32;
    GlareView {
        clip_from_view: [
            [FOCAL, 0.0, 0.0, 0.0],
            [0.0, FOCAL, 0.0, 0.0],
            [-half_pixel, half_pixel, -0.5, -1.0],
            [0.0, 0.0, 0.0, 0.0],
        ],
        max_value,
        quad_distance_m: 0.12,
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

/// How far a pixel drawn texel for texel may be from `want`, texel `i`'s
/// value (channel `c`) × its brightness in `scaled`: one f16 step of the
/// output (2⁻¹⁰ relative: the conversion may truncate, as lavapipe's
/// does, and γ is 1 − 10⁻⁶ there), the subnormals' step, and a share
/// `LEAK` of its brightest neighbour. The pass finds a pixel's sample from
/// its direction, in f32 from the fragment's interpolated view position:
/// the sample lands a little off the texel's centre, and linear filtering
/// mixes in that share of the neighbours (measured on lavapipe: at most
/// 4·10⁻⁵ of a texel; the bound is 10⁻⁴).
fn texel_tolerance(want: f32, scaled: &[[f32; 3]], i: usize, c: usize, n: usize) -> f32 {
    const LEAK: f32 = 1e-4;
    let (x, y) = ((i % n) as i64, (i / n) as i64);
    let mut brightest = 0.0f32;
    for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)] {
        let (u, v) = (x + dx, y + dy);
        if (0..n as i64).contains(&u) && (0..n as i64).contains(&v) {
            brightest = brightest.max(scaled[(v as usize) * n + u as usize][c]);
        }
    }
    want * 2f32.powi(-10) + 1e-7 + LEAK * brightest
}

/// A side-`side` PSF straight ahead, `size` times the extent that puts one
/// sample on each pixel of a `side`-pixel [`narrow_view`].
fn instance(size: f32, color: [f32; 3], luminance: f32, layer: u32, side: usize) -> GlareInstance {
    GlareInstance {
        direction: [0.0, 0.0, -1.0],
        half_extent: size / FOCAL,
        color,
        luminance,
        axis: [1.0, 0.0],
        layer,
        side: side as u32,
    }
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
    let got = draw(
        &kernels,
        &queue,
        &atlas,
        &narrow_view(16_384.0, n),
        &[(slot.page, instance(1.0, color, luminance, 0, n))],
        n,
    );
    let brightness = luminance * scale;
    let want_level: Vec<[f32; 3]> =
        level0(&chain, n).iter().map(|t| std::array::from_fn(|c| brightness * color[c] * t[c])).collect();
    let mut worst = 0.0f32;
    for (i, (g, want)) in got.iter().zip(&want_level).enumerate() {
        for c in 0..3 {
            let err = (g[c] - want[c]).abs();
            let bound = texel_tolerance(want[c], &want_level, i, c, n);
            assert!(err <= bound, "pixel {i} channel {c}: {} vs {} (bound {bound:e})", g[c], want[c]);
            worst = worst.max(err / bound);
        }
        assert_eq!(g[3], 1.0, "the target's alpha is kept");
    }
    println!("texel-for-pixel: worst error {worst:.2} of its bound");
}

/// Far from its source a PSF's light lands where its direction cosines
/// say and keeps its share: a blob of light 20° right of the source (α =
/// 0.344, a Gaussian of σ = 2 samples on a 64² grid of pitch 1/64) seen
/// through a 90° view comes out with its light-weighted α within 0.05 of a
/// sample of 0.344, and its light (Σ luminance × pixel solid angle) the
/// blob's Σ t · pitch² within 1 % (measured: α to 10⁻⁵, 0.998 of the
/// light). Drawn linearly in the tangent, as the pass once did, the blob
/// sat at α = 0.324 (1.3 samples short) with 0.844 of its light.
///
/// The same through Bevy's own projection (reverse-Z, infinite far plane)
/// with a near plane of 0.5 m, beyond the quads' 0.12 m: the glare is drawn
/// whatever the app's near plane (before, the quads were clipped away).
#[test]
fn light_far_from_the_source_lands_at_its_direction_cosines() {
    // Bevy's `perspective_infinite_reverse_rh`, focal length 1, near 0.5 m.
    let bevy_view = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, -1.0], [0.0, 0.0, 0.5, 0.0]];
    let plain_view = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -0.5, -1.0], [0.0; 4]];
    for (name, clip_from_view) in [("90° view", plain_view), ("Bevy's projection, near 0.5 m", bevy_view)] {
        far_light_lands_at_its_direction_cosines(name, clip_from_view);
    }
}

fn far_light_lands_at_its_direction_cosines(name: &str, clip_from_view: [[f32; 4]; 4]) {
    let Some((kernels, queue)) = device() else { return };
    let (n, target) = (64usize, 256usize);
    let pitch = 1.0 / n as f64;
    let (c0, r0, sigma) = (54.0f64, 32.0f64, 2.0f64);
    let texels: Vec<[f32; 3]> = (0..n * n)
        .map(|i| {
            let (dx, dy) = ((i % n) as f64 - c0, (i / n) as f64 - r0);
            [(-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp() as f32; 3]
        })
        .collect();
    let chain = rgba16f_mip_chain(&texels, n);
    let mut atlas = GlareAtlas::new(kernels.device());
    let (slot, _) = atlas.insert(&queue, n as u32, &chain, 1.0).unwrap();
    // A pinhole of focal length 1 (±45°), the source straight ahead.
    let view = GlareView { clip_from_view, max_value: 16_384.0, quad_distance_m: 0.12, ..Default::default() };
    let glare = GlareInstance {
        direction: [0.0, 0.0, -1.0],
        half_extent: (0.5 * n as f64 * pitch) as f32,
        color: [1.0; 3],
        luminance: 1.0,
        axis: [1.0, 0.0],
        layer: slot.layer,
        side: n as u32,
    };
    let got = draw(&kernels, &queue, &atlas, &view, &[(slot.page, glare)], target);
    let (mut light, mut alpha, mut beta) = (0.0, 0.0, 0.0);
    let side = 2.0 / target as f64;
    for (i, p) in got.iter().enumerate() {
        let (x, y) = ((i % target) as f64 + 0.5, (i / target) as f64 + 0.5);
        let (tx, ty) = (x * side - 1.0, 1.0 - y * side);
        let norm = (1.0 + tx * tx + ty * ty).sqrt();
        let omega = side * side / norm.powi(3);
        let lit = p[0] as f64 * omega;
        light += lit;
        alpha += lit * tx / norm;
        beta += lit * ty / norm;
    }
    let (alpha, beta) = (alpha / light, beta / light);
    let want_alpha = (c0 - n as f64 / 2.0) * pitch;
    let want_light: f64 = texels.iter().map(|t| t[0] as f64).sum::<f64>() * pitch * pitch;
    println!(
        "{name}, 20° from the source: α {alpha:.5} against {want_alpha:.5}, β {beta:.5}; light {:.4} of the blob's",
        light / want_light
    );
    assert!((alpha - want_alpha).abs() <= 0.05 * pitch, "α {alpha} against {want_alpha}");
    assert!(beta.abs() <= 0.05 * pitch, "β {beta}");
    assert!((light / want_light - 1.0).abs() <= 0.01, "light {light} against {want_light}");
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
    let mut small = instance(0.25, [1.0; 3], 1.0, slot.layer, n);
    small.direction = bevy::math::Vec3::new(0.3 / FOCAL, -0.2 / FOCAL, -1.0).normalize().to_array();
    let got = draw(&kernels, &queue, &atlas, &narrow_view(16_384.0, target), &[(slot.page, small)], target);
    let drawn = light(&got) * 16.0;
    assert!((drawn - texel_light).abs() <= 0.02 * texel_light, "light kept: {drawn} vs {texel_light}");
    // The streak lies along the screen's x: nearly all its light in 2 rows.
    let rows: Vec<f64> = (0..target).map(|y| (0..target).map(|x| got[y * target + x][0] as f64).sum()).collect();
    let mut sorted = rows.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    assert!(sorted[0] + sorted[1] >= 0.95 * light(&got), "a horizontal streak: rows {rows:?}");
    // Turned a quarter: the same streak along the screen's y.
    small.axis = [0.0, 1.0];
    let got = draw(&kernels, &queue, &atlas, &narrow_view(16_384.0, target), &[(slot.page, small)], target);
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
    let got = draw(
        &kernels,
        &queue,
        &atlas,
        &narrow_view(1000.0, n),
        &[(slot.page, instance(1.0, [2.0, 1.0, 0.5], 1e30, 0, n))],
        n,
    );
    for p in &got {
        // On the limit, or the f16 step below it (γ = 1 − 10⁻⁶ there; the
        // conversion may truncate).
        for (got, limit) in [(p[0], 1000.0), (p[1], 500.0), (p[2], 250.0)] {
            assert!(got <= limit && got >= limit * (1.0 - 2f32.powi(-10)), "{p:?}");
        }
    }
    let got = draw(
        &kernels,
        &queue,
        &atlas,
        &narrow_view(1000.0, n),
        &[(slot.page, instance(1.0, [1.0; 3], f32::NAN, 0, n))],
        n,
    );
    assert!(got.iter().all(|p| p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0), "NaN light adds nothing");
    // A PSF wider than the hemisphere (half extent 2 in direction cosines),
    // its source 80° off the view axis: the quad stays finite, and what is
    // drawn is finite and no brighter than the limit.
    let wide =
        GlareInstance { direction: [0.985, 0.0, -0.174], half_extent: 2.0, ..instance(1.0, [1.0; 3], 1.0, 0, n) };
    let view = GlareView {
        clip_from_view: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -0.5, -1.0], [0.0; 4]],
        max_value: 1000.0,
        quad_distance_m: 0.12,
        ..Default::default()
    };
    let got = draw(&kernels, &queue, &atlas, &view, &[(slot.page, wide)], n);
    assert!(got.iter().all(|p| p[..3].iter().all(|v| v.is_finite() && (0.0..=1000.0).contains(v))), "{got:?}");
    assert!(got.iter().any(|p| p[0] > 0.0), "the part of its glare in view is drawn");
    // A frame that changes nothing writes nothing; a changed instance writes
    // the instances alone.
    let mut pass = GlareViewPass::new(&kernels, wgpu::TextureFormat::Rgba16Float).unwrap();
    let one = [(slot.page, instance(1.0, [1.0; 3], 2.0, 0, n))];
    assert_eq!(pass.prepare(&queue, &atlas, &narrow_view(1000.0, n), &one).upload_bytes, 48 + 80);
    assert_eq!(pass.prepare(&queue, &atlas, &narrow_view(1000.0, n), &one).upload_bytes, 0);
    let brighter = [(slot.page, instance(1.0, [1.0; 3], 3.0, 0, n))];
    assert_eq!(pass.prepare(&queue, &atlas, &narrow_view(1000.0, n), &brighter).upload_bytes, 48);
    assert_eq!((pass.instance_count(), pass.draw_count()), (1, 1));
    assert_eq!(pass.prepare(&queue, &atlas, &narrow_view(1000.0, n), &[]).upload_bytes, 0);
    assert_eq!((pass.instance_count(), pass.draw_count()), (0, 0), "nothing to draw: no pass");
    // An instance of a page the atlas lacks is dropped, and nothing is drawn.
    let got = draw(&kernels, &queue, &atlas, &narrow_view(1000.0, n), &[(5, instance(1.0, [1.0; 3], 1.0, 0, n))], n);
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
            &narrow_view(16_384.0, n),
            &[(slot.page, instance(1.0, [1.0; 3], 1.0, slot.layer, n))],
            n,
        );
        let want: Vec<[f32; 3]> = level0(&chains[k], n).iter().map(|t| t.map(|v| (1.0 + k as f32) * v)).collect();
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            let bound = texel_tolerance(w[1], &want, i, 1, n);
            assert!((g[1] - w[1]).abs() <= bound, "slot {k}, pixel {i}: {} vs {}", g[1], w[1]);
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
