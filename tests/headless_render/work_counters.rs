//! The work counters of `WindshieldStats` on lavapipe: while four sources
//! get their PSFs the GPU path reads back nothing (each PSF is baked into
//! its atlas slot on the GPU), dispatches its passes and uploads the wiper
//! state (once), each mask's and bake pass's parameters, never a mask or a
//! texture, and evaluates the windshield's mask whole once, there too; the
//! CPU path dispatches nothing and uploads the glare textures. Once
//! the PSFs hold, a static scene with parked wipers costs no readback, no
//! dispatch and no upload on either path, only some CPU time.

use bevy::prelude::*;
use bevy_windshield_diffraction::WindshieldResidue;
use bevy_windshield_diffraction::prelude::*;
use windshield_optics::wiper::texture::ResidueTexture;

/// Counters summed over the frames until four PSFs are drawn and the
/// render world has caught up, then over ten frames of the same scene;
/// whether the GPU timed its passes; the wiper state's bytes, the mask's
/// tables' bytes and the wipers.
fn counters(compute: PsfCompute) -> (WindshieldStats, WindshieldStats, bool, usize, usize, usize) {
    let mut r = super::support::four_lights(compute);
    let timed = super::support::timestamps(&r);
    let add = |sum: &mut WindshieldStats, s: &WindshieldStats| {
        sum.psfs_started += s.psfs_started;
        sum.psf_gpu_batches += s.psf_gpu_batches;
        sum.psfs_on_gpu += s.psfs_on_gpu;
        sum.gpu_readbacks += s.gpu_readbacks;
        sum.gpu_dispatches += s.gpu_dispatches;
        sum.gpu_upload_bytes += s.gpu_upload_bytes;
        sum.cpu_time_s += s.cpu_time_s;
    };
    let (mut warm, mut still) = (WindshieldStats::default(), WindshieldStats::default());
    let (mut drawn, mut after, mut quiet) = (false, 0, 0);
    for _ in 0..40 {
        r.step().unwrap();
        let world = r.world_mut();
        let (glare, s) = world.query::<(&VisibleGlare, &WindshieldStats)>().single(world).unwrap();
        add(&mut warm, s);
        // Drawn, then at least two frames more, until four frames in a row
        // ask nothing of the GPU: the render world runs on its own thread,
        // one frame behind or, on a slow software adapter shared with the
        // other tests, more, so the slots' fill and the instances' last
        // write can land late (two quiet frames were once not enough: an
        // instance write, 272 bytes, fell in the ten frames below). Work
        // that recurs never lets four frames in a row pass quietly, and the
        // ten frames below still count every byte.
        if drawn {
            after += 1;
            let nothing = s.gpu_readbacks == 0 && s.gpu_dispatches == 0 && s.gpu_upload_bytes == 0;
            quiet = if nothing { quiet + 1 } else { 0 };
            if after >= 2 && quiet >= 4 {
                break;
            }
        }
        drawn = drawn || glare.sources.len() == 4 && glare.sources.iter().all(|s| s.psf.is_some());
    }
    assert!(drawn, "four PSFs within 40 frames");
    for frame in 0..10 {
        r.step().unwrap();
        let world = r.world_mut();
        let s = world.query::<&WindshieldStats>().single(world).unwrap();
        add(&mut still, s);
        // The glare pass: one draw of the four held PSFs, nothing refilled
        // (the render world runs on its own thread, up to a frame behind).
        let pass = r.glare_pass_stats().expect("the glare pass ran");
        if frame < 2 {
            continue;
        }
        assert_eq!((pass.instances, pass.draws, pass.passes), (4, 1, 1), "{pass:?}");
        assert_eq!((pass.atlas_slots, pass.slots_filled, pass.slots_freed), (4, 0, 0), "{pass:?}");
    }
    // The lights go: the glare pass records nothing and its slots are freed.
    // What the wiper state on the GPU is: every blade's 1 µm cell means
    // (f32) and every wiper's chatter terms (16 bytes each).
    let world = r.world_mut();
    let lights: Vec<Entity> = world.query_filtered::<Entity, With<PointLight>>().iter(world).collect();
    let (wiper_state, mask_tables, wiper_count) = {
        let (residue, shield) = world.query::<(&WindshieldResidue, &Windshield)>().single(world).unwrap();
        let wipers = residue.wipers();
        let state = (0..wipers.wipers().len())
            .map(|w| wipers.wipers()[w].blade.cell_means().len() * 4 + wipers.chatter_terms(w).len() * 16)
            .sum();
        // The windshield's mask as the GPU evaluates it: each blade's
        // filtered profile (f32) and each wiper's chatter cells (2 × f32).
        let (w, h) = (shield.mask_size.x as usize, shield.mask_size.y as usize);
        let layout = ResidueTexture::try_unevaluated(wipers, w, h).unwrap().layout(wipers);
        let tables = layout.wipers.iter().map(|w| w.profile.values().len() * 4 + w.coef.len() * 8).sum();
        (state, tables, wipers.wipers().len())
    };
    for l in lights {
        world.despawn(l);
    }
    for _ in 0..3 {
        r.step().unwrap();
    }
    let pass = r.glare_pass_stats().expect("the glare pass ran");
    assert_eq!((pass.instances, pass.draws, pass.passes, pass.atlas_slots), (0, 0, 0, 0), "no source: {pass:?}");
    (warm, still, timed, wiper_state, mask_tables, wiper_count)
}

#[test]
fn gpu_work_is_counted_and_a_static_scene_does_none() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (gpu, gpu_still, timed, state, mask_tables, wipers) = counters(PsfCompute::Gpu);
    let (cpu, cpu_still, _, _, _, _) = counters(PsfCompute::Cpu);
    eprintln!("GPU path, until drawn: {gpu:?}");
    eprintln!("CPU path, until drawn: {cpu:?}");
    assert_eq!((gpu.psfs_on_gpu, gpu.psf_gpu_batches), (4, 1), "one batch of four");
    // Nothing read back (the passes are not timed then: reading the times
    // would be a readback). The four masks' residue table and sample
    // passes and their pupil pass, each once for all four; then chirp, the FFT's two passes (256² runs in
    // workgroup memory), |·|²; then the bake's passes once for the four
    // (one side, one buffer, one page): the peak pass, level 0, one pass
    // for the four mip levels down to 16² and one for the last four.
    let _ = timed;
    assert_eq!(gpu.gpu_readbacks, 0, "the GPU path reads nothing back");
    // And the windshield's mask, evaluated whole on the GPU once (where the
    // PSFs are made there, so is the mask: `MaskCompute::Auto`).
    assert_eq!(gpu.gpu_dispatches, 3 + 4 + (2 + 1 + 1) + 1);
    // The wiper state once, the residue batch's blades (16 bytes a wiper
    // slot), each mask's parameters (its grid's 32 bytes, 96 a wiper, 48 for
    // its pupil), the
    // chirp table, the uniform, 256 bytes a bake pass's parameters (the
    // peak pass shares level 0's) and 32 bytes a baked PSF's record: no
    // mask, no texture.
    // The CPU path uploads each PSF's texture (its mip chain and scale).
    // Both write the instances when they change, each time 4 × 48 bytes and
    // the view's 80: how many such writes fall in the frames counted
    // depends on when the render world (its own thread) runs, so the
    // difference may hold whole writes more or fewer, and nothing else.
    let params = {
        use bevy_windshield_diffraction::gpu::params::{MaskParams, ResidueBlade, ResidueParams, ResidueWiper};
        use bevy_windshield_diffraction::gpu::residue::MAX_WIPERS;
        use std::mem::size_of;
        MAX_WIPERS * size_of::<ResidueBlade>()
            + 4 * (size_of::<ResidueParams>() + wipers * size_of::<ResidueWiper>() + size_of::<MaskParams>())
    };
    let bake = (1 + 1 + 1) * 256 + 4 * 32;
    // The mask pass's uniform, its one rectangle (16 bytes) and its tables.
    let mask =
        std::mem::size_of::<bevy_windshield_diffraction::gpu::residue_mask::ResidueMaskParams>() + 16 + mask_tables;
    let textures = 4 * (bevy_windshield_diffraction::gpu::glare_atlas::mip_chain_bytes(256) as usize + 4);
    assert_eq!((cpu.gpu_readbacks, cpu.gpu_dispatches), (0, 0), "the CPU path asks nothing of the GPU but textures");
    assert!(cpu.gpu_upload_bytes >= textures, "the CPU path's glare textures are uploaded");
    let residual = (gpu.gpu_upload_bytes + textures) as i64
        - (cpu.gpu_upload_bytes + state + params + 256 * 8 + 16 + bake + mask) as i64;
    let write = 4 * 48 + 80;
    assert!(
        residual % write == 0 && residual.abs() <= 2 * write,
        "GPU inputs instead of the textures, up to whole instance writes: {residual} bytes over"
    );
    for (path, still) in [("GPU", gpu_still), ("CPU", cpu_still)] {
        assert_eq!(still.psfs_started, 0, "{path}: nothing recomputed");
        assert_eq!(
            (still.gpu_readbacks, still.gpu_dispatches, still.gpu_upload_bytes),
            (0, 0, 0),
            "{path}: a static scene costs the GPU nothing"
        );
        assert!(still.cpu_time_s > 0.0, "{path}: the systems' CPU time is counted");
    }
    assert!(gpu.cpu_time_s > gpu_still.cpu_time_s && cpu.cpu_time_s > cpu_still.cpu_time_s);
}
