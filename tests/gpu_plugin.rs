//! The plugin's GPU PSF path on a real adapter (lavapipe in CI): the
//! capability check runs when the render device appears, and a source's
//! PSF computed on the GPU matches the CPU's (rel-L2 ≤ 1e-5, max ≤ 1e-5 ×
//! peak, the GPU parity bounds of tests/gpu_fft.rs). Without an adapter:
//! skipped, except under CI, where it fails.

use bevy::camera::RenderTarget;
use bevy::prelude::*;
use bevy_windshield_diffraction::headless::HeadlessRenderer;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{GpuPsfSupport, WindshieldStats};

/// The PSF of one headlight 30 m ahead (with `spectral` wavelengths),
/// computed where `compute` says: Y per sample (then R, G, B when spectral).
fn psf_with(compute: PsfCompute, method: GlareMethod, spectral: u32) -> (Vec<f32>, bool, GpuPsfSupport, bool) {
    let mut r = HeadlessRenderer::new(64, 64, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        world.spawn((PointLight { intensity: 1e5, ..default() }, Transform::from_xyz(-1.0, -0.3, -30.0)));
        world.spawn((
            Camera3d::default(),
            RenderTarget::Image(target.into()),
            Windshield { psf_compute: compute, method, spectral_samples: spectral, ..Windshield::default() },
        ));
    });
    for _ in 0..20 {
        r.step().unwrap();
        let world = r.world_mut();
        let mut q = world.query::<(&VisibleGlare, &WindshieldStats)>();
        let found = q.iter(world).find_map(|(g, _)| g.sources.first().and_then(|s| s.psf.clone()));
        if let Some(psf) = found {
            let support = r.world().resource::<GpuPsfSupport>().clone();
            let mut values = psf.intensity.clone();
            for c in psf.rgb.iter().flatten() {
                values.extend_from_slice(c);
            }
            // Timed where Bevy's device has timestamp queries.
            let timestamps = r
                .world()
                .resource::<bevy::render::renderer::RenderDevice>()
                .features()
                .contains(wgpu::Features::TIMESTAMP_QUERY);
            assert_eq!(psf.gpu_passes.is_some_and(|p| p.total_s() > 0.0), psf.on_gpu && timestamps, "GPU passes timed");
            return (values, psf.on_gpu, support, timestamps);
        }
    }
    panic!("no PSF after 20 frames");
}

#[test]
fn gpu_psfs_match_the_cpu_and_the_check_ran() {
    if !bevy_windshield_diffraction::headless::vulkan_adapter_or_skip() {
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
