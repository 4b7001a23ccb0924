//! Batched residue patches and masks (`GpuResidue::encode_patches`,
//! `GpuResidue::encode_pupils`): every patch of a batch of mixed grids and
//! two wiper states, written at its own offset of one buffer, has the bits
//! it has when made alone, and so has every mask; the batch records two
//! dispatches a run of one state and one for all the masks; bad offsets
//! are refused by name before anything is recorded.

use super::support::{device, read_buffer};
use bevy_windshield_diffraction::gpu::{GpuKernels, GpuPsf, GpuResidue, ParamStage, PatchJob, PupilJob};
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::wiper::patch::{Film, PatchSampling, SampleGrid};
use windshield_optics::wiper::patch_layout::PatchLayout;
use windshield_optics::wiper::{WiperMode, WiperSystem};

const PUPIL_M: f64 = 6e-3;

fn storage(kernels: &GpuKernels, samples: usize) -> wgpu::Buffer {
    kernels.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("test:patches"),
        size: (samples * 8) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

#[test]
fn a_batch_of_patches_and_masks_has_the_bits_of_each_made_alone() {
    let Some((kernels, queue)) = device() else { return };
    let parked = WiperSystem::night_after_rain(7);
    // Mid-stroke: another stroke history, and a stroke in progress.
    let mut wiping = parked.clone();
    wiping.set_mode(WiperMode::Low).expect("valid");
    wiping.advance(1.3);
    let center = parked.default_patch_center_m();
    let row_grid = SampleGrid {
        center: [center[0] + 0.02, center[1] - 0.01],
        along: [0.6, 0.8],
        pitch_along_m: 2e-6,
        n_along: 900,
        pitch_across_m: 40e-6,
        rows: 12,
    };
    let layouts: Vec<(&WiperSystem, PatchLayout, Option<Film>)> = vec![
        (&parked, parked.micro_patch_layout(center, PUPIL_M, 128).expect("fast"), None),
        (&parked, parked.patch_layout(&row_grid, PatchSampling::Tent).expect("fast"), None),
        (&wiping, wiping.micro_patch_layout(center, PUPIL_M, 128).expect("fast"), None),
        (&wiping, wiping.micro_patch_layout([center[0] - 0.05, center[1]], PUPIL_M, 64).expect("fast"), None),
        (
            &parked,
            parked.micro_patch_layout([center[0] + 0.1, center[1] + 0.05], PUPIL_M, 128).expect("fast"),
            Some(Film { thickness_m: 2e-7, index: 1.4 }),
        ),
    ];
    // Packed one after another, from a gap, so that an offset ignored shows.
    let mut offsets = Vec::new();
    let mut end = 37;
    for (_, l, _) in &layouts {
        offsets.push(end);
        end += l.grid.n_along * l.grid.rows;
    }
    let target = storage(&kernels, end);
    let jobs: Vec<PatchJob> = layouts
        .iter()
        .zip(&offsets)
        .map(|((wipers, layout, film), &out_offset)| PatchJob {
            wipers,
            layout,
            film: *film,
            wavelength_m: 550e-9,
            out_offset,
        })
        .collect();
    let mut residue = GpuResidue::new(&kernels);
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let work = residue.encode_patches(&queue, &mut stage, &mut encoder, &jobs, Some(&target)).expect("records");
    // Three runs of one state (parked ×2, wiping ×2, parked): two passes each.
    assert_eq!((work.dispatches, work.readbacks), (6, 0), "{work:?}");
    // The 128² patches of both states, each through the pupil at its own view.
    let views = [
        ObliqueView::NORMAL,
        ObliqueView { incidence_rad: 55f64.to_radians(), azimuth_rad: 25f64.to_radians() },
        ObliqueView { incidence_rad: 20f64.to_radians(), azimuth_rad: -80f64.to_radians() },
    ];
    let masks = GpuPsf::new_batched(&kernels, 128, 3).expect("plans");
    let pupils: Vec<PupilJob> = [(0, 2), (2, 0), (4, 1)]
        .iter()
        .zip(views)
        .map(|(&(patch, slot), view)| PupilJob { view, source_offset: offsets[patch], slot })
        .collect();
    let pupil_work = residue
        .encode_pupils(&mut stage, &mut encoder, 128, Some(&target), &pupils, masks.mask_buffer())
        .expect("records");
    assert_eq!((pupil_work.dispatches, pupil_work.upload_bytes), (1, 3 * 48), "{pupil_work:?}");
    stage.submit(&queue, [encoder.finish()]);
    let batch = read_buffer(&kernels, &queue, &target, (end * 8) as u64);
    let batch_masks = read_buffer(&kernels, &queue, masks.mask_buffer(), (3 * 128 * 128 * 8) as u64);

    // Each alone, by a residue of its own.
    let mut alone = GpuResidue::new(&kernels);
    for (((wipers, layout, film), &at), i) in layouts.iter().zip(&offsets).zip(0..) {
        let samples = layout.grid.n_along * layout.grid.rows;
        let own = alone.patch_blocking(&queue, wipers, layout, *film, 550e-9).expect("runs");
        let differ = own.iter().zip(&batch[at..at + samples]).filter(|(a, b)| a != b).count();
        assert_eq!(differ, 0, "patch {i}: {differ} of {samples} samples differ from the patch made alone");
        assert!(own.iter().any(|s| s[0] < 0.999), "patch {i} holds residue, not only clear glass");
    }
    let one = GpuPsf::new_batched(&kernels, 128, 1).expect("plans");
    for (job, i) in pupils.iter().zip(0..) {
        let (wipers, layout, film) = &layouts[[0, 2, 4][i]];
        let mut stage = ParamStage::new(&kernels);
        let mut encoder = kernels.device().create_command_encoder(&Default::default());
        alone.sync(&queue, wipers).expect("syncs");
        alone.encode(&mut stage, &mut encoder, layout, *film, 550e-9).expect("records");
        alone.encode_pupil_mask(&mut stage, &mut encoder, 128, job.view, one.mask_buffer(), 0).expect("records");
        stage.submit(&queue, [encoder.finish()]);
        let own = read_buffer(&kernels, &queue, one.mask_buffer(), 128 * 128 * 8);
        let got = &batch_masks[job.slot * 128 * 128..(job.slot + 1) * 128 * 128];
        let differ = own.iter().zip(got).filter(|(a, b)| a != b).count();
        assert_eq!(differ, 0, "mask {i} (slot {}): {differ} samples differ from the mask made alone", job.slot);
    }
}

/// A batch of one state sends per dispatch where each wiper's data lie,
/// and per patch its grid and only the wipers it has (two here, not the
/// uniform's four): 70 patches fill one block of 64 and start a second,
/// and a patch on each side of the boundary, mid-stroke, has the bits it
/// has when made alone.
#[test]
fn a_batch_uploads_each_patchs_own_wipers_only() {
    use bevy_windshield_diffraction::gpu::params::{ResidueBlade, ResidueParams, ResidueWiper};
    use bevy_windshield_diffraction::gpu::residue::{MAX_WIPERS, UNIFORM_BATCH};
    use std::mem::size_of;
    let Some((kernels, queue)) = device() else { return };
    let mut wiping = WiperSystem::night_after_rain(7);
    wiping.set_mode(WiperMode::Low).expect("valid");
    wiping.advance(0.9);
    let wipers = wiping.wipers().len();
    assert_eq!(wipers, 2, "the product's two wipers");
    let center = wiping.default_patch_center_m();
    let count = UNIFORM_BATCH + 6;
    let layouts: Vec<PatchLayout> = (0..count)
        .map(|i| {
            let c = [center[0] - 0.15 + 0.004 * i as f64, center[1] + 0.001 * (i % 7) as f64];
            wiping.micro_patch_layout(c, PUPIL_M, 32).expect("fast")
        })
        .collect();
    let target = storage(&kernels, count * 32 * 32);
    let jobs: Vec<PatchJob> = layouts
        .iter()
        .enumerate()
        .map(|(i, layout)| PatchJob {
            wipers: &wiping,
            layout,
            film: None,
            wavelength_m: 550e-9,
            out_offset: i * 32 * 32,
        })
        .collect();
    let mut residue = GpuResidue::new(&kernels);
    residue.sync(&queue, &wiping).expect("syncs");
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let work = residue.encode_patches(&queue, &mut stage, &mut encoder, &jobs, Some(&target)).expect("records");
    let blocks = count.div_ceil(UNIFORM_BATCH);
    let per_patch = size_of::<ResidueParams>() + wipers * size_of::<ResidueWiper>();
    assert_eq!(per_patch, 224, "32 bytes of grid and 96 a wiper");
    let want = blocks * MAX_WIPERS * size_of::<ResidueBlade>() + count * per_patch;
    assert_eq!((work.dispatches, work.upload_bytes), (2 * blocks as u32, want as u64), "{work:?}");
    stage.submit(&queue, [encoder.finish()]);
    let batch = read_buffer(&kernels, &queue, &target, (count * 32 * 32 * 8) as u64);
    let mut alone = GpuResidue::new(&kernels);
    let mut residue_seen = false;
    for i in [0, UNIFORM_BATCH - 1, UNIFORM_BATCH, count - 1] {
        let own = alone.patch_blocking(&queue, &wiping, &layouts[i], None, 550e-9).expect("runs");
        let got = &batch[i * 32 * 32..(i + 1) * 32 * 32];
        let differ = own.iter().zip(got).filter(|(a, b)| a != b).count();
        assert_eq!(differ, 0, "patch {i}: {differ} samples differ from the patch made alone");
        residue_seen |= own.iter().any(|s| s[0] < 0.999);
    }
    assert!(residue_seen, "the patches compared hold residue, not only clear glass");
}

#[test]
fn batches_that_overrun_their_buffers_are_refused_by_name() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let layout = wipers.micro_patch_layout(wipers.default_patch_center_m(), PUPIL_M, 64).expect("fast");
    let target = storage(&kernels, 2 * 64 * 64);
    let mut residue = GpuResidue::new(&kernels);
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let job = |out_offset| PatchJob { wipers: &wipers, layout: &layout, film: None, wavelength_m: 550e-9, out_offset };
    let err = residue
        .encode_patches(&queue, &mut stage, &mut encoder, &[job(0), job(64 * 64 + 1)], Some(&target))
        .expect_err("the second overruns");
    assert!(err.contains("overrun") && err.contains(&(2 * 64 * 64 * 8).to_string()), "{err}");
    assert_eq!(stage.staged_bytes(), 0, "nothing was staged for a refused batch");
    residue.encode_patches(&queue, &mut stage, &mut encoder, &[job(0), job(64 * 64)], Some(&target)).expect("fits");
    let masks = GpuPsf::new_batched(&kernels, 64, 2).expect("plans");
    let pupil = |source_offset, slot| PupilJob { view: ObliqueView::NORMAL, source_offset, slot };
    let err = residue
        .encode_pupils(&mut stage, &mut encoder, 64, Some(&target), &[pupil(64 * 64 + 1, 0)], masks.mask_buffer())
        .expect_err("reads past the patches");
    assert!(err.contains("past the source"), "{err}");
    let err = residue
        .encode_pupils(&mut stage, &mut encoder, 64, Some(&target), &[pupil(0, 2)], masks.mask_buffer())
        .expect_err("a third slot of two");
    assert!(err.contains("slot 2") && err.contains("past the target"), "{err}");
    let bad_view = ObliqueView { incidence_rad: 2.0, azimuth_rad: 0.0 };
    let err = residue
        .encode_pupils(
            &mut stage,
            &mut encoder,
            64,
            Some(&target),
            &[PupilJob { view: bad_view, source_offset: 0, slot: 0 }],
            masks.mask_buffer(),
        )
        .expect_err("beyond grazing");
    assert!(err.contains("incidence"), "{err}");
}
