//! The WGSL FFT: validated by naga without a device, and compared with
//! rustfft on a real adapter (Mesa's lavapipe in CI). When no adapter
//! exists the GPU tests say so and pass, except under CI (`CI` set), where
//! they fail: CI installs lavapipe, so a missing adapter is a broken setup.

use bevy_windshield_diffraction::render::fft::{FFT_WGSL, GpuFft2, MAX_N, twiddles};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

#[test]
fn wgsl_validates_without_a_device() {
    let module = naga::front::wgsl::parse_str(FFT_WGSL).expect("the FFT shader parses");
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .expect("the FFT shader validates");
}

fn device() -> Option<(wgpu::Device, wgpu::Queue)> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()));
    let adapter = match adapter {
        Ok(a) => a,
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "CI must have a Vulkan adapter (lavapipe): {e}");
            eprintln!("skipped: no adapter ({e})");
            return None;
        }
    };
    eprintln!("adapter: {:?}", adapter.get_info());
    bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).ok()
}

fn random(n: usize, seed: u64) -> Vec<Complex<f64>> {
    let mut rng = windshield_optics_rng(seed);
    (0..n * n).map(|_| Complex::new(rng() - 0.5, rng() - 0.5)).collect()
}

fn windshield_optics_rng(seed: u64) -> impl FnMut() -> f64 {
    let mut r = bevy_windshield_diffraction::windshield_optics::rng::SplitMix64::new(seed);
    move || r.next_f64()
}

fn reference(x: &[Complex<f64>], n: usize) -> Vec<Complex<f64>> {
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let mut a = x.to_vec();
    for row in a.chunks_exact_mut(n) {
        fft.process(row);
    }
    let mut col = vec![Complex::new(0.0, 0.0); n];
    for c in 0..n {
        for r in 0..n {
            col[r] = a[r * n + c];
        }
        fft.process(&mut col);
        for r in 0..n {
            a[r * n + c] = col[r];
        }
    }
    a
}

fn rel_l2(got: &[[f32; 2]], want: &[Complex<f64>]) -> f64 {
    let num: f64 = got.iter().zip(want).map(|(g, w)| (g[0] as f64 - w.re).powi(2) + (g[1] as f64 - w.im).powi(2)).sum();
    let den: f64 = want.iter().map(|w| w.norm_sqr()).sum();
    (num / den).sqrt()
}

/// Random complex input, N = 64 … 1024: rel-L2 against rustfft (f64)
/// ≤ 2e-6 (reliability.md A1, GPU tier). A table perturbed by the WGSL
/// sin/cos bound (±2⁻¹¹) must fail the same bound: the test is sharp enough
/// to catch a shader that computes its twiddles with in-shader sin/cos on a
/// real GPU, even though lavapipe's own sin/cos are better.
#[test]
fn gpu_fft_matches_rustfft() {
    let Some((device, queue)) = device() else { return };
    for n in [64usize, 256, MAX_N] {
        let x = random(n, n as u64);
        let input: Vec<[f32; 2]> = x.iter().map(|z| [z.re as f32, z.im as f32]).collect();
        let want = reference(&x, n);
        let fft = GpuFft2::new(&device, n, &twiddles(n)).unwrap();
        let got = fft.forward_blocking(&device, &queue, &input).unwrap();
        let e = rel_l2(&got, &want);
        eprintln!("N = {n}: rel-L2 {e:.3e}");
        assert!(e <= 2e-6, "N = {n}: rel-L2 {e:e}");
        let mut noise = windshield_optics_rng(7);
        let sloppy: Vec<[f32; 2]> = twiddles(n)
            .iter()
            .map(|t| [t[0] + ((noise() - 0.5) * 2.0 / 2048.0) as f32, t[1] + ((noise() - 0.5) * 2.0 / 2048.0) as f32])
            .collect();
        let bad = GpuFft2::new(&device, n, &sloppy).unwrap().forward_blocking(&device, &queue, &input).unwrap();
        let e_bad = rel_l2(&bad, &want);
        assert!(e_bad > 2e-6, "N = {n}: twiddles at the WGSL sin/cos bound must fail (got {e_bad:e})");
    }
    assert!(GpuFft2::new(&device, 2048, &twiddles(2048)).is_err(), "beyond workgroup memory: refused");
    assert!(GpuFft2::new(&device, 100, &twiddles(100)).is_err(), "not a power of two: refused");
}

/// The PSF of a wiper patch on the GPU against the optics crate's (f64):
/// rel-L2 ≤ 1e-5 and max error ≤ 1e-5 × peak (issue 6, reliability.md A10),
/// Fresnel and far field, N = 256 and 1024.
#[test]
fn gpu_psf_matches_the_optics_crate() {
    use bevy_windshield_diffraction::render::fft::GpuPsf;
    use bevy_windshield_diffraction::windshield_optics::{Field, Grid, Method, Propagation, Propagator, masks};
    let Some((device, queue)) = device() else { return };
    for n in [256usize, 1024] {
        let (amp, pitch) = masks::default_patch(n);
        let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
        let input: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re as f32, z.im as f32]).collect();
        let gpu = GpuPsf::new(&device, n).unwrap();
        for (method, chirp) in [(Method::Fresnel, true), (Method::Fraunhofer, false)] {
            let (lambda, d) = (587.5618e-9, 0.7);
            let want = Propagator::<f64>::new(n)
                .unwrap()
                .psf(&mask, Propagation::try_new(lambda, d).unwrap(), method)
                .unwrap();
            let got = gpu.psf_blocking(&device, &queue, &input, pitch, lambda, d, chirp).unwrap();
            let peak = want.intensity.iter().cloned().fold(0.0, f64::max);
            let worst = got.iter().zip(&want.intensity).map(|(g, w)| (*g as f64 - w).abs()).fold(0.0, f64::max);
            let num: f64 = got.iter().zip(&want.intensity).map(|(g, w)| (*g as f64 - w).powi(2)).sum();
            let den: f64 = want.intensity.iter().map(|w| w * w).sum();
            let rel = (num / den).sqrt();
            eprintln!("N = {n} {method:?}: rel-L2 {rel:.3e}, max {:.3e} x peak", worst / peak);
            assert!(
                rel <= 1e-5 && worst <= 1e-5 * peak,
                "N = {n} {method:?}: rel {rel:e}, max {:e} x peak",
                worst / peak
            );
        }
    }
}
