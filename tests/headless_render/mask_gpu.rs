//! The mask made on the GPU (`MaskCompute::Gpu`): while the blade wipes, no
//! texel crosses the bus and the CPU evaluates none (the frame uploads its
//! uniform and, when a stroke starts or ends, the chatter cells); once the
//! blade parks, the texture read back from the GPU is the optics crate's
//! CPU texture of the same wiper state, evaluated afresh, and stays so when
//! the app changes the image (Bevy then uploads its stale data and
//! the GPU evaluates the whole mask again). Back on the CPU,
//! the main world's mask is evaluated whole once and copied, and the GPU's
//! texture is the main world's again, texel for texel.

use bevy::prelude::*;
use bevy::render::gpu_readback::{Readback, ReadbackComplete};
use bevy_windshield_diffraction::WindshieldResidue;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use std::sync::{Arc, Mutex};
use windshield_optics::wiper::texture::ResidueTexture;

const MASK: UVec2 = UVec2::new(256, 128);

/// A `w`×`h` app whose camera's `MASK`-sized mask the GPU makes, the
/// driver's blade wiping fast.
fn gpu_mask_camera(w: u32, h: u32) -> (HeadlessRenderer, Entity) {
    super::support::wiping_camera(w, h, Windshield { mask_size: MASK, mask_compute: MaskCompute::Gpu, ..default() })
}

/// `cam`'s wiper state and the optics crate's CPU texture of it, evaluated
/// afresh: the reference.
fn cpu_reference(r: &HeadlessRenderer, cam: Entity) -> (windshield_optics::wiper::WiperSystem, ResidueTexture) {
    let wipers = r.world().get::<WindshieldResidue>(cam).unwrap().wipers().clone();
    let want = ResidueTexture::try_new(&wipers, MASK.x as usize, MASK.y as usize).unwrap();
    (wipers, want)
}

/// The mask's texture, read back from the GPU.
fn gpu_texels(r: &mut HeadlessRenderer, cam: Entity) -> Vec<f32> {
    let got: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
    let sink = got.clone();
    let image = r.world().get::<WindshieldMask>(cam).unwrap().image.clone();
    let reader = r
        .world_mut()
        .spawn(Readback::texture(image))
        .observe(move |done: On<ReadbackComplete>| {
            *sink.lock().unwrap() = Some(done.data.clone());
        })
        .id();
    for _ in 0..10 {
        r.step().unwrap();
        if got.lock().unwrap().is_some() {
            break;
        }
    }
    r.world_mut().despawn(reader);
    let bytes = got.lock().unwrap().take().expect("the mask texture was read back");
    bytes.chunks(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
}

#[test]
fn the_mask_made_on_the_gpu_follows_the_wipers_with_no_texel_uploaded() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (mut r, cam) = gpu_mask_camera(160, 90);
    r.step().unwrap();
    let initial = super::support::mask_data(&r, cam);
    let (mut wiping_frames, mut uploads) = (0, Vec::new());
    for _ in 0..45 {
        r.step().unwrap();
        let stats = *r.world().get::<WindshieldStats>(cam).unwrap();
        let changes = r.world().get::<MaskChanges>(cam).unwrap();
        assert!(changes.on_gpu, "the GPU makes the texels");
        let texels: u32 = changes.rects.iter().map(|r| r.width() * r.height()).sum();
        assert_eq!(stats.mask_upload_bytes, 0, "no texel crosses the bus");
        assert_eq!(stats.mask_texels_written, texels as usize, "the swept rectangles' texels are written");
        wiping_frames += usize::from(texels > 0);
        uploads.push(stats.gpu_upload_bytes);
    }
    eprintln!("{wiping_frames} wiping frames uploaded {uploads:?} bytes");
    assert!(wiping_frames > 20, "the blade swept on {wiping_frames} of 45 frames");
    // The render world's bytes reach the stats a frame late. The first
    // wiping frame writes the blade's filtered profile (about 6 KB at this
    // size); every other one its uniform, and a new stroke the chatter cells.
    let large = uploads.iter().filter(|&&b| b >= 4096).count();
    assert!(large <= 1, "only the first frame writes the profile: {uploads:?}");
    assert!(uploads.iter().filter(|&&b| b > 0).count() > 20, "the uniforms are counted: {uploads:?}");
    assert_eq!(super::support::mask_data(&r, cam), initial, "the main world's data is left as it was");
    super::support::park_blades(&mut r, cam);
    let (wipers, want) = cpu_reference(&r, cam);
    let against_cpu = |got: &[f32]| assert_is_the_cpu_texture(got, &wipers, &want);
    let got = gpu_texels(&mut r, cam);
    against_cpu(&got);
    // The app changes the image (its sampler, to the same): Bevy uploads the
    // main world's data, which the wipers left behind, and the plugin
    // evaluates the whole mask on the GPU again when the change event
    // reaches it (the next frame).
    let image = r.world().get::<WindshieldMask>(cam).unwrap().image.clone();
    if let Some(mut image) = r.world_mut().resource_mut::<Assets<Image>>().get_mut(&image) {
        image.sampler = image.sampler.clone();
    }
    let mut written = Vec::new();
    for _ in 0..2 {
        r.step().unwrap();
        written.push(r.world().get::<WindshieldStats>(cam).unwrap().mask_texels_written);
    }
    assert_eq!(written.iter().sum::<usize>(), (MASK.x * MASK.y) as usize, "the whole mask, once: {written:?}");
    let got = gpu_texels(&mut r, cam);
    against_cpu(&got);

    // Back on the CPU: the main world's mask is evaluated whole once.
    r.world_mut().get_mut::<Windshield>(cam).unwrap().mask_compute = MaskCompute::Cpu;
    r.step().unwrap();
    let stats = *r.world().get::<WindshieldStats>(cam).unwrap();
    assert_eq!(stats.mask_texels_written, (MASK.x * MASK.y) as usize, "the whole mask, once");
    assert!(!r.world().get::<MaskChanges>(cam).unwrap().on_gpu);
    let cpu: Vec<f32> =
        super::support::mask_data(&r, cam).chunks(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
    assert_eq!(cpu, want.amplitude(), "the main world's data is the CPU's texture again");
    let got = gpu_texels(&mut r, cam);
    assert_eq!(got, cpu, "the GPU's texture is the main world's again");
}

/// An app that takes the storage use away from the mask's image: the GPU's
/// mask pass cannot write it, says so once, and the mask is made on the CPU
/// from then on (the whole of it once, then the swept rectangles copied),
/// with no panic.
#[test]
fn a_mask_the_gpu_cannot_write_goes_back_to_the_cpu() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (mut r, cam) = gpu_mask_camera(64, 64);
    for _ in 0..5 {
        r.step().unwrap();
    }
    assert!(r.world().get::<MaskChanges>(cam).unwrap().on_gpu);
    let image = r.world().get::<WindshieldMask>(cam).unwrap().image.clone();
    r.world_mut().resource_mut::<Assets<Image>>().get_mut(&image).unwrap().texture_descriptor.usage =
        bevy::render::render_resource::TextureUsages::TEXTURE_BINDING
            | bevy::render::render_resource::TextureUsages::COPY_DST;
    let mut whole = false;
    for _ in 0..10 {
        r.step().unwrap();
        let stats = *r.world().get::<WindshieldStats>(cam).unwrap();
        whole |= stats.mask_texels_written >= (MASK.x * MASK.y) as usize;
    }
    let changes = r.world().get::<MaskChanges>(cam).unwrap().clone();
    assert!(!changes.on_gpu, "the mask is made on the CPU again");
    assert!(whole, "the whole mask was evaluated once on the CPU");
    let stats = *r.world().get::<WindshieldStats>(cam).unwrap();
    let texels: u32 = changes.rects.iter().map(|r| r.width() * r.height()).sum();
    assert_eq!(stats.mask_upload_bytes, 4 * texels as usize, "its rectangles are copied as on the CPU path");
}

/// `got` (a mask's texels read back) against the optics crate's CPU texture
/// `want` of the state `wipers`, evaluated afresh: within 1e-5 of it.
fn assert_is_the_cpu_texture(got: &[f32], wipers: &windshield_optics::wiper::WiperSystem, want: &ResidueTexture) {
    assert_eq!(got.len(), want.amplitude().len());
    let size = wipers.glass_size_m();
    let (mut worst, mut at_ends, mut streaked) = (0.0f32, 0, 0);
    for (i, (g, c)) in got.iter().zip(want.amplitude()).enumerate() {
        // A texel within 2e-5 of either end of a sweep may fall on the
        // other side in f32 (the residue jumps there): either is right.
        let (w, h) = (want.width(), want.height());
        let (row, col) = ((i / w) as f64, (i % w) as f64);
        let p = [(col + 0.5) * size[0] / w as f64, size[1] - (row + 0.5) * size[1] / h as f64];
        if wipers.wipers().iter().any(|w| {
            let s = w.arm.polar(p).1;
            s.abs() < 2e-5 || (s - 1.0).abs() < 2e-5
        }) {
            at_ends += 1;
            continue;
        }
        worst = worst.max((g - c).abs());
        streaked += (*c < 0.999) as usize;
    }
    eprintln!("GPU mask against the CPU's: worst {worst:e} over {streaked} streaked texels, {at_ends} at the ends");
    assert!(streaked > want.amplitude().len() / 12, "the glass is streaked: {streaked}");
    assert!(worst < 1e-5, "the GPU's mask against the CPU's texture: {worst:e}");
}

/// A mask the GPU makes from the start has none of its texels evaluated on
/// the CPU, neither when it is made, nor when the app gives it new blades,
/// nor when it is resized:
/// the main world's data reads clean glass throughout, while the texture
/// read back from the GPU is, each time, the optics crate's CPU texture of
/// the same wiper state, the whole of it evaluated there once.
#[test]
fn a_mask_made_on_the_gpu_from_the_start_is_evaluated_whole_there() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (mut r, cam) = gpu_mask_camera(64, 64);
    let clean: Vec<u8> = std::iter::repeat_n(1f32.to_le_bytes(), (MASK.x * MASK.y) as usize).flatten().collect();
    r.step().unwrap();
    super::support::park_blades(&mut r, cam);
    assert!(r.world().get::<MaskChanges>(cam).unwrap().on_gpu);
    assert!(super::support::mask_data(&r, cam) == clean, "the CPU evaluated no texel");
    let (wipers, want) = cpu_reference(&r, cam);
    assert_eq!(wipers.wipers().len(), 1, "the spawned driver's blade alone");
    assert_is_the_cpu_texture(&gpu_texels(&mut r, cam), &wipers, &want);

    // New blades: the tandem pair, parked. The GPU evaluates the whole
    // mask again, the CPU still none.
    r.world_mut().spawn(Wiper { mode: WiperMode::Off, ..Wiper::passenger(cam) });
    let mut written = Vec::new();
    for _ in 0..3 {
        r.step().unwrap();
        written.push(r.world().get::<WindshieldStats>(cam).unwrap().mask_texels_written);
    }
    assert_eq!(written.iter().sum::<usize>(), (MASK.x * MASK.y) as usize, "the whole mask, once: {written:?}");
    assert!(super::support::mask_data(&r, cam) == clean, "the CPU evaluated no texel");
    let (wipers, want) = cpu_reference(&r, cam);
    assert_eq!(wipers.wipers().len(), 2);
    assert_is_the_cpu_texture(&gpu_texels(&mut r, cam), &wipers, &want);

    // Resized: a new image, evaluated whole on the GPU at its new size.
    let resized = UVec2::new(128, 96);
    let old_image = r.world().get::<WindshieldMask>(cam).unwrap().image.id();
    r.world_mut().get_mut::<Windshield>(cam).unwrap().mask_size = resized;
    let mut written = 0;
    for _ in 0..3 {
        r.step().unwrap();
        written += r.world().get::<WindshieldStats>(cam).unwrap().mask_texels_written;
    }
    assert_ne!(r.world().get::<WindshieldMask>(cam).unwrap().image.id(), old_image, "a new image");
    assert_eq!(written, (resized.x * resized.y) as usize, "the whole new mask, once");
    let clean: Vec<u8> = std::iter::repeat_n(1f32.to_le_bytes(), (resized.x * resized.y) as usize).flatten().collect();
    assert!(super::support::mask_data(&r, cam) == clean, "the CPU evaluated no texel");
    let want = ResidueTexture::try_new(&wipers, resized.x as usize, resized.y as usize).unwrap();
    assert_is_the_cpu_texture(&gpu_texels(&mut r, cam), &wipers, &want);
}
