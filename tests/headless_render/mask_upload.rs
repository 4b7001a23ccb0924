//! The mask's texture on the GPU follows the main world's mask through
//! rectangle copies alone: after the wipers ran and parked, the texture
//! read back from the GPU is the main world's mask, texel for texel, and
//! each wiping frame uploaded 4 bytes per texel of its changed rectangles,
//! not the whole mask.

use bevy::prelude::*;
use bevy::render::gpu_readback::{Readback, ReadbackComplete};
use bevy_windshield_diffraction::prelude::*;
use std::sync::{Arc, Mutex};

const MASK: UVec2 = UVec2::new(256, 128);
/// The whole mask, bytes (`R32Float`).
const MASK_BYTES: usize = (MASK.x * MASK.y * 4) as usize;

#[test]
fn the_gpu_mask_follows_the_wipers_by_rectangle_copies_alone() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (mut r, cam) = super::support::wiping_camera(160, 90, Windshield { mask_size: MASK, ..default() });
    let initial = {
        r.step().unwrap();
        super::support::mask_data(&r, cam)
    };
    let (mut wiping_frames, mut uploaded) = (0, 0);
    for _ in 0..45 {
        r.step().unwrap();
        let stats = *r.world().get::<WindshieldStats>(cam).unwrap();
        let rects = &r.world().get::<MaskChanges>(cam).unwrap().rects;
        let texels: u32 = rects.iter().map(|r| r.width() * r.height()).sum();
        assert_eq!(stats.mask_upload_bytes, 4 * texels as usize, "4 bytes per changed texel");
        assert!(stats.mask_upload_bytes < MASK_BYTES, "a sweep uploads part of the mask");
        wiping_frames += usize::from(texels > 0);
        uploaded += stats.mask_upload_bytes;
    }
    eprintln!("{wiping_frames} wiping frames uploaded {uploaded} bytes (the mask is {MASK_BYTES})");
    assert!(wiping_frames > 20, "the blade swept on {wiping_frames} of 45 frames");
    // Park the blade and wait until it no longer writes.
    super::support::park_blades(&mut r, cam);
    let want = super::support::mask_data(&r, cam);
    assert_ne!(want, initial, "the wipers changed the mask");
    // Read the texture back from the GPU.
    let got: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
    let sink = got.clone();
    let image = r.world().get::<WindshieldMask>(cam).unwrap().image.clone();
    r.world_mut().spawn(Readback::texture(image)).observe(move |done: On<ReadbackComplete>| {
        *sink.lock().unwrap() = Some(done.data.clone());
    });
    for _ in 0..10 {
        r.step().unwrap();
        if got.lock().unwrap().is_some() {
            break;
        }
    }
    let got = got.lock().unwrap().take().expect("the mask texture was read back");
    assert_eq!(got.len(), want.len());
    let differing = got.chunks(4).zip(want.chunks(4)).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "{differing} texels of the GPU mask differ from the main world's");
}
