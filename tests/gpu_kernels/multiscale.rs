//! The multi-scale PSF on the GPU (`GpuMultiScale`) against the optics
//! crate's `multiscale_psf` on the CPU (f64), the reference: the glare as
//! drawn (core excluded) within 1e-5 of its peak at every sample, and its
//! scalars, for the plugin's default, two blades' streaks at once, the
//! pupil's own diffraction kept, the colour base wavelength (7200-sample
//! rows), and seen through raked glass; several PSFs recorded into one
//! encoder and one submission, each with its own parameters; and the
//! refusals by name. The focused observer's are in `multiscale_focused`,
//! unstreaked glass in `multiscale_unstreaked`.

use super::support::{device, read_buffer};
use bevy_windshield_diffraction::gpu::{GpuKernels, GpuMultiScale, GpuResidue, ParamStage, Seen};
use windshield_optics::glass::oblique::{ObliqueView, foreshorten_glare};
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;

/// The worst |GPU − CPU| over the CPU's peak, and where.
pub(super) fn worst_over_peak(gpu: &[f32], cpu: &[f64]) -> (f64, usize, f64) {
    assert_eq!(gpu.len(), cpu.len());
    let peak = cpu.iter().cloned().fold(0.0, f64::max);
    let (mut worst, mut at) = (0.0f64, 0);
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        assert!(g.is_finite(), "sample {i}: GPU {g}");
        let d = (*g as f64 - c).abs();
        if d > worst {
            (worst, at) = (d, i);
        }
    }
    (worst / peak, at, peak)
}

/// The X, Y, Z weights of a halogen lamp (CIE illuminant A) over 8
/// wavelengths from 380 to 780 nm, as the balanced preset takes them.
pub(super) fn halogen_weights() -> Vec<(f64, [f64; 3])> {
    use windshield_optics::spectral::{Band, SourceSpectrum, xyz_weights};
    let band = Band::try_new(380e-9, 780e-9, 8).expect("a band");
    xyz_weights(&band, &SourceSpectrum::IlluminantA)
}

/// The CPU's colour glare seen along `view`, linear Rec.709 interleaved:
/// `base` (the far field at the shortest wavelength) rescaled per
/// wavelength into X, Y, Z, each foreshortened, then the matrix.
pub(super) fn colour_reference(
    base: &windshield_optics::multiscale::GlareGrid,
    wavelength_m: f64,
    weights: &[(f64, [f64; 3])],
    view: ObliqueView,
) -> Vec<f64> {
    use windshield_optics::spectral::cie::xyz_to_linear_rec709;
    use windshield_optics::spectral::rescale::rescaled_xyz;
    let n = base.n;
    let (xyz, _) = rescaled_xyz(&base.psf_sr, n, wavelength_m, weights);
    let v: Vec<Vec<f64>> =
        xyz.iter().map(|c| foreshorten_glare(c, n, base.angular_pitch_rad, view).expect("foreshortens").0).collect();
    (0..n * n).flat_map(|k| xyz_to_linear_rec709([v[0][k], v[1][k], v[2][k]])).collect()
}

#[allow(clippy::too_many_arguments)]
pub(super) fn check(
    kernels: &GpuKernels,
    queue: &wgpu::Queue,
    gpu: &mut GpuMultiScale,
    wipers: &WiperSystem,
    center: [f64; 2],
    ms: &MultiScale,
    view: ObliqueView,
    label: &str,
) {
    let mut residue = GpuResidue::new(kernels);
    let work = gpu.run(queue, &mut residue, wipers, center, ms, &Seen::along(view)).expect("runs on the GPU");
    assert_eq!(work.readbacks, 0, "{label}: nothing read back");
    let got = gpu.read_blocking(queue).expect("reads back");
    let want = multiscale_psf(wipers, center, ms).expect("the CPU PSF");
    let (err, at, peak) = worst_over_peak(&got.glass_sr, &want.psf_sr);
    let n = want.n;
    println!(
        "{label}: worst |GPU − CPU| {err:.2e} × peak ({peak:.3e} sr⁻¹) at ({}, {}); {} dispatches, {} bytes up",
        at / n,
        at % n,
        work.dispatches,
        work.upload_bytes
    );
    assert!(err <= 1e-5, "{label}: the glass's glare differs by {err:e} × peak at ({}, {})", at / n, at % n);
    // The glare is a streak, not empty: many samples hold a part of it.
    let lit = want.psf_sr.iter().filter(|v| **v > 1e-3 * peak).count();
    assert!(lit > 100, "{label}: only {lit} samples above 1e-3 of the peak");
    let rel = |g: f32, c: f64| (g as f64 - c).abs() / c.abs().max(1e-30);
    assert!(rel(got.transmitted_fraction, want.transmitted_fraction) < 1e-5, "{label}: transmitted");
    assert!(
        rel(got.glare_fraction, want.glare_fraction()) < 1e-4,
        "{label}: glare {} vs {}",
        got.glare_fraction,
        want.glare_fraction()
    );
    assert!((got.core_fraction as f64 - want.core_fraction).abs() < 1e-5, "{label}: core");
    let (fore, _) = foreshorten_glare(&want.psf_sr, n, want.angular_pitch_rad, view).expect("foreshortens");
    let (err, at, _) = worst_over_peak(&got.view_sr, &fore);
    println!("{label}: seen along the ray, worst {err:.2e} × peak at ({}, {})", at / n, at % n);
    assert!(err <= 1e-5, "{label}: the view's glare differs by {err:e} × peak at ({}, {})", at / n, at % n);
}

#[test]
fn gpu_multiscale_psf_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuMultiScale::new(&kernels);
    let center = wipers.default_patch_center_m();
    let normal = ObliqueView::NORMAL;
    let raked = ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() };
    check(&kernels, &queue, &mut gpu, &wipers, center, &MultiScale::DEFAULT, normal, "default");
    check(&kernels, &queue, &mut gpu, &wipers, center, &MultiScale::DEFAULT, raked, "default, raked");
    let airy = MultiScale { pupil_diffraction: true, ..MultiScale::DEFAULT };
    check(&kernels, &queue, &mut gpu, &wipers, center, &airy, normal, "pupil diffraction");
    let blue = MultiScale { wavelength_m: 380e-9, ..MultiScale::DEFAULT };
    check(&kernels, &queue, &mut gpu, &wipers, center, &blue, raked, "380 nm");
    // Swept by both blades: two streaks.
    let wipers = WiperSystem::night_after_rain(11);
    let crossing = [0.86, 0.30];
    assert_eq!(wipers.streak_directions(crossing).len(), 2);
    check(&kernels, &queue, &mut gpu, &wipers, crossing, &MultiScale::DEFAULT, normal, "two blades");
}

/// In colour (the balanced preset's 8 wavelengths of a halogen lamp from
/// the 380 nm far field): linear Rec.709 seen along the ray against the
/// optics crate's rescale, foreshortening and matrix, within 1e-5 of the
/// brightest channel's peak.
#[test]
fn gpu_multiscale_colour_matches_the_cpu() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let weights = halogen_weights();
    let ms = MultiScale { wavelength_m: 380e-9, ..MultiScale::DEFAULT };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    for view in
        [ObliqueView::NORMAL, ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() }]
    {
        let seen = Seen { view, colour: Some(&weights), eye: None };
        let work = gpu.run(&queue, &mut residue, &wipers, center, &ms, &seen).expect("runs");
        let got = gpu.read_blocking(&queue).expect("reads back");
        let base = multiscale_psf(&wipers, center, &ms).expect("the CPU PSF");
        let n = base.n;
        let want = colour_reference(&base, ms.wavelength_m, &weights, view);
        assert_eq!(got.rgb_view_sr.len(), 3 * n * n);
        let (err, at, peak) = worst_over_peak(&got.rgb_view_sr, &want);
        println!(
            "colour, incidence {:.0}°: worst {err:.2e} × peak ({peak:.3e}) at sample {}, channel {}; {} dispatches, {} bytes up",
            view.incidence_rad.to_degrees(),
            at / 3,
            at % 3,
            work.dispatches,
            work.upload_bytes
        );
        assert!(err <= 1e-5, "colour: off by {err:e} × peak at sample {} channel {}", at / 3, at % 3);
        // A colour, not three copies of one channel: the red streak reaches
        // farther than the blue one.
        let (r, b): (f64, f64) = (0..n * n).fold((0.0, 0.0), |(r, b), k| (r + want[3 * k], b + want[3 * k + 2]));
        assert!(r > 1.2 * b, "a halogen lamp's glare is redder than it is blue ({r} against {b})");
    }
}

/// With the eye's own glare (CIE 146, a 60-year-old's eye), monochrome and
/// raked: the glass's glare seen along the ray plus the eye's term from
/// 0.1° to the reach, of the light the pupil passes, within 1e-5 of the peak.
#[test]
fn gpu_multiscale_adds_the_eyes_glare_as_the_cpu_does() {
    use windshield_optics::straylight::Eye;
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let center = wipers.default_patch_center_m();
    let eye = Eye::try_new(60.0, 1.0).expect("an eye");
    let view = ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() };
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let ms = MultiScale::DEFAULT;
    gpu.run(&queue, &mut residue, &wipers, center, &ms, &Seen { view, colour: None, eye: Some(eye) }).expect("runs");
    let got = gpu.read_blocking(&queue).expect("reads back");
    let base = multiscale_psf(&wipers, center, &ms).expect("the CPU PSF");
    let n = base.n;
    let (mut want, pitch) = foreshorten_glare(&base.psf_sr, n, base.angular_pitch_rad, view).expect("foreshortens");
    let c = (n / 2) as f64;
    let mut added = 0.0;
    for (k, w) in want.iter_mut().enumerate() {
        let theta = ((k / n) as f64 - c).hypot((k % n) as f64 - c) * pitch;
        if theta.to_degrees() >= 0.1 && theta <= pitch * c {
            let v = eye.psf_sr(theta.to_degrees()).expect("in range") * base.transmitted_fraction;
            *w += v;
            added += v;
        }
    }
    let (err, at, peak) = worst_over_peak(&got.view_sr, &want);
    println!(
        "eye's glare: worst {err:.2e} × peak ({peak:.3e}) at ({}, {}); the eye adds {added:.3e} sr⁻¹ in all",
        at / n,
        at % n
    );
    assert!(err <= 1e-5, "eye's glare: off by {err:e} × peak at ({}, {})", at / n, at % n);
    // The eye's term is there: the glare beside the streak, where the glass
    // adds nothing, is the eye's.
    assert!(added > 1e-3 * peak && got.view_sr.iter().filter(|v| **v > 0.0).count() > n * n / 2);
}

#[test]
fn gpu_multiscale_refuses_what_it_does_not_compute_by_name() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let center = wipers.default_patch_center_m();
    let normal = ObliqueView::NORMAL;
    // The focused observer in more bands than the GPU takes row groups.
    let focused = MultiScale { observer_distance_m: 0.7, core_n: 32, level_ratio: 1.5, ..MultiScale::DEFAULT };
    assert!(focused.level_edges_rad().len() - 1 > bevy_windshield_diffraction::gpu::MAX_ROW_GROUPS);
    let err =
        gpu.run(&queue, &mut residue, &wipers, center, &focused, &Seen::along(normal)).expect_err("too many bands");
    assert!(err.contains("bands of angles"), "{err}");
    let odd = MultiScale { line_rows: 7, ..MultiScale::DEFAULT };
    let err = gpu.run(&queue, &mut residue, &wipers, center, &odd, &Seen::along(normal)).expect_err("7 rows");
    assert!(err.contains("line_rows = 7"), "{err}");
    let bad = MultiScale { out_n: 100, ..MultiScale::DEFAULT };
    let err =
        gpu.run(&queue, &mut residue, &wipers, center, &bad, &Seen::along(normal)).expect_err("not a power of two");
    assert!(err.contains("out_n"), "{err}");
    // Unstreaked glass with residue under its sub-patches in more levels
    // than the sub-patch passes hold (17: a 20° reach at a ratio of 1.5
    // from a 32² level 0); fewer: `multiscale_unstreaked`.
    let arm = wipers.wipers()[0].arm;
    let angle = arm.park_angle_rad - 1e-3 / 0.4;
    let past = [arm.pivot_m[0] + 0.4 * angle.cos(), arm.pivot_m[1] + 0.4 * angle.sin()];
    let deep = MultiScale { core_n: 32, reach_rad: 20f64.to_radians(), level_ratio: 1.5, ..MultiScale::DEFAULT };
    assert!(deep.level_edges_rad().len() - 1 > 12);
    let err = gpu.run(&queue, &mut residue, &wipers, past, &deep, &Seen::along(normal)).expect_err("17 levels");
    assert!(err.contains("levels of sub-patches"), "{err}");
    let none: &[(f64, [f64; 3])] = &[];
    let err = gpu
        .run(
            &queue,
            &mut residue,
            &wipers,
            center,
            &MultiScale::DEFAULT,
            &Seen { colour: Some(none), ..Seen::along(normal) },
        )
        .expect_err("no colour");
    assert!(err.contains("0 wavelengths"), "{err}");
    // A refusal leaves the device able to run the next PSF.
    gpu.run(&queue, &mut residue, &wipers, center, &MultiScale::DEFAULT, &Seen::along(normal))
        .expect("runs after refusals");
    assert!(gpu.read_blocking(&queue).expect("reads").glare_fraction > 0.0);
}

/// Three PSFs of different glass points, views and colours recorded into
/// one encoder, their parameters through one stage, one submission (what
/// the plugin does with a frame's sources): each one's glare, copied out
/// before the next is recorded, is the CPU's for its own inputs.
#[test]
fn psfs_recorded_into_one_submission_each_read_their_own_parameters() {
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let c = wipers.default_patch_center_m();
    let weights = halogen_weights();
    let raked = ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() };
    let tilted = ObliqueView { incidence_rad: 35f64.to_radians(), azimuth_rad: 25f64.to_radians() };
    let cases = [
        ([c[0], c[1]], ObliqueView::NORMAL, None),
        ([c[0] + 0.08, c[1] - 0.05], raked, Some(&weights[..])),
        ([c[0] - 0.12, c[1] + 0.04], tilted, None),
    ];
    let ms = MultiScale::DEFAULT;
    let n = ms.out_n;
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut residue = GpuResidue::new(&kernels);
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let mut copies = Vec::new();
    for (center, view, colour) in cases {
        let ms = MultiScale { wavelength_m: if colour.is_some() { 380e-9 } else { ms.wavelength_m }, ..ms };
        let seen = Seen { view, colour, eye: None };
        gpu.encode(&queue, &mut stage, &mut encoder, &mut residue, &wipers, center, &ms, &seen).expect("records");
        // The glare seen along the ray: linear Rec.709 in colour, the one
        // channel otherwise.
        let (buffer, len) = match colour {
            Some(_) => (gpu.rgb_view_buffer().expect("encoded in colour"), 3 * n * n),
            None => (gpu.view_buffer().expect("encoded"), n * n),
        };
        let copy = kernels.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("test:view_copy"),
            size: (len * 4) as u64,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(buffer, 0, &copy, 0, (len * 4) as u64);
        copies.push((copy, len, center, view, ms, colour));
    }
    assert!(stage.staged_bytes() > 0, "the parameters wait in the stage until the submission");
    let odd = stage
        .write(&mut encoder, gpu.stats_buffer().expect("encoded"), 0, &[1, 2, 3])
        .expect_err("not a multiple of 4");
    assert!(odd.contains("multiples of 4"), "{odd}");
    stage.submit(&queue, [encoder.finish()]);
    assert_eq!(stage.staged_bytes(), 0);
    for (i, (copy, len, center, view, ms, colour)) in copies.iter().enumerate() {
        // Read as pairs of f32: the buffer's samples in order.
        let got: Vec<f32> = read_buffer(&kernels, &queue, copy, (len * 4) as u64).into_iter().flatten().collect();
        let base = multiscale_psf(&wipers, *center, ms).expect("the CPU PSF");
        let want: Vec<f64> = match colour {
            Some(w) => colour_reference(&base, ms.wavelength_m, w, *view),
            None => foreshorten_glare(&base.psf_sr, n, base.angular_pitch_rad, *view).expect("foreshortens").0,
        };
        let (err, at, peak) = worst_over_peak(&got, &want);
        println!("batched PSF {i}: worst {err:.2e} × peak ({peak:.3e} sr⁻¹) at value {at}");
        assert!(err <= 1e-5, "PSF {i} of the batch differs from its own CPU PSF by {err:e} × peak at value {at}");
    }
}

/// A frame's worth of PSFs through `encode_batch`: three shapes (the
/// default, its colour base wavelength's longer rows, and twice its reach,
/// as a widened source has: one more than the plans kept), colour and
/// monochrome mixed, raked and straight, more of one shape than a chunk
/// holds. Each
/// one's glare, copied out when its chunk hands it over, has the bits it
/// has when recorded alone, and the batch records far fewer dispatches.
#[test]
fn a_batch_of_psfs_has_the_bits_of_each_recorded_alone() {
    use bevy_windshield_diffraction::gpu::MsItem;
    use bevy_windshield_diffraction::gpu::multiscale::MAX_MS_BATCH;
    let Some((kernels, queue)) = device() else { return };
    let wipers = WiperSystem::night_after_rain(7);
    let c = wipers.default_patch_center_m();
    let weights = halogen_weights();
    let raked = ObliqueView { incidence_rad: 62f64.to_radians(), azimuth_rad: -70f64.to_radians() };
    let near = MultiScale::DEFAULT;
    let wide = MultiScale { reach_rad: 2.0 * near.reach_rad, ..near };
    let blue_near = MultiScale { wavelength_m: 380e-9, ..near };
    let count = 2 * MAX_MS_BATCH + 4;
    let cases: Vec<(MultiScale, [f64; 2], ObliqueView, Option<&[(f64, [f64; 3])]>)> = (0..count)
        .map(|i| {
            let center = [c[0] + 0.01 * i as f64 - 0.08, c[1] + 0.004 * (i % 5) as f64];
            let view = if i % 2 == 0 { raked } else { ObliqueView::NORMAL };
            match i % 4 {
                // A colour PSF's base far field is the shortest wavelength's.
                1 => (blue_near, center, view, Some(&weights[..])),
                3 => (wide, center, view, None),
                _ => (near, center, view, None),
            }
        })
        .collect();
    let copy_of = |encoder: &mut wgpu::CommandEncoder, buffer: &wgpu::Buffer, offset: u64, len: usize| {
        let copy = kernels.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("test:view_copy"),
            size: (len * 4) as u64,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(buffer, offset * 4, &copy, 0, (len * 4) as u64);
        copy
    };
    let read = |copy: &wgpu::Buffer, len: usize| -> Vec<u32> {
        read_buffer(&kernels, &queue, copy, (len * 4) as u64).into_iter().flatten().map(f32::to_bits).collect()
    };

    // Alone: one PSF an encoder and a submission.
    let mut residue = GpuResidue::new(&kernels);
    let mut alone = Vec::new();
    let mut alone_dispatches = 0;
    for (ms, center, view, colour) in &cases {
        let mut gpu = GpuMultiScale::new(&kernels);
        let seen = Seen { view: *view, colour: *colour, eye: None };
        alone_dispatches += gpu.run(&queue, &mut residue, &wipers, *center, ms, &seen).expect("runs").dispatches;
        let got = gpu.read_blocking(&queue).expect("reads");
        alone.push(if colour.is_some() { got.rgb_view_sr } else { got.view_sr });
    }

    // Batched: every PSF in one encoder, copied out chunk by chunk.
    let items: Vec<MsItem> = cases
        .iter()
        .map(|(ms, center, view, colour)| MsItem {
            wipers: &wipers,
            center_m: *center,
            ms,
            seen: Seen { view: *view, colour: *colour, eye: None },
        })
        .collect();
    let mut gpu = GpuMultiScale::new(&kernels);
    let mut stage = ParamStage::new(&kernels);
    let mut encoder = kernels.device().create_command_encoder(&Default::default());
    let mut copies: Vec<Option<(wgpu::Buffer, usize)>> = (0..count).map(|_| None).collect();
    let mut chunks = Vec::new();
    let works = gpu.encode_batch(&queue, &mut stage, &mut encoder, &mut residue, &items, |_, encoder, chunk| {
        chunks.push(chunk.psfs.len());
        for psf in &chunk.psfs {
            let n2 = chunk.out_n * chunk.out_n;
            let at = chunk.view_offset(psf) as u64;
            copies[psf.item] = Some(if psf.colour {
                (copy_of(encoder, chunk.rgb_view, 3 * at, 3 * n2), 3 * n2)
            } else {
                (copy_of(encoder, chunk.view, at, n2), n2)
            });
        }
        Ok(())
    });
    stage.submit(&queue, [encoder.finish()]);
    let batch_dispatches: u32 = works.iter().map(|w| w.as_ref().expect("recorded").dispatches).sum();
    println!("chunks {chunks:?}; dispatches alone {alone_dispatches}, batched {batch_dispatches}");
    assert_eq!(chunks.iter().sum::<usize>(), count);
    assert!(chunks.len() >= 4 && chunks[0] == MAX_MS_BATCH, "three shapes, the first over a chunk: {chunks:?}");
    for (i, (copy, want)) in copies.iter().zip(&alone).enumerate() {
        let (copy, len) = copy.as_ref().expect("every PSF was handed over");
        let got = read(copy, *len);
        let want: Vec<u32> = want.iter().map(|v| v.to_bits()).collect();
        let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
        assert_eq!(
            differ,
            0,
            "PSF {i} ({:?}): {differ} of {len} values differ from its PSF alone",
            cases[i].3.is_some()
        );
        assert!(got.iter().any(|&b| f32::from_bits(b) > 0.0), "PSF {i} has glare");
    }
    assert!(
        batch_dispatches * 2 < alone_dispatches,
        "batched {batch_dispatches} dispatches against {alone_dispatches} alone"
    );
}
