//! The glare bake on the GPU (`src/gpu/glare_bake.rs`) against the
//! drawn glare's definition, computed here on the CPU in f64 and rounded
//! once through the optics crate's f16 mip chain: the core left out, a
//! single window's radial cos² taper, the samples over the brightest
//! sample outside the core, every level the 2×2 mean of the one above; the
//! slot's scale the peak × the caller's factor.

use super::support::device;
use bevy_windshield_diffraction::gpu::{AtlasSlot, BakeJob, GlareAtlas, GlareBaker, GpuKernels, ParamStage};
use bevy_windshield_diffraction::windshield_optics::rng::SplitMix64;
use bevy_windshield_diffraction::windshield_optics::storage::rgba16f_mip_chain;
use half::f16;
use wgpu::util::DeviceExt;

/// A PSF-like intensity: a streak through the centre, a halo and noise,
/// from about 1e-7 to 1e3 (any scale: the bake normalises it).
fn intensity(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed);
    let c = (n / 2) as f64;
    (0..n * n)
        .map(|i| {
            let (x, y) = ((i % n) as f64 - c, (i / n) as f64 - c);
            let along = 0.8 * x + 0.6 * y;
            let across = -0.6 * x + 0.8 * y;
            let r2 = x * x + y * y;
            let streak = 1e3 * (-across * across / 2.0).exp() / (1.0 + along.abs());
            let halo = 10.0 / (1.0 + r2);
            (streak + halo + 1e-7 * (1.0 + rng.next_f64())) as f32
        })
        .collect()
}

/// The drawn glare by its definition: texels (level 0, f32 from f64) and
/// the peak; `v` holds `channels` values a sample (1: grey, 3: RGB).
fn reference(v: &[f32], n: usize, k: usize, taper: bool, channels: usize) -> (Vec<[f32; 3]>, f64) {
    let c = n / 2;
    let core = |i: usize| (i / n).abs_diff(c) <= k && (i % n).abs_diff(c) <= k;
    let value = |i: usize, ch: usize| v[i * channels + if channels == 3 { ch } else { 0 }].max(0.0) as f64;
    let peak = (0..n * n)
        .filter(|i| !core(*i))
        .flat_map(|i| (0..3).map(move |ch| (i, ch)))
        .map(|(i, ch)| value(i, ch))
        .fold(0.0, f64::max);
    let t = |i: usize| if taper { super::support::window_taper(i, n) } else { 1.0 };
    let level = (0..n * n)
        .map(|i| if core(i) { [0.0; 3] } else { std::array::from_fn(|ch| (value(i, ch) * t(i) / peak) as f32) })
        .collect();
    (level, peak)
}

/// Every mip level of `slot` as f32 (red, green, blue) and the slot's scale.
fn read_slot(kernels: &GpuKernels, queue: &wgpu::Queue, atlas: &GlareAtlas, slot: AtlasSlot) -> (Vec<[f32; 3]>, f32) {
    let device = kernels.device();
    let texture = atlas.texture(slot.page).unwrap();
    let n = atlas.side(slot.page).unwrap();
    let mut out = Vec::new();
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut reads = Vec::new();
    for level in 0..=n.trailing_zeros() {
        let s = n >> level;
        let row = (8 * s).next_multiple_of(256);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (row * s) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: level,
                origin: wgpu::Origin3d { x: 0, y: 0, z: slot.layer },
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: None },
            },
            wgpu::Extent3d { width: s, height: s, depth_or_array_layers: 1 },
        );
        reads.push((buffer, s, row));
    }
    let (_, scales, _) = atlas.page(slot.page).unwrap();
    let scale_read = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 4,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_buffer_to_buffer(scales, 4 * slot.layer as u64, &scale_read, 0, 4);
    queue.submit([encoder.finish()]);
    for (b, _, _) in &reads {
        b.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    }
    scale_read.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    for (b, s, row) in &reads {
        let data = b.slice(..).get_mapped_range().to_vec();
        for y in 0..*s as usize {
            for x in 0..*s as usize {
                let o = y * *row as usize + 8 * x;
                out.push(std::array::from_fn(|c| f16::from_le_bytes([data[o + 2 * c], data[o + 2 * c + 1]]).to_f32()));
            }
        }
    }
    let scale = f32::from_le_bytes(scale_read.slice(..).get_mapped_range()[..4].try_into().unwrap());
    (out, scale)
}

fn bake(
    kernels: &GpuKernels,
    queue: &wgpu::Queue,
    atlas: &mut GlareAtlas,
    psfs: &[(&[f32], usize, u32, bool, f32, u32)],
) -> Vec<AtlasSlot> {
    let device = kernels.device();
    // All PSFs in one buffer, one after another (as a batch's are).
    let all: Vec<f32> = psfs.iter().flat_map(|p| p.0.iter().copied()).collect();
    let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("test:intensity"),
        contents: bytemuck::cast_slice(&all),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let mut slots = Vec::new();
    let mut jobs = Vec::new();
    let mut offset = 0u32;
    for (v, n, k, taper, factor, channels) in psfs {
        // Filled with zeros first, then baked over on the GPU.
        let zeros = rgba16f_mip_chain(&vec![[0.0; 3]; n * n], *n);
        let (slot, _) = atlas.insert(queue, *n as u32, &zeros, 0.0).unwrap();
        slots.push(slot);
        jobs.push(BakeJob {
            intensity: &buffer,
            offset,
            n: *n as u32,
            channels: *channels,
            core_half_width: *k,
            taper: *taper,
            scale_per_peak: *factor,
            slot,
        });
        offset += v.len() as u32;
    }
    let mut baker = GlareBaker::new(kernels);
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut stage = ParamStage::new(kernels);
    let work = baker.encode(&mut stage, &mut encoder, atlas, &jobs).unwrap();
    stage.submit(queue, [encoder.finish()]);
    // Neighbours of one side and channel count (in one buffer and page)
    // are baked by the same passes. Per group (every side here ≥ 16): the
    // peak pass and level 0 (one set of parameters), of the m levels above
    // the 16² one a pass each four and a pass each level left over, one for
    // the last four; and 32 bytes a PSF.
    let mut sides: Vec<u32> = Vec::new();
    for (i, p) in psfs.iter().enumerate() {
        if i == 0 || (p.1, p.5) != (psfs[i - 1].1, psfs[i - 1].5) {
            sides.push(p.1 as u32);
        }
    }
    let per_level: u32 = sides.iter().map(|n| n.trailing_zeros() - 4).map(|m| m / 4 + m % 4).sum();
    let groups = sides.len() as u32;
    assert_eq!(work.readbacks, 0);
    assert_eq!(work.dispatches, 2 * groups + per_level + groups, "peak, level 0, the levels to 16², the tail");
    assert_eq!(
        work.upload_bytes,
        256 * (groups + per_level + groups) as u64 + 32 * psfs.len() as u64,
        "the passes' parameters and the PSFs' alone"
    );
    slots
}

#[test]
fn baked_slots_match_the_drawn_glare_definition() {
    let Some((kernels, queue)) = device() else { return };
    let mut atlas = GlareAtlas::new(kernels.device());
    // A colour PSF: three differently shaped channels, one of them
    // negative in places (out of the Rec.709 gamut), as linear RGB is.
    let rgb = |n: usize| -> Vec<f32> {
        let (a, b, c) = (intensity(n, 5), intensity(n, 6), intensity(n, 7));
        (0..n * n).flat_map(|i| [a[i], 0.5 * b[(i * 7) % (n * n)], c[i] - 0.2 * a[i]]).collect()
    };
    let cases: Vec<(Vec<f32>, usize, u32, bool, f32, u32)> = vec![
        (intensity(64, 1), 64, 2, true, 0.5, 1),
        // Two more of that side: one group's passes, each with its own core,
        // taper and scale.
        (intensity(64, 11), 64, 0, false, 2.0, 1),
        (intensity(64, 12), 64, 1, true, 0.25, 1),
        (intensity(256, 2), 256, 2, true, 1e-6, 1),
        (intensity(128, 3), 128, 0, false, 3.0, 1),
        // Four levels in one pass, then one alone, then the tail's four.
        (intensity(512, 8), 512, 0, false, 1.5, 1),
        // The tail's four levels straight from level 0.
        (intensity(16, 4), 16, 2, true, 1.0, 1),
        (rgb(256), 256, 0, false, 2.0, 3),
        (rgb(16), 16, 2, true, 1.0, 3),
    ];
    let psfs: Vec<(&[f32], usize, u32, bool, f32, u32)> =
        cases.iter().map(|(v, n, k, t, f, ch)| (v.as_slice(), *n, *k, *t, *f, *ch)).collect();
    let slots = bake(&kernels, &queue, &mut atlas, &psfs);
    for ((v, n, k, taper, factor, channels), slot) in cases.iter().zip(&slots) {
        check_slot(&kernels, &queue, &atlas, *slot, (v, *n, *k, *taper, *factor, *channels));
    }
}

/// Asserts that `slot` holds `psf` (samples, side, core half-width, taper,
/// scale factor, channels) as the drawn glare's definition bakes it: its
/// f16 mip chain within two f16 steps, its scale within 1e-6.
fn check_slot(
    kernels: &GpuKernels,
    queue: &wgpu::Queue,
    atlas: &GlareAtlas,
    slot: AtlasSlot,
    (v, n, k, taper, factor, channels): (&[f32], usize, u32, bool, f32, u32),
) {
    let (got, scale) = read_slot(kernels, queue, atlas, slot);
    let (level0, peak) = reference(v, n, k as usize, taper, channels as usize);
    let chain = rgba16f_mip_chain(&level0, n);
    let want: Vec<[f32; 3]> = (0..chain.len() / 8)
        .map(|i| std::array::from_fn(|c| f16::from_le_bytes([chain[8 * i + 2 * c], chain[8 * i + 2 * c + 1]]).to_f32()))
        .collect();
    assert_eq!(got.len(), want.len());
    let (got, want): (Vec<f32>, Vec<f32>) =
        got.iter().flatten().zip(want.iter().flatten()).map(|(g, w)| (*g, *w)).unzip();
    // Two f16 steps (the GPU's f32 division and sqrt round differently
    // from the CPU's, and its f16 store may too), and WGSL's cos is
    // allowed 2^-11 absolute: in the taper's ring that is 2^-11 of the
    // untapered texel (at most 1).
    let mut worst = 0.0f32;
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        let bound = w.abs() * 2f32.powi(-10) + if taper { 2f32.powi(-11) } else { 0.0 } + 2f32.powi(-24);
        assert!((g - w).abs() <= bound, "n {n}, {channels} channels, texel {} channel {}: {g} vs {w}", i / 3, i % 3);
        worst = worst.max((g - w).abs() / w.abs().max(1e-3));
    }
    let want_scale = (peak * factor as f64) as f32;
    assert!((scale - want_scale).abs() <= want_scale * 1e-6, "n {n}: scale {scale} vs {want_scale}");
    println!("n {n}, {channels} channels: worst texel error {worst:.2e} (relative, above 1e-3), scale {scale:.4e}");
}

#[test]
fn a_non_finite_psf_bakes_to_nothing_and_bad_jobs_are_refused() {
    let Some((kernels, queue)) = device() else { return };
    let mut atlas = GlareAtlas::new(kernels.device());
    let mut v = intensity(32, 9);
    v[100] = f32::NAN;
    let slots = bake(&kernels, &queue, &mut atlas, &[(&v, 32, 2, true, 1.0, 1)]);
    let (got, scale) = read_slot(&kernels, &queue, &atlas, slots[0]);
    assert_eq!(scale, 0.0, "a NaN PSF draws nothing");
    assert!(got.iter().flatten().all(|t| t.is_finite()), "no non-finite texel reaches the atlas");
    // Refusals, before anything is recorded.
    let device = kernels.device();
    let small = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 4 * 32 * 32,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let job = BakeJob {
        intensity: &small,
        offset: 0,
        n: 32,
        channels: 1,
        core_half_width: 2,
        taper: true,
        scale_per_peak: 1.0,
        slot: slots[0],
    };
    let mut baker = GlareBaker::new(&kernels);
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut stage = ParamStage::new(&kernels);
    let e = baker.encode(&mut stage, &mut encoder, &atlas, &[BakeJob { offset: 1, ..job }]).unwrap_err();
    assert!(e.contains("overrun"), "{e}");
    let e = baker.encode(&mut stage, &mut encoder, &atlas, &[BakeJob { n: 16, ..job }]).unwrap_err();
    assert!(e.contains("n = 16") && e.contains("side 32"), "{e}");
    let e = baker.encode(&mut stage, &mut encoder, &atlas, &[BakeJob { scale_per_peak: f32::NAN, ..job }]).unwrap_err();
    assert!(e.contains("scale_per_peak"), "{e}");
    let e = baker.encode(&mut stage, &mut encoder, &atlas, &[BakeJob { channels: 2, ..job }]).unwrap_err();
    assert!(e.contains("channels = 2"), "{e}");
    let e = baker.encode(&mut stage, &mut encoder, &atlas, &[BakeJob { channels: 3, ..job }]).unwrap_err();
    assert!(e.contains("overrun"), "three values a sample need three times the buffer: {e}");
    assert!(baker.encode(&mut stage, &mut encoder, &atlas, &[job]).is_ok());
}

/// The plugin's multi-scale path: one baker, one job an encode, every PSF
/// read from the same buffer (rewritten before each bake by a copy in the
/// same encoder), all in one encoder and one submission, the bind groups
/// made for the first bake and reused for the rest; then the page grows (a
/// new texture, new groups) and a fourth PSF is baked into it. Each slot
/// holds its own PSF, the first three also after the page's copy.
#[test]
fn one_baker_reused_bake_by_bake_puts_each_psf_in_its_own_slot() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let mut atlas = GlareAtlas::new(device);
    let n = 64usize;
    let psfs: Vec<Vec<f32>> = (0..4).map(|i| intensity(n, 20 + i)).collect();
    let sources: Vec<wgpu::Buffer> = psfs
        .iter()
        .map(|v| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("test:source"),
                contents: bytemuck::cast_slice(v),
                usage: wgpu::BufferUsages::COPY_SRC,
            })
        })
        .collect();
    let shared = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test:shared_intensity"),
        size: (n * n * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut baker = GlareBaker::new(&kernels);
    let mut bake_into =
        |atlas: &GlareAtlas, stage: &mut ParamStage, encoder: &mut wgpu::CommandEncoder, i: usize, slot| {
            encoder.copy_buffer_to_buffer(&sources[i], 0, &shared, 0, (n * n * 4) as u64);
            let job = BakeJob {
                intensity: &shared,
                offset: 0,
                n: n as u32,
                channels: 1,
                core_half_width: 2,
                taper: true,
                scale_per_peak: 1.0 + i as f32,
                slot,
            };
            baker.encode(stage, encoder, atlas, &[job]).expect("records");
        };
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut slots = Vec::new();
    for i in 0..3 {
        let slot = atlas.reserve(&queue, n as u32).expect("a slot");
        bake_into(&atlas, &mut stage, &mut encoder, i, slot);
        slots.push(slot);
    }
    stage.submit(&queue, [encoder.finish()]);
    // Fill the page until it grows (a copy into a new texture), then bake
    // the fourth PSF into the grown page.
    let capacity = atlas.capacity();
    let mut filler = Vec::new();
    while atlas.capacity() == capacity {
        filler.push(atlas.reserve(&queue, n as u32).expect("a slot"));
    }
    let slot = filler.pop().expect("reserved");
    let mut encoder = device.create_command_encoder(&Default::default());
    bake_into(&atlas, &mut stage, &mut encoder, 3, slot);
    stage.submit(&queue, [encoder.finish()]);
    slots.push(slot);
    for (i, slot) in slots.iter().enumerate() {
        check_slot(&kernels, &queue, &atlas, *slot, (&psfs[i], n, 2, true, 1.0 + i as f32, 1));
    }
}

/// A frame's batch of 16 sources baked in one call, then again into the
/// same slots (the next frame's new PSFs of the same sources): one group's
/// passes bake all 16 (5 dispatches and bind groups at 64²: the peak,
/// level 0, two mip levels, the tail), the second bake makes no bind
/// group, and each slot holds its second PSF.
#[test]
fn a_batch_of_sixteen_baked_again_makes_no_new_bind_groups() {
    let Some((kernels, queue)) = device() else { return };
    let device = kernels.device();
    let mut atlas = GlareAtlas::new(device);
    let (n, count) = (64usize, 16usize);
    let slots: Vec<AtlasSlot> = (0..count).map(|_| atlas.reserve(&queue, n as u32).expect("a slot")).collect();
    let mut baker = GlareBaker::new(&kernels);
    let mut stage = ParamStage::new(&kernels);
    // One buffer for both rounds, as a batch's output buffer is kept.
    let samples = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test:batch_intensity"),
        size: (count * n * n * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut made = Vec::new();
    for round in 0..2u64 {
        let psfs: Vec<f32> = (0..count as u64).flat_map(|i| intensity(n, 100 * round + i)).collect();
        queue.write_buffer(&samples, 0, bytemuck::cast_slice(&psfs));
        let jobs: Vec<BakeJob> = slots
            .iter()
            .enumerate()
            .map(|(i, &slot)| BakeJob {
                intensity: &samples,
                offset: (i * n * n) as u32,
                n: n as u32,
                channels: 1,
                core_half_width: 2,
                taper: true,
                scale_per_peak: 1.0,
                slot,
            })
            .collect();
        let mut encoder = device.create_command_encoder(&Default::default());
        let work = baker.encode(&mut stage, &mut encoder, &atlas, &jobs).expect("records");
        assert_eq!(work.dispatches, 5, "one group's passes for the 16");
        stage.submit(&queue, [encoder.finish()]);
        made.push(baker.bind_groups_made());
        for (i, slot) in slots.iter().enumerate() {
            let psf = &psfs[i * n * n..(i + 1) * n * n];
            check_slot(&kernels, &queue, &atlas, *slot, (psf, n, 2, true, 1.0, 1));
        }
    }
    assert_eq!(made[0], 5, "the first bake makes one group's bind groups: {made:?}");
    assert_eq!(made[1], made[0], "the second bake reuses every group: {made:?}");
}
