//! The focused observer's multi-scale PSF on the GPU (`GpuMultiScale`, a
//! row group a band of angles, each band's rows from the glass its light
//! leaves, on each side of the source, each set's own mean removed)
//! against the optics crate's `multiscale_psf` on the CPU (f64): the glare
//! as drawn (core excluded) within 1e-5 of its peak at every sample, its
//! scalars, and its view along the ray; for the reference preset's eye at
//! 0.7 m (and its 20° reach, as a bright source's is widened, 512² drawn),
//! the driver-assistance camera (a 3 mm pupil 5 cm behind the glass, its
//! aperture's diffraction kept), two blades' streaks at once, raked glass,
//! and in colour. Its glare differs from the footprint's where it
//! should: the check is not of one PSF against itself.

use super::multiscale::{check, colour_reference, halogen_weights, worst_over_peak};
use super::support::device;
use bevy_windshield_diffraction::gpu::{GpuMultiScale, GpuResidue, Seen};
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;

fn raked() -> ObliqueView {
    ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() }
}

#[test]
fn gpu_focused_observer_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let mut gpu = GpuMultiScale::new(&kernels);
    let eye = MultiScale { observer_distance_m: 0.7, ..MultiScale::DEFAULT };
    // The bands' rows come from glass the footprint's do not: the two
    // glares differ well beyond the check's tolerance.
    let near = multiscale_psf(&wipers, center, &MultiScale::DEFAULT).expect("the footprint's PSF");
    let far = multiscale_psf(&wipers, center, &eye).expect("the focused observer's PSF");
    let (differ, _, _) = worst_over_peak(&far.psf_sr.iter().map(|v| *v as f32).collect::<Vec<_>>(), &near.psf_sr);
    assert!(differ > 1e-3, "the focused observer's glare is the footprint's ({differ:e} × peak apart)");
    check(&kernels, &queue, &mut gpu, &wipers, center, &eye, ObliqueView::NORMAL, "focused, 0.7 m");
    check(&kernels, &queue, &mut gpu, &wipers, center, &eye, raked(), "focused, 0.7 m, raked");
    // Bands narrower than their blends (levels 1.4 apart, less than 1/0.7):
    // each band's weight is its rise less the next one's, as on the CPU.
    let narrow = MultiScale { level_ratio: 1.5, reach_rad: 5.38 * eye.level_edges_rad()[0], ..eye };
    let edges = narrow.level_edges_rad();
    assert!(edges.len() > 3 && edges.windows(2).all(|e| e[1] / e[0] < 1.0 / 0.7), "{edges:?}");
    check(&kernels, &queue, &mut gpu, &wipers, center, &narrow, ObliqueView::NORMAL, "focused, bands overlapping");
    // A bright source's widened reach: more bands, the outer ones' rows
    // far from the footprint, rows of over 20 000 samples.
    let wide = MultiScale { reach_rad: 20f64.to_radians(), out_n: 512, core_n: 256, ..eye };
    check(&kernels, &queue, &mut gpu, &wipers, center, &wide, ObliqueView::NORMAL, "focused, 0.7 m, 20° reach");
    let camera =
        MultiScale { pupil_m: 3e-3, observer_distance_m: 0.05, pupil_diffraction: true, ..MultiScale::DEFAULT };
    check(&kernels, &queue, &mut gpu, &wipers, center, &camera, ObliqueView::NORMAL, "driver-assistance camera");
    let wipers = WiperSystem::night_after_rain(11);
    let crossing = [0.86, 0.30];
    assert_eq!(wipers.streak_directions(crossing).len(), 2);
    check(&kernels, &queue, &mut gpu, &wipers, crossing, &eye, ObliqueView::NORMAL, "focused, two blades");
}

/// The reference preset's colour (16 wavelengths here 8, from the 380 nm
/// far field) through the focused observer's rows: linear Rec.709 seen
/// along the ray within 1e-5 of the brightest channel's peak.
#[test]
fn gpu_focused_observer_in_colour_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let weights = halogen_weights();
    let ms = MultiScale { wavelength_m: 380e-9, observer_distance_m: 0.7, ..MultiScale::DEFAULT };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let seen = Seen { view: raked(), colour: Some(&weights), eye: None };
    let work = gpu.run(&queue, &mut residue, &wipers, center, &ms, &seen).expect("runs");
    assert_eq!(work.readbacks, 0, "nothing read back");
    let got = gpu.read_blocking(&queue).expect("reads back");
    let base = multiscale_psf(&wipers, center, &ms).expect("the CPU PSF");
    let want = colour_reference(&base, ms.wavelength_m, &weights, raked());
    let (err, at, peak) = worst_over_peak(&got.rgb_view_sr, &want);
    println!(
        "focused, colour: worst {err:.2e} × peak ({peak:.3e}) at sample {}, channel {}; {} dispatches, {} bytes up",
        at / 3,
        at % 3,
        work.dispatches,
        work.upload_bytes
    );
    assert!(err <= 1e-5, "focused, colour: off by {err:e} × peak at sample {} channel {}", at / 3, at % 3);
}

/// Glass points whose patches or rows cross the end of a blade's sweep
/// (found by a scan of 67 streaked points, where they were the only two
/// beyond 1e-5 of the peak: 3.2e-4 and 1.6e-4 before the residue's table
/// of A(s) held its points beyond the sweep's ends), from the footprint and
/// for the focused observer.
#[test]
fn gpu_multiscale_matches_the_cpu_across_the_end_of_a_sweep() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuMultiScale::new(&kernels);
    let eye = MultiScale { observer_distance_m: 0.7, ..MultiScale::DEFAULT };
    let normal = ObliqueView::NORMAL;
    check(&kernels, &queue, &mut gpu, &wipers, [0.15, 0.32], &MultiScale::DEFAULT, normal, "footprint, sweep's end");
    check(&kernels, &queue, &mut gpu, &wipers, [0.15, 0.32], &eye, normal, "focused, sweep's end");
    check(&kernels, &queue, &mut gpu, &wipers, [0.85, 0.22], &eye, normal, "focused, a band's rows across the end");
}
