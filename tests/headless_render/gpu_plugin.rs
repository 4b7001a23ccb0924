//! The plugin's GPU PSF path on a real adapter (lavapipe in CI): the
//! capability check runs when the render device appears, and a source's
//! PSF computed on the GPU matches the CPU's (rel-L2 ≤ 1e-5, max ≤ 1e-5 ×
//! peak, the GPU parity bounds of the GPU FFT's tests), read back where the
//! CPU needs it (the convolution's kernel), and baked into its atlas slot on
//! the GPU, never read back, where the glare pass draws it (the slot against
//! the CPU's drawn glare).
//! Without an adapter: skipped, except under CI, where it fails.

use bevy::camera::RenderTarget;
use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use bevy_windshield_diffraction::{GpuPsfSupport, WindshieldStats};

/// The convolution's kernel (the PSF of the glass on the view axis, with
/// `spectral` wavelengths), computed where `compute` says: Y per sample
/// (then R, G, B when spectral). A kernel is read back from the GPU: the
/// CPU turns it into the convolution's spectrum.
fn psf_with(compute: PsfCompute, method: GlareMethod, spectral: u32) -> (Vec<f32>, bool, GpuPsfSupport, bool) {
    let mut r = HeadlessRenderer::new(64, 64, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        world.spawn((
            Camera3d::default(),
            RenderTarget::Image(target.into()),
            Windshield {
                psf_compute: compute,
                method,
                spectral_samples: spectral,
                glare_reach_rad: 0.0,
                glare_mode: GlareMode::Convolution,
                ..Windshield::default()
            },
        ));
    });
    for _ in 0..20 {
        r.step().unwrap();
        let world = r.world_mut();
        let mut q = world.query::<&VisibleGlare>();
        let found = q.iter(world).find_map(|g| g.kernel.as_ref().and_then(|k| k.psf.clone()));
        if let Some(psf) = found {
            let support = r.world().resource::<GpuPsfSupport>().clone();
            let mut values = psf.intensity.clone();
            for c in psf.rgb.iter().flatten() {
                values.extend_from_slice(c);
            }
            // Timed where Bevy's device has timestamp queries.
            let timestamps = super::support::timestamps(&r);
            assert_eq!(psf.gpu_passes.is_some_and(|p| p.total_s() > 0.0), psf.on_gpu && timestamps, "GPU passes timed");
            return (values, psf.on_gpu, support, timestamps);
        }
    }
    panic!("no PSF after 20 frames");
}

#[test]
fn gpu_psfs_match_the_cpu_and_the_check_ran() {
    if !super::support::adapter_or_skip() {
        return;
    }
    // Monochrome far field and Fresnel, and the far field over 8
    // wavelengths (rescaled and summed on the GPU).
    for (method, spectral) in [(GlareMethod::Fraunhofer, 1), (GlareMethod::Fresnel, 1), (GlareMethod::Fraunhofer, 8)] {
        let (cpu, cpu_on_gpu, support, timestamps) = psf_with(PsfCompute::Cpu, method, spectral);
        eprintln!("timestamp queries on Bevy's device: {timestamps}");
        eprintln!("adapter {:?}, software {}, missing {:?}", support.adapter, support.software, support.missing);
        assert_eq!(support.missing, None, "lavapipe passes the capability check");
        assert!(!cpu_on_gpu);
        let (auto, auto_on_gpu, _, _) = psf_with(PsfCompute::Auto, method, spectral);
        assert_eq!(auto_on_gpu, !support.software, "Auto uses hardware GPUs only");
        let (gpu, on_gpu, _, _) = psf_with(PsfCompute::Gpu, method, spectral);
        assert!(on_gpu, "{method:?}: Gpu ran the transform on the GPU");
        let peak = cpu.iter().cloned().fold(0.0f32, f32::max) as f64;
        let num: f64 = gpu.iter().zip(&cpu).map(|(g, c)| (*g as f64 - *c as f64).powi(2)).sum();
        let den: f64 = cpu.iter().map(|c| (*c as f64).powi(2)).sum();
        let worst = gpu.iter().zip(&cpu).map(|(g, c)| (*g as f64 - *c as f64).abs()).fold(0.0, f64::max);
        let rel = (num / den).sqrt();
        eprintln!("{method:?}, {spectral} wavelengths: GPU vs CPU rel-L2 {rel:.2e}, max {:.2e} x peak", worst / peak);
        assert!(rel <= 1e-5 && worst <= 1e-5 * peak, "{method:?}: rel {rel:e}, max {:e} x peak", worst / peak);
        if !support.software {
            assert_eq!(auto, gpu);
        }
    }
}

/// The four sources' GPU PSFs, changing in the same frame, run as one batch
/// (one dispatch per pass) and are never read back: each is baked into its
/// atlas slot on the GPU.
/// The slot holds the CPU PSF's drawn glare (the core out, the window
/// tapered, over its peak) within the two f16 steps and the cos bound of
/// the bake's own test, and its scale (τ × the peak's share of the light)
/// the CPU's within 1e-5: the same glare, computed in two places.
/// Steps `r` until its four sources have PSFs: the renderer, and each
/// source's NDC x with its PSF, left to right.
fn four_psfs(
    r: HeadlessRenderer,
) -> (HeadlessRenderer, Vec<(f32, std::sync::Arc<bevy_windshield_diffraction::GlarePsf>)>) {
    let (r, psfs, _) = four_psfs_counted(r);
    (r, psfs)
}

/// [`four_psfs`], and the GPU batches that finished until then.
fn four_psfs_counted(
    mut r: HeadlessRenderer,
) -> (HeadlessRenderer, Vec<(f32, std::sync::Arc<bevy_windshield_diffraction::GlarePsf>)>, usize) {
    let mut batches = 0;
    for _ in 0..20 {
        r.step().unwrap();
        let world = r.world_mut();
        let (glare, stats) = world.query::<(&VisibleGlare, &WindshieldStats)>().single(world).unwrap();
        batches += stats.psf_gpu_batches;
        if glare.sources.len() == 4 && glare.sources.iter().all(|s| s.psf.is_some()) {
            let mut out: Vec<_> = glare.sources.iter().map(|s| (s.ndc.x, s.psf.clone().unwrap())).collect();
            out.sort_by(|a, b| a.0.total_cmp(&b.0));
            return (r, out, batches);
        }
    }
    panic!("no PSFs after 20 frames");
}

/// Whether sample `i` of an `n`² single window is in its core (±2
/// samples: the direct image, not drawn).
fn in_core(i: usize, n: usize) -> bool {
    let c = n / 2;
    (i / n).abs_diff(c) <= 2 && (i % n).abs_diff(c) <= 2
}

#[test]
fn baked_gpu_psfs_hold_the_cpus_glare_in_their_atlas_slots() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let drawn = |compute: PsfCompute| four_psfs_counted(super::support::four_lights(compute));
    let (_, cpu, cpu_batches) = drawn(PsfCompute::Cpu);
    let (r, gpu, gpu_batches) = drawn(PsfCompute::Gpu);
    assert_eq!((cpu_batches, gpu_batches), (0, 1), "the four GPU PSFs ran as one batch");
    for ((xc, c), (xg, g)) in cpu.iter().zip(&gpu) {
        assert!((xc - xg).abs() < 1e-6);
        assert!(!c.is_resident() && g.is_resident() && g.on_gpu, "the GPU's PSF stays there");
        assert!(g.intensity.is_empty() && g.gpu_work.readbacks == 0);
        let (texels, scale) = r.read_resident_slot(g).unwrap();
        // The CPU's drawn glare by its definition (core ±2, cos² taper over
        // the outer 40 %, over the untapered peak outside the core).
        let n = c.n;
        let (core, taper) = (|i| in_core(i, n), |i| super::support::window_taper(i, n));
        let peak = (0..n * n).filter(|i| !core(*i)).map(|i| c.intensity[i] as f64).fold(0.0, f64::max);
        let mut worst = 0.0f64;
        for i in 0..n * n {
            let want = if core(i) { 0.0 } else { c.intensity[i] as f64 * taper(i) / peak };
            let err = (texels[i] as f64 - want).abs();
            // Two f16 steps, WGSL's cos bound in the taper's ring, and the
            // GPU PSF's own parity (≤ 1e-5 × peak).
            assert!(
                err <= want * 2f64.powi(-10) + 2f64.powi(-11) * (want > 0.0) as u8 as f64 + 1e-5,
                "x {xc:+.3}, texel {i}: {} vs {want}",
                texels[i]
            );
            worst = worst.max(err);
        }
        let want_scale = c.transmitted_fraction as f64 * peak;
        let rel = (scale as f64 / want_scale - 1.0).abs();
        eprintln!(
            "source at ndc x {xc:+.3}: slot vs CPU glare max {worst:.2e} (of a peak of 1), scale {rel:.2e} relative"
        );
        assert!(rel <= 1e-5, "scale {scale} vs {want_scale}");
    }
}

/// The interactive preset's multi-scale PSFs (6.4° of reach) where the GPU
/// computes them: never read back but for 16 bytes of edge and peak, baked into
/// their atlas slots, holding the CPU's drawn glare (the core sample out,
/// untapered, over its peak) within two f16 steps and the GPU PSF's parity,
/// with the CPU's scale and edge once those are back.
#[test]
fn gpu_multiscale_psfs_hold_the_cpus_glare_in_their_atlas_slots() {
    slots_hold_the_cpus_glare(Windshield::INTERACTIVE);
}

/// The same in colour: the balanced preset's 8 wavelengths, each slot's
/// linear Rec.709 texels against the CPU PSF's over its brightest channel.
#[test]
fn gpu_colour_multiscale_psfs_hold_the_cpus_glare_in_their_atlas_slots() {
    slots_hold_the_cpus_glare(Windshield::BALANCED);
}

/// With the eye's own glare (a 60-year-old's, CIE 146) in colour.
#[test]
fn gpu_multiscale_psfs_with_the_eyes_glare_hold_the_cpus_glare() {
    use bevy_windshield_diffraction::EyeGlare;
    slots_hold_the_cpus_glare(Windshield {
        eye_glare: Some(EyeGlare { age_years: 60.0, pigmentation: 1.0 }),
        ..Windshield::BALANCED
    });
}

/// The focused observer (each band of angles from the glass its light
/// leaves): the driver-assistance camera's preset (monochrome, a 3 mm pupil
/// 5 cm behind the glass, its aperture's diffraction kept).
#[test]
fn gpu_focused_observer_psfs_for_a_camera_hold_the_cpus_glare() {
    slots_hold_the_cpus_glare(Windshield::ADAS_CAMERA);
}

/// The focused observer in the reference preset's colour (16 wavelengths,
/// 512² drawn, a 256² core).
#[test]
fn gpu_focused_observer_psfs_in_colour_hold_the_cpus_glare() {
    slots_hold_the_cpus_glare(Windshield::REFERENCE);
}

/// On clean glass (`Residue::Clean`: no blade has streaked it, and the CPU
/// averages clear sub-patches beyond level 0) with the camera's aperture
/// diffraction, its Airy tail out to the reach: every source's PSF on the
/// GPU, each slot the CPU's glare.
#[test]
fn gpu_psfs_on_clean_glass_hold_the_cpus_glare() {
    use bevy_windshield_diffraction::Residue;
    slots_hold_the_cpus_glare(Windshield { residue: Residue::Clean, ..Windshield::ADAS_CAMERA });
}

/// The same from the pupil's footprint, in the balanced preset's colour.
#[test]
fn gpu_colour_psfs_on_clean_glass_hold_the_cpus_glare() {
    use bevy_windshield_diffraction::Residue;
    slots_hold_the_cpus_glare(Windshield { residue: Residue::Clean, pupil_diffraction: true, ..Windshield::BALANCED });
}

/// On clean glass with the mean field removed (the eye's presets: the
/// light residue scatters) there is no glare: the four sources' PSFs are
/// still made on the GPU, and their slots hold zeros, not the NaN a zero
/// peak would divide into, at a scale of zero.
#[test]
fn gpu_psfs_on_clean_glass_without_the_pupils_diffraction_hold_nothing() {
    use bevy_windshield_diffraction::Residue;
    if !super::support::adapter_or_skip() {
        return;
    }
    let shield = Windshield { residue: Residue::Clean, ..Windshield::INTERACTIVE };
    let (r, gpu) = four_psfs(super::support::four_lights_through(PsfCompute::Gpu, shield));
    for (x, g) in &gpu {
        assert!(g.is_resident() && g.on_gpu, "x {x:+.3}: {:?}", g.gpu_error);
        let (texels, scale) = r.read_resident_slot_rgb(g).unwrap();
        assert_eq!(scale, 0.0, "x {x:+.3}: the slot's scale");
        assert!(texels.iter().flatten().all(|v| *v == 0.0), "x {x:+.3}: a texel is not zero");
    }
}

/// Every one of the four sources' PSFs made on the GPU, whatever glass it
/// crosses (streaked, clear, or unstreaked with residue under the
/// sub-patches averaged there), each slot the CPU's glare.
fn slots_hold_the_cpus_glare(preset: Windshield) {
    if !super::support::adapter_or_skip() {
        return;
    }
    let drawn = |compute: PsfCompute| four_psfs(super::support::four_lights_through(compute, preset.clone()));
    let (_, cpu) = drawn(PsfCompute::Cpu);
    let (mut r, gpu) = drawn(PsfCompute::Gpu);
    // The edge and peak come back without a wait, within a few frames.
    for _ in 0..5 {
        if gpu.iter().all(|(_, g)| !g.is_resident() || g.edge_and_peak_sr().is_some()) {
            break;
        }
        r.step().unwrap();
    }
    let colour = preset.spectral_samples > 1;
    // The four measure their edges in one batch: one readback for all.
    let readbacks: u32 = gpu.iter().map(|(_, g)| g.gpu_work.readbacks).sum();
    assert_eq!(readbacks, 1, "one map for the batch's edges");
    for ((xc, c), (xg, g)) in cpu.iter().zip(&gpu) {
        assert!((xc - xg).abs() < 1e-6);
        assert!(g.is_resident(), "x {xg:+.3}: not on the GPU ({:?})", g.gpu_error);
        assert!(g.on_gpu && g.intensity.is_empty(), "{:?}", g.gpu_work);
        assert_eq!((g.n, g.core_half_width, g.edge_taper), (c.n, 0, false));
        assert!((g.angular_pitch_rad / c.angular_pitch_rad - 1.0).abs() < 1e-12);
        assert_eq!(c.rgb.is_some(), colour);
        let (texels, scale) = r.read_resident_slot_rgb(g).unwrap();
        let n = c.n;
        let centre = (n / 2) * n + n / 2;
        let value = |i: usize, ch: usize| match &c.rgb {
            Some(rgb) => rgb[i][ch] as f64,
            None => c.intensity[i] as f64,
        };
        let peak =
            (0..n * n).filter(|i| *i != centre).flat_map(|i| (0..3).map(move |ch| value(i, ch))).fold(0.0, f64::max);
        let mut worst = 0.0f64;
        for i in 0..n * n {
            for ch in 0..3 {
                let want = if i == centre { 0.0 } else { value(i, ch).max(0.0) / peak };
                let got = texels[i][ch] as f64;
                let err = (got - want).abs();
                assert!(err <= want * 2f64.powi(-10) + 1e-5, "x {xc:+.3}, texel {i} channel {ch}: {got} vs {want}");
                worst = worst.max(err);
            }
        }
        let want_scale = c.transmitted_fraction as f64 * peak;
        let rel = (scale as f64 / want_scale - 1.0).abs();
        let [edge, peak_sr] = g.edge_and_peak_sr().expect("the edge came back");
        let pitch = g.angular_pitch_rad;
        let rel_peak = (peak_sr as f64 * pitch * pitch / want_scale - 1.0).abs();
        eprintln!(
            "source at ndc x {xc:+.3}: slot vs CPU glare max {worst:.2e} (of a peak of 1), scale {rel:.2e}, \
             peak {rel_peak:.2e} relative, edge {edge:.3e} vs {:.3e}",
            c.edge_over_peak
        );
        assert!(rel <= 1e-5 && rel_peak <= 1e-5, "scale {scale} / peak {peak_sr} vs {want_scale}");
        assert!((edge - c.edge_over_peak).abs() <= 1e-5 * c.edge_over_peak.max(1e-3), "edge {edge}");
    }
}

/// A single window in colour (far field, 8 wavelengths) where the glare
/// pass draws it: its mask made, transformed, summed per wavelength in
/// linear Rec.709 and baked on the GPU, nothing read back, the slot holding
/// the CPU's drawn glare (core ±2 out, cos² taper, over the peak of any
/// channel) within two f16 steps and the spectral transform's parity, and
/// its scale (τ × the peak's share of the transmitted light) the CPU's.
#[test]
fn gpu_colour_single_windows_hold_the_cpus_glare_in_their_atlas_slots() {
    colour_slots_hold_the_cpus_glare(Windshield { glare_reach_rad: 0.0, spectral_samples: 8, ..Windshield::default() });
}

/// The same with the Fresnel phase (the field on a plane 0.7 m behind the
/// glass): a transform per wavelength, 24 of them, more than the 256²
/// plan's batch of 16, so that the second batch adds to the first.
#[test]
fn gpu_fresnel_colour_single_windows_hold_the_cpus_glare_in_their_atlas_slots() {
    colour_slots_hold_the_cpus_glare(Windshield {
        method: GlareMethod::Fresnel,
        glare_reach_rad: 0.0,
        spectral_samples: 24,
        ..Windshield::default()
    });
}

fn colour_slots_hold_the_cpus_glare(shield: Windshield) {
    if !super::support::adapter_or_skip() {
        return;
    }
    let drawn = |compute: PsfCompute| four_psfs(super::support::four_lights_through(compute, shield.clone()));
    let (_, cpu) = drawn(PsfCompute::Cpu);
    let (r, gpu) = drawn(PsfCompute::Gpu);
    // The four, started in one frame, are one batch: its work is counted
    // on one of them.
    let working: Vec<_> = gpu.iter().map(|(_, g)| g.gpu_work).filter(|w| w.dispatches > 0).collect();
    eprintln!("the batch's work: {working:?}");
    assert_eq!(working.len(), 1, "one batch for the frame's four colour PSFs");
    for ((xc, c), (xg, g)) in cpu.iter().zip(&gpu) {
        assert!((xc - xg).abs() < 1e-6);
        assert!(g.is_resident() && g.on_gpu && g.gpu_error.is_none(), "x {xg:+.3}: {:?}", g.gpu_error);
        assert!(g.intensity.is_empty() && g.gpu_work.readbacks == 0, "{:?}", g.gpu_work);
        assert_eq!((g.n, g.core_half_width, g.edge_taper), (c.n, 2, true));
        assert!((g.angular_pitch_rad / c.angular_pitch_rad - 1.0).abs() < 1e-12);
        let rgb = c.rgb.as_ref().expect("a colour PSF");
        let (texels, scale) = r.read_resident_slot_rgb(g).unwrap();
        let n = c.n;
        let (core, taper) = (|i| in_core(i, n), |i| super::support::window_taper(i, n));
        let peak = (0..n * n).filter(|i| !core(*i)).flat_map(|i| rgb[i]).map(f64::from).fold(0.0, f64::max);
        let mut worst = 0.0f64;
        for i in 0..n * n {
            for ch in 0..3 {
                let want = if core(i) { 0.0 } else { (rgb[i][ch] as f64).max(0.0) * taper(i) / peak };
                let got = texels[i][ch] as f64;
                let err = (got - want).abs();
                // Two f16 steps, WGSL's cos in the taper's ring, and the
                // spectral transform's parity (≤ 1e-5 × peak).
                assert!(
                    err <= want * 2f64.powi(-10) + 2f64.powi(-11) * (want > 0.0) as u8 as f64 + 1e-5,
                    "x {xc:+.3}, texel {i} channel {ch}: {got} vs {want}"
                );
                worst = worst.max(err);
            }
        }
        let want_scale = c.transmitted_fraction as f64 * peak;
        let rel = (scale as f64 / want_scale - 1.0).abs();
        eprintln!("colour source at ndc x {xc:+.3}: slot vs CPU glare max {worst:.2e}, scale {rel:.2e} relative");
        assert!(rel <= 1e-5, "scale {scale} vs {want_scale}");
    }
}

/// A fault inside the GPU work (an injected invalid buffer request, as an
/// out-of-memory or a limit would give) is caught by the plugin's wgpu error
/// scope: the PSF is computed on the CPU, one warning is kept, the app runs
/// on, and the next PSF runs on the GPU again.
#[test]
fn a_gpu_fault_ends_in_one_warning_and_a_cpu_psf() {
    if !super::support::adapter_or_skip() {
        return;
    }
    use bevy_windshield_diffraction::{GpuPsfContext, PsfCache};
    let mut r = HeadlessRenderer::new(64, 64, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        app.world_mut().spawn((
            Camera3d::default(),
            RenderTarget::Image(target.into()),
            Windshield { psf_compute: PsfCompute::Gpu, glare_reach_rad: 0.0, ..Windshield::default() },
        ));
    });
    for _ in 0..20 {
        r.step().unwrap();
        if r.world().contains_resource::<GpuPsfContext>() {
            break;
        }
    }
    r.world().resource::<GpuPsfContext>().fail_next_gpu_job();
    let first =
        r.world_mut().spawn((PointLight { intensity: 1e5, ..default() }, Transform::from_xyz(-1.0, -0.3, -30.0))).id();
    let psf_of = |r: &mut HeadlessRenderer, light: Entity| {
        for _ in 0..20 {
            r.step().unwrap();
            let world = r.world_mut();
            let glare = world.query::<&VisibleGlare>().single(world).unwrap();
            if let Some(p) = glare.sources.iter().find(|s| s.entity == light).and_then(|s| s.psf.clone()) {
                return p;
            }
        }
        panic!("no PSF after 20 frames");
    };
    let faulted = psf_of(&mut r, first);
    assert!(!faulted.on_gpu, "the faulted PSF was computed on the CPU");
    let why = faulted.gpu_error.clone().unwrap_or_default();
    assert!(why.contains("GPU reported an error"), "the fault is named: {why:?}");
    let world = r.world_mut();
    let warnings = world.query::<&PsfCache>().single(world).unwrap().warnings_kept();
    assert_eq!(warnings, 1, "one warning");
    // The app runs on, and the GPU serves the next source.
    let second =
        r.world_mut().spawn((PointLight { intensity: 1e5, ..default() }, Transform::from_xyz(1.0, -0.3, -30.0))).id();
    let next = psf_of(&mut r, second);
    assert!(next.on_gpu && next.gpu_error.is_none(), "the next PSF ran on the GPU: {:?}", next.gpu_error);
}
