//! The multi-scale PSF on the GPU where no blade has streaked the glass:
//! the CPU's `multiscale_psf` averages sub-patches beyond level 0 there, and
//! where every one of them is clear glass their mean-removed light is zero,
//! so the GPU draws level 0 and the clean pupil's Airy tail with no rows.
//! Against the CPU in f64 (the glare as drawn within 1e-5 of its peak, its
//! scalars, its view along the ray): on new glass from the pupil's
//! footprint, straight and raked, for the focused observer and in colour,
//! and beyond both blades' reach after a night's rain; with the mean field
//! removed, nothing. Where residue lies under the sub-patches, the GPU
//! averages them as the CPU does (`multiscale_sub.wgsl`): alone, focused,
//! in colour, and batched with PSFs of other shapes.

use super::multiscale::{check, colour_reference, halogen_weights, worst_over_peak};
use super::support::{device, read_buffer};
use bevy_windshield_diffraction::gpu::{GpuMultiScale, GpuResidue, Seen};
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;

/// Tandem wipers that have never run: clear glass everywhere.
fn new_glass() -> WiperSystem {
    WiperSystem::try_new(&[WiperSystem::driver_arm(), WiperSystem::passenger_tandem_arm()], [1.4, 0.75], 7)
        .expect("a wiper system")
}

fn raked() -> ObliqueView {
    ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() }
}

/// The pupil's own diffraction kept (what a camera's aperture gives): the
/// Airy pattern in level 0 and its ring-averaged tail beyond.
fn airy(ms: MultiScale) -> MultiScale {
    MultiScale { pupil_diffraction: true, ..ms }
}

#[test]
fn gpu_multiscale_on_clear_unstreaked_glass_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let glass = new_glass();
    let center = glass.default_patch_center_m();
    assert!(glass.streak_directions(center).is_empty(), "no blade has streaked new glass");
    let ms = airy(MultiScale::DEFAULT);
    // The CPU takes the sub-patches' path here, not the rows'.
    let levels = ms.level_edges_rad().len() - 1;
    assert!(levels >= 1, "the default reaches beyond level 0");
    let cpu = multiscale_psf(&glass, center, &ms).expect("the CPU PSF");
    assert_eq!(cpu.ffts, 1 + levels * ms.sub_patches, "the CPU averaged sub-patches");
    check(&kernels, &queue, &mut gpu, &glass, center, &ms, ObliqueView::NORMAL, "new glass");
    check(&kernels, &queue, &mut gpu, &glass, center, &ms, raked(), "new glass, raked");
    let focused = airy(MultiScale { observer_distance_m: 0.7, ..MultiScale::DEFAULT });
    check(&kernels, &queue, &mut gpu, &glass, center, &focused, ObliqueView::NORMAL, "new glass, focused 0.7 m");
    // Levels narrower than their blends (1.4 apart, less than 1/0.7): the
    // CPU's weights beyond level 0 still sum to the one rise the tail takes.
    let narrow =
        airy(MultiScale { level_ratio: 1.5, reach_rad: 5.38 * ms.level_edges_rad()[0], ..MultiScale::DEFAULT });
    let edges = narrow.level_edges_rad();
    assert!(edges.len() > 3 && edges.windows(2).all(|e| e[1] / e[0] < 1.0 / 0.7), "{edges:?}");
    check(&kernels, &queue, &mut gpu, &glass, center, &narrow, raked(), "new glass, levels overlapping");
    // After a night's rain, in the top corner beyond both blades' reach.
    let rained = WiperSystem::night_after_rain(7);
    let corner = [1.38, 0.72];
    assert!(rained.streak_directions(corner).is_empty(), "the corner is unstreaked");
    check(&kernels, &queue, &mut gpu, &rained, corner, &ms, raked(), "beyond the blades");
}

/// With the mean field removed (the eye's presets: the light the residue
/// scatters), clear glass glares not at all, on both devices.
#[test]
fn gpu_multiscale_on_clear_glass_without_the_pupils_diffraction_draws_nothing() {
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let glass = new_glass();
    let center = glass.default_patch_center_m();
    let scale = multiscale_psf(&glass, center, &airy(MultiScale::DEFAULT)).expect("the CPU PSF");
    let peak = scale.psf_sr.iter().cloned().fold(0.0, f64::max);
    let ms = MultiScale::DEFAULT;
    let cpu = multiscale_psf(&glass, center, &ms).expect("the CPU PSF");
    assert!(cpu.psf_sr.iter().all(|v| *v == 0.0), "the CPU draws no glare on clear glass");
    let work = gpu.run(&queue, &mut residue, &glass, center, &ms, &Seen::along(raked())).expect("runs on the GPU");
    assert_eq!(work.readbacks, 0);
    let got = gpu.read_blocking(&queue).expect("reads back");
    let worst = got.glass_sr.iter().chain(&got.view_sr).map(|v| v.abs() as f64).fold(0.0, f64::max);
    println!("clear glass, mean removed: the GPU's largest sample {:.2e} × the Airy glare's peak", worst / peak);
    assert!(worst <= 1e-5 * peak, "the GPU draws {worst:e} sr⁻¹ on clear glass ({:e} × peak)", worst / peak);
    assert!((got.core_fraction as f64 - cpu.core_fraction).abs() < 1e-5, "all the light in the core");
}

/// In colour (8 wavelengths of a halogen lamp from the 380 nm far field),
/// seen along a raked ray, against the optics crate's rescale,
/// foreshortening and matrix.
#[test]
fn gpu_multiscale_on_clear_glass_in_colour_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let glass = new_glass();
    let center = glass.default_patch_center_m();
    let weights = halogen_weights();
    let ms = airy(MultiScale { wavelength_m: 380e-9, ..MultiScale::DEFAULT });
    let seen = Seen { view: raked(), colour: Some(&weights), eye: None };
    gpu.run(&queue, &mut residue, &glass, center, &ms, &seen).expect("runs on the GPU");
    let got = gpu.read_blocking(&queue).expect("reads back");
    let base = multiscale_psf(&glass, center, &ms).expect("the CPU PSF");
    let want = colour_reference(&base, ms.wavelength_m, &weights, raked());
    let (err, at, peak) = worst_over_peak(&got.rgb_view_sr, &want);
    println!("clear glass in colour: worst {err:.2e} × peak ({peak:.3e}) at sample {}, channel {}", at / 3, at % 3);
    assert!(err <= 1e-5, "clear glass in colour: off by {err:e} × peak at sample {} channel {}", at / 3, at % 3);
}

/// Just outside the driver's sweep: `r` m from its pivot, 1 mm past its
/// parked edge, where no blade streaked the centre but residue lies under
/// some of the sub-patches the CPU averages.
fn past_the_parked_edge(rained: &WiperSystem, r: f64) -> [f64; 2] {
    let arm = rained.wipers()[0].arm;
    let angle = arm.park_angle_rad - 1e-3 / r;
    let edge = [arm.pivot_m[0] + r * angle.cos(), arm.pivot_m[1] + r * angle.sin()];
    assert!(rained.streak_directions(edge).is_empty(), "the centre is unstreaked");
    edge
}

/// Past a sweep's parked edge the sub-patches hold residue: the GPU
/// averages them as the CPU does (Welch's periodograms, the tent undone,
/// each level's band), from the pupil's footprint straight and raked, for
/// the focused observer (each sub-patch weighted towards the directions
/// that look through it), with the pupil's diffraction kept, and at a
/// sub-patch side and count other than the default's.
#[test]
fn gpu_multiscale_on_unstreaked_glass_with_residue_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let rained = WiperSystem::night_after_rain(7);
    let edge = past_the_parked_edge(&rained, 0.4);
    let ms = MultiScale::DEFAULT;
    let cpu = multiscale_psf(&rained, edge, &ms).expect("the CPU PSF");
    let levels = ms.level_edges_rad().len() - 1;
    assert_eq!(cpu.ffts, 1 + levels * ms.sub_patches, "the CPU averaged sub-patches");
    assert!(cpu.psf_sr.iter().any(|v| *v > 0.0), "the CPU's sub-patches find residue");
    check(&kernels, &queue, &mut gpu, &rained, edge, &ms, ObliqueView::NORMAL, "past the sweep");
    // Level 0 holds the default's first 0.09°, under two drawn samples:
    // the glare checked above, its peak included, is the sub-patches'.
    assert!(ms.level_edges_rad()[0] / cpu.angular_pitch_rad < 2.0);
    check(&kernels, &queue, &mut gpu, &rained, edge, &ms, raked(), "past the sweep, raked");
    let focused = MultiScale { observer_distance_m: 0.7, ..MultiScale::DEFAULT };
    check(&kernels, &queue, &mut gpu, &rained, edge, &focused, raked(), "past the sweep, focused 0.7 m");
    check(&kernels, &queue, &mut gpu, &rained, edge, &airy(ms), raked(), "past the sweep, the pupil's diffraction");
    let other = MultiScale { sub_n: 32, sub_patches: 5, ..MultiScale::DEFAULT };
    check(&kernels, &queue, &mut gpu, &rained, edge, &other, raked(), "past the sweep, 5 sub-patches of 32²");
}

/// In colour (8 wavelengths of a halogen lamp from the 380 nm far field)
/// past a sweep's edge: the sub-patch levels rescaled with level 0.
#[test]
fn gpu_multiscale_on_unstreaked_glass_with_residue_in_colour_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let rained = WiperSystem::night_after_rain(7);
    let edge = past_the_parked_edge(&rained, 0.4);
    let weights = halogen_weights();
    let ms = MultiScale { wavelength_m: 380e-9, ..MultiScale::DEFAULT };
    let seen = Seen { view: raked(), colour: Some(&weights), eye: None };
    gpu.run(&queue, &mut residue, &rained, edge, &ms, &seen).expect("runs on the GPU");
    let got = gpu.read_blocking(&queue).expect("reads back");
    let base = multiscale_psf(&rained, edge, &ms).expect("the CPU PSF");
    let want = colour_reference(&base, ms.wavelength_m, &weights, raked());
    let (err, at, peak) = worst_over_peak(&got.rgb_view_sr, &want);
    println!("past the sweep in colour: worst {err:.2e} × peak ({peak:.3e}) at sample {}, channel {}", at / 3, at % 3);
    assert!(err <= 1e-5, "past the sweep in colour: off by {err:e} × peak at sample {} channel {}", at / 3, at % 3);
}

/// PSFs with and without sub-patch levels recorded into one submission
/// (two shapes, each its own passes), each as it is alone: a sub-patch
/// PSF between two streaked ones, and two sub-patch PSFs at different
/// points in one batch, each reading its own uniform and patches.
#[test]
fn sub_patch_psfs_batched_with_others_each_match_their_own() {
    use bevy_windshield_diffraction::gpu::{MsItem, ParamStage};
    let Some((kernels, queue)) = device() else { return };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let rained = WiperSystem::night_after_rain(7);
    let ms = MultiScale::DEFAULT;
    let centers = [
        rained.default_patch_center_m(),
        past_the_parked_edge(&rained, 0.4),
        past_the_parked_edge(&rained, 0.3),
        rained.default_patch_center_m(),
    ];
    let items: Vec<MsItem> =
        centers.iter().map(|&c| MsItem { wipers: &rained, center_m: c, ms: &ms, seen: Seen::along(raked()) }).collect();
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let n = ms.out_n;
    let copies: Vec<wgpu::Buffer> = (0..items.len())
        .map(|_| {
            kernels.device().create_buffer(&wgpu::BufferDescriptor {
                label: Some("test:view_copy"),
                size: (n * n * 4) as u64,
                usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
        .collect();
    let results = gpu.encode_batch(&queue, &mut stage, &mut encoder, &mut residue, &items, |_, enc, chunk| {
        for psf in &chunk.psfs {
            let at = chunk.view_offset(psf) as u64 * 4;
            enc.copy_buffer_to_buffer(chunk.view, at, &copies[psf.item], 0, (n * n * 4) as u64);
        }
        Ok(())
    });
    assert!(results.iter().all(Result::is_ok), "{results:?}");
    assert!(results[0].as_ref().is_ok_and(|w| w.readbacks == 0), "nothing read back");
    stage.submit(&queue, [encoder.finish()]);
    for (i, c) in centers.iter().enumerate() {
        let got: Vec<f32> =
            read_buffer(&kernels, &queue, &copies[i], (n * n * 4) as u64).into_iter().flatten().collect();
        let cpu = multiscale_psf(&rained, *c, &ms).expect("the CPU PSF");
        let (want, _) = foreshorten_glare(&cpu.psf_sr, n, cpu.angular_pitch_rad, raked()).expect("foreshortens");
        let (err, at, _) = worst_over_peak(&got, &want);
        println!("batched PSF {i} at {c:?}: worst {err:.2e} × peak at ({}, {})", at / n, at % n);
        assert!(err <= 1e-5, "batched PSF {i}: off by {err:e} × peak at ({}, {})", at / n, at % n);
    }
}
