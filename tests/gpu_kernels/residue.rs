//! The residue patch on the GPU against the optics crate's CPU patch, the
//! reference: the same transmittance to 1e-5 (absolute, in each of the real
//! and imaginary parts) at 256², 512² and 1024², off-centre where two
//! blades' arcs cross, mid-stroke with the blade's edge across the patch,
//! with a film's phase, and on oblique grids; what the bus carries, and the
//! refusals.

use super::support::{device, read_buffer};
use bevy_windshield_diffraction::gpu::{GpuResidue, ParamStage};
use windshield_optics::wiper::patch::{Film, PatchSampling, SampleGrid};
use windshield_optics::wiper::{WiperMode, WiperSystem};

const PUPIL_M: f64 = 6e-3;

/// The largest difference between the GPU's samples and the CPU's, and
/// where it is.
fn worst(gpu: &[[f32; 2]], cpu: impl Iterator<Item = [f64; 2]>) -> (f64, usize) {
    let mut worst = (0.0f64, 0);
    let mut count = 0;
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        let d = (g[0] as f64 - c[0]).abs().max((g[1] as f64 - c[1]).abs());
        assert!(d.is_finite(), "sample {i}: GPU {g:?} against CPU {c:?}");
        if d > worst.0 {
            worst = (d, i);
        }
        count += 1;
    }
    assert_eq!(count, gpu.len(), "as many CPU samples as GPU ones");
    worst
}

/// The GPU's micro patch against `WiperSystem::micro_patch`.
fn micro_patch_error(
    gpu: &mut GpuResidue,
    queue: &wgpu::Queue,
    wipers: &WiperSystem,
    center: [f64; 2],
    n: usize,
    film: Option<Film>,
) -> (f64, usize) {
    let layout = wipers.micro_patch_layout(center, PUPIL_M, n).expect("a fast patch");
    let got = gpu.patch_blocking(queue, wipers, &layout, film, 550e-9).expect("the GPU patch runs");
    let want = wipers.micro_patch(center, PUPIL_M, n, film, 550e-9).expect("the CPU patch runs");
    assert_eq!(got.len(), n * n);
    worst(&got, want.data().iter().map(|t| [t.re, t.im]))
}

#[test]
fn gpu_patch_matches_the_cpu_patch_at_every_size() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuResidue::new(&kernels);
    let center = wipers.default_patch_center_m();
    for n in [256, 512, 1024] {
        let (err, at) = micro_patch_error(&mut gpu, &queue, &wipers, center, n, None);
        println!("{n}²: worst |GPU − CPU| {err:.2e} at sample {at}");
        assert!(err <= 1e-5, "{n}²: GPU differs from the CPU by {err:e} at sample {at}");
    }
    // The patch is not flat: the parity above compares streaks, not ones.
    let cpu = wipers.micro_patch(center, PUPIL_M, 512, None, 550e-9).expect("runs");
    let (lo, hi) = cpu.data().iter().fold((1f64, 0f64), |(lo, hi), t| (lo.min(t.re), hi.max(t.re)));
    assert!(hi - lo > 0.3, "the patch's amplitude spans {lo}..{hi}");
}

/// A patch across the end of a blade's sweep (the line s = 1 from its
/// pivot crosses it): samples inside the sweep next to its end read the
/// table of A(s) between a point inside and one beyond the end, which held
/// a zero there until the table was made at every point (the GPU's
/// transmittance was then up to 0.07 high along that line, at one sample
/// in seven rows for a 128² patch here).
#[test]
fn gpu_patch_matches_across_the_end_of_a_sweep() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuResidue::new(&kernels);
    let center = [0.15, 0.32];
    let layout = wipers.micro_patch_layout(center, PUPIL_M, 128).expect("a fast patch");
    let w = &layout.wipers[0];
    let last = w.table_lo + w.table_step * (windshield_optics::wiper::patch_layout::TABLE_POINTS - 1) as f64;
    assert!(!w.misses && w.table_lo < 1.0 && last > 1.0, "the patch spans the sweep's end: {w:?}");
    for n in [128, 256, 512] {
        let (err, at) = micro_patch_error(&mut gpu, &queue, &wipers, center, n, None);
        println!("across the sweep's end, {n}²: worst |GPU − CPU| {err:.2e} at sample {at}");
        assert!(err <= 1e-5, "{n}²: GPU differs from the CPU by {err:e} at sample {at}");
    }
}

#[test]
fn gpu_patch_matches_where_two_blades_cross_and_with_a_film() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(11);
    let mut gpu = GpuResidue::new(&kernels);
    // Swept by the driver's blade at 0.69 m and the passenger's at 0.33 m.
    let crossing = [0.86, 0.30];
    assert_eq!(wipers.streak_directions(crossing).len(), 2, "both blades swept the point");
    for (center, film) in [(crossing, None), (crossing, Some(Film::WATER)), ([0.30, 0.20], Some(Film::WATER))] {
        let (err, at) = micro_patch_error(&mut gpu, &queue, &wipers, center, 512, film);
        println!("{center:?}, film {film:?}: worst {err:.2e} at {at}");
        assert!(err <= 1e-5, "{center:?} film {film:?}: off by {err:e} at sample {at}");
    }
}

#[test]
fn gpu_patch_matches_mid_stroke_with_the_blade_edge_across_it() {
    let Some((kernels, queue)) = device() else { return };
    let mut wipers = WiperSystem::night_after_rain(5);
    wipers.set_mode(WiperMode::Low).expect("valid");
    wipers.advance(0.35);
    let reached = wipers.blade_fraction();
    assert!(reached > 0.05 && reached < 0.95, "the blade is mid-sweep ({reached})");
    // On the driver's blade at 0.4 m from its pivot: the edge of the stroke
    // in progress runs through the patch's middle.
    let arm = wipers.wipers()[0].arm;
    let angle = arm.angle_at(reached);
    let center = [arm.pivot_m[0] + 0.4 * angle.cos(), arm.pivot_m[1] + 0.4 * angle.sin()];
    let mut gpu = GpuResidue::new(&kernels);
    let (err, at) = micro_patch_error(&mut gpu, &queue, &wipers, center, 512, None);
    println!("mid-stroke at {reached:.3}: worst {err:.2e} at {at}");
    assert!(err <= 1e-5, "mid-stroke: off by {err:e} at sample {at}");
}

#[test]
fn gpu_patch_matches_on_oblique_grids() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuResidue::new(&kernels);
    let pitch = PUPIL_M / 512.0;
    let turned = 25f64.to_radians();
    // Rows turned 25° from +u, 384 of them spaced as a 50° incidence
    // foreshortens them, and a point-sampled grid of 1 µm-pitch rows.
    let grids = [
        (
            SampleGrid {
                center: [0.40, 0.38],
                along: [turned.cos(), turned.sin()],
                pitch_along_m: pitch,
                n_along: 512,
                pitch_across_m: pitch / 50f64.to_radians().cos(),
                rows: 384,
            },
            PatchSampling::Tent,
        ),
        (
            SampleGrid {
                center: [0.86, 0.30],
                along: [0.0, 1.0],
                pitch_along_m: 0.8e-6,
                n_along: 1024,
                pitch_across_m: 3e-6,
                rows: 256,
            },
            PatchSampling::Point,
        ),
    ];
    for (grid, sampling) in grids {
        let layout = wipers.patch_layout(&grid, sampling).expect("a fast grid");
        let got = gpu.patch_blocking(&queue, &wipers, &layout, None, 550e-9).expect("runs");
        let want = wipers.sample_grid_amplitude(&grid, sampling).expect("runs");
        let (err, at) = worst(&got, want.iter().map(|&a| [a, 0.0]));
        println!("{sampling:?} grid along {:?}: worst {err:.2e} at {at}", grid.along);
        assert!(err <= 1e-5, "{sampling:?} grid: off by {err:e} at sample {at}");
    }
}

#[test]
fn the_wiper_state_crosses_the_bus_only_when_it_changes() {
    let Some((kernels, queue)) = device() else { return };
    let mut wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuResidue::new(&kernels);
    let first = gpu.sync(&queue, &wipers).expect("uploads");
    assert!(first > 1 << 20, "the blades' cell means go up once ({first} bytes)");
    // A clone shares the blades' tables: a PSF job's snapshot uploads nothing.
    assert_eq!(gpu.sync(&queue, &wipers.clone()).expect("syncs"), 0);
    let layout = wipers.micro_patch_layout(wipers.default_patch_center_m(), PUPIL_M, 256).expect("fast");
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let mut stage = ParamStage::new(&kernels);
    let work = gpu.encode(&mut stage, &mut encoder, &layout, None, 550e-9).expect("records");
    assert_eq!((work.readbacks, work.dispatches), (0, 2), "{work:?}");
    assert!(work.upload_bytes <= 1024, "a patch uploads its parameters alone ({} bytes)", work.upload_bytes);
    // Wiping adds strokes: their terms go up, the blades do not.
    wipers.set_mode(WiperMode::Low).expect("valid");
    wipers.advance(3.0);
    let strokes = gpu.sync(&queue, &wipers).expect("syncs");
    assert!(strokes > 0 && strokes <= 16 * 4 * 256, "new strokes upload {strokes} bytes");
    assert_eq!(gpu.sync(&queue, &wipers).expect("syncs"), 0, "nothing changed since");
}

#[test]
fn patches_the_gpu_cannot_evaluate_are_refused_by_name() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    // A 40 mm patch half a metre from the driver's pivot spans too wide an
    // angle for the angle's series: only the CPU's exact path applies.
    let center = wipers.default_patch_center_m();
    let err = wipers.micro_patch_layout(center, 40e-3, 256).expect_err("too wide");
    assert!(err.to_string().contains("grid_extent_m"), "{err}");
    // Beside a pivot, where no blade reaches, there is nothing to refuse.
    let pivot = wipers.wipers()[0].arm.pivot_m;
    let layout = wipers.micro_patch_layout([pivot[0], 0.01], PUPIL_M, 64).expect("blades miss it");
    assert!(layout.wipers.iter().all(|w| w.misses));
    // An unsynced state, and a film out of range, are errors, not panics.
    let mut gpu = GpuResidue::new(&kernels);
    let layout = wipers.micro_patch_layout(wipers.default_patch_center_m(), PUPIL_M, 64).expect("fast");
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let mut stage = ParamStage::new(&kernels);
    let unsynced = gpu.encode(&mut stage, &mut encoder, &layout, None, 550e-9).expect_err("not synced");
    assert!(unsynced.contains("sync"), "{unsynced}");
    // The pupil pass takes the side of the patch just made, no other.
    gpu.sync(&queue, &wipers).expect("syncs");
    gpu.encode(&mut stage, &mut encoder, &layout, None, 550e-9).expect("records");
    let target = bevy_windshield_diffraction::gpu::GpuPsf::new(&kernels, 32).expect("plans");
    let view = windshield_optics::glass::oblique::ObliqueView::NORMAL;
    let side = gpu.encode_pupil_mask(&mut stage, &mut encoder, 32, view, target.mask_buffer(), 0).expect_err("not 64");
    assert!(side.contains("n = 32") && side.contains("64 × 64"), "{side}");
    let thick = Film { thickness_m: 1e-3, index: 1.33 };
    let err = gpu.patch_blocking(&queue, &wipers, &layout, Some(thick), 550e-9).expect_err("too thick");
    assert!(err.contains("film_thickness_m"), "{err}");
}

/// The whole mask on the GPU (patch, pupil, foreshortening, into the PSF's
/// own buffer) against the CPU's (micro_patch × masks::disc, foreshorten,
/// cast to f32), and the PSFs of both: the plugin's PSF job without its
/// mask crossing the bus.
#[test]
fn gpu_masks_and_their_psfs_match_the_cpu_pipeline() {
    use bevy_windshield_diffraction::gpu::GpuPsf;
    use windshield_optics::glass::oblique::{ObliqueView, foreshorten};
    use windshield_optics::{Field, Grid, masks};
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let n = 256;
    let mut gpu = GpuResidue::new(&kernels);
    let plan = GpuPsf::new_batched(&kernels, n, 3).expect("plans");
    let views = [
        ObliqueView::NORMAL,
        ObliqueView { incidence_rad: 30f64.to_radians(), azimuth_rad: 20f64.to_radians() },
        ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() },
    ];
    gpu.sync(&queue, &wipers).expect("syncs");
    let layout = wipers.micro_patch_layout(center, PUPIL_M, n).expect("fast");
    let mut cpu_masks = Vec::new();
    // All three masks in one encoder and one submission: each pupil pass
    // reads its own view's parameters through the stage.
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let mut stage = ParamStage::new(&kernels);
    for (slot, view) in views.iter().enumerate() {
        gpu.encode(&mut stage, &mut encoder, &layout, None, 550e-9).expect("records");
        gpu.encode_pupil_mask(&mut stage, &mut encoder, n, *view, plan.mask_buffer(), slot).expect("records");
        let patch = wipers.micro_patch(center, PUPIL_M, n, None, 550e-9).expect("runs");
        let pupil = masks::disc(n, n as f64, 2);
        let data = patch.data().iter().zip(&pupil).map(|(t, p)| t * *p).collect();
        let mask = Field::try_new(Grid::try_new(n, PUPIL_M / n as f64).expect("grid"), data).expect("field");
        cpu_masks.push(foreshorten(&mask, *view).expect("foreshortens").cast::<f32>());
    }
    stage.submit(&queue, [encoder.finish()]);
    let on_device = read_buffer(&kernels, &queue, plan.mask_buffer(), (views.len() * n * n * 8) as u64);
    for (slot, cpu) in cpu_masks.iter().enumerate() {
        let got = &on_device[slot * n * n..(slot + 1) * n * n];
        let (err, at) = worst(got, cpu.data().iter().map(|t| [t.re as f64, t.im as f64]));
        println!("view {:?}: mask worst {err:.2e} at {at}", views[slot]);
        assert!(err <= 1e-5, "view {:?}: the mask differs by {err:e} at {at}", views[slot]);
    }
    // The PSFs from the masks in place, against the same plan fed the CPU's.
    let pitch = PUPIL_M / n as f64;
    let resident = plan.psf_batch_on_device_blocking(&queue, views.len(), pitch, 589e-9, 0.7, true).expect("runs");
    assert_eq!(plan.last_work().upload_bytes, (n * 8 + 16) as u64, "only the chirp table and the parameters");
    let data: Vec<Vec<[f32; 2]>> = cpu_masks.iter().map(|m| m.data().iter().map(|z| [z.re, z.im]).collect()).collect();
    let refs: Vec<&[[f32; 2]]> = data.iter().map(|v| v.as_slice()).collect();
    let uploaded = plan.psf_batch_blocking(&queue, &refs, pitch, 589e-9, 0.7, true).expect("runs");
    for (slot, (r, u)) in resident.iter().zip(&uploaded).enumerate() {
        let peak = u.iter().cloned().fold(0f32, f32::max) as f64;
        let err = r.iter().zip(u).map(|(a, b)| (*a as f64 - *b as f64).abs()).fold(0.0, f64::max);
        println!("view {slot}: PSF worst {:.2e} of its peak", err / peak);
        assert!(err <= 1e-5 * peak, "view {slot}: PSF differs by {:e} of its peak", err / peak);
    }
}
