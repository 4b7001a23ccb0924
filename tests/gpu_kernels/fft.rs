//! The WGSL FFT and PSF kernels against rustfft and the optics crate.

use super::support::device;
use bevy_windshield_diffraction::gpu::{GpuFft2, MAX_N, twiddles};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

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

/// The single-FFT Fresnel intensity of a centred mask, written from the
/// formula alone: u(x) = t(x)·exp(iπx²/(λd)) sampled at (i − N/2)·Δx,
/// shifted so that the centre is sample 0, 2-D FFT (rustfft, f64), |·|²
/// scaled by (Δx²/(λd))², shifted back to the centre.
fn independent_fresnel(
    mask: &bevy_windshield_diffraction::windshield_optics::Field<f64>,
    pitch: f64,
    lambda: f64,
    d: f64,
) -> Vec<f64> {
    let n = mask.grid().n();
    let c = (n / 2) as f64;
    let mut u = vec![Complex::new(0.0, 0.0); n * n];
    for (i, t) in mask.data().iter().enumerate() {
        let (y, x) = (((i / n) as f64 - c) * pitch, ((i % n) as f64 - c) * pitch);
        let phase = std::f64::consts::PI * (x * x + y * y) / (lambda * d);
        let (row, col) = ((i / n + n / 2) % n, (i % n + n / 2) % n);
        u[row * n + col] = t * Complex::from_polar(1.0, phase);
    }
    let spectrum = reference(&u, n);
    let scale = (pitch * pitch / (lambda * d)).powi(2);
    (0..n * n)
        .map(|k| {
            let (row, col) = ((k / n + n - n / 2) % n, (k % n + n - n / 2) % n);
            spectrum[row * n + col].norm_sqr() * scale
        })
        .collect()
}

fn rel_l2(got: &[[f32; 2]], want: &[Complex<f64>]) -> f64 {
    let num: f64 = got.iter().zip(want).map(|(g, w)| (g[0] as f64 - w.re).powi(2) + (g[1] as f64 - w.im).powi(2)).sum();
    let den: f64 = want.iter().map(|w| w.norm_sqr()).sum();
    (num / den).sqrt()
}

/// Random complex input, N = 64 … 2048: rel-L2 against rustfft (f64)
/// ≤ 2e-6 (the GPU tier's FFT bound). A table perturbed by the WGSL
/// sin/cos bound (±2⁻¹¹) must fail the same bound: the test is sharp enough
/// to catch a shader that computes its twiddles with in-shader sin/cos on a
/// real GPU, even though lavapipe's own sin/cos are better.
#[test]
fn gpu_fft_matches_rustfft() {
    let Some((kernels, queue)) = device() else { return };
    // 64 … 1024 in workgroup memory, 2048 one global stage per dispatch.
    for n in [64usize, 256, 1024, MAX_N] {
        let x = random(n, n as u64);
        let input: Vec<[f32; 2]> = x.iter().map(|z| [z.re as f32, z.im as f32]).collect();
        let want = reference(&x, n);
        let fft = GpuFft2::new(&kernels, n, &twiddles(n)).unwrap();
        let got = fft.forward_blocking(&queue, &input).unwrap();
        let e = rel_l2(&got, &want);
        eprintln!("N = {n}: rel-L2 {e:.3e}");
        assert!(e <= 2e-6, "N = {n}: rel-L2 {e:e}");
        let mut noise = windshield_optics_rng(7);
        let sloppy: Vec<[f32; 2]> = twiddles(n)
            .iter()
            .map(|t| [t[0] + ((noise() - 0.5) * 2.0 / 2048.0) as f32, t[1] + ((noise() - 0.5) * 2.0 / 2048.0) as f32])
            .collect();
        let bad = GpuFft2::new(&kernels, n, &sloppy).unwrap().forward_blocking(&queue, &input).unwrap();
        let e_bad = rel_l2(&bad, &want);
        assert!(e_bad > 2e-6, "N = {n}: twiddles at the WGSL sin/cos bound must fail (got {e_bad:e})");
    }
    assert!(GpuFft2::new(&kernels, 2 * MAX_N, &twiddles(2 * MAX_N)).is_err(), "beyond MAX_N: refused");
    assert!(GpuFft2::new(&kernels, 100, &twiddles(100)).is_err(), "not a power of two: refused");
}

/// The PSF of a wiper patch on the GPU against the optics crate's (f64):
/// rel-L2 ≤ 1e-5 and max error ≤ 1e-5 × peak ,
/// Fresnel and far field, N = 256, 1024 and 2048 (the global-memory path).
#[test]
fn gpu_psf_matches_the_optics_crate() {
    use bevy_windshield_diffraction::gpu::GpuPsf;
    use bevy_windshield_diffraction::windshield_optics::{Field, Grid, Method, Propagation, Propagator, masks};
    let Some((kernels, queue)) = device() else { return };
    for n in [256usize, 1024, 2048] {
        let (amp, pitch) = masks::default_patch(n);
        let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
        let input: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re as f32, z.im as f32]).collect();
        let gpu = GpuPsf::new(&kernels, n).unwrap();
        for (method, chirp) in [(Method::Fresnel, true), (Method::Fraunhofer, false)] {
            let (lambda, d) = (587.5618e-9, 0.7);
            let want = Propagator::<f64>::new(n)
                .unwrap()
                .psf(&mask, Propagation::try_new(lambda, d).unwrap(), method)
                .unwrap();
            let got = gpu.psf_blocking(&queue, &input, pitch, lambda, d, chirp).unwrap();
            if chirp {
                // Also against a Fresnel reference that shares no code with
                // either side (chirp in f64 without reduction, rustfft),
                // so that a bug in the optics crate's chirp fails here.
                let independent = independent_fresnel(&mask, pitch, lambda, d);
                let num: f64 = got.iter().zip(&independent).map(|(g, w)| (*g as f64 - w).powi(2)).sum();
                let den: f64 = independent.iter().map(|w| w * w).sum();
                let rel = (num / den).sqrt();
                eprintln!("N = {n} Fresnel vs the independent reference: rel-L2 {rel:.3e}");
                assert!(rel <= 1e-5, "N = {n}: rel-L2 {rel:e} against the independent Fresnel reference");
            }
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

/// The GPU path's hard cases: an opaque mask gives zeros, no NaN;
/// one open sample gives a flat far field of exactly the scale; a clear
/// mask gives a delta; subnormal transmittances stay finite and ≥ 0 (the
/// GPU may flush them to zero); a NaN, a magnitude above 1 or a zero
/// distance is refused with the field named; the energy matches the CPU's.
#[test]
fn gpu_psf_hard_cases() {
    use bevy_windshield_diffraction::gpu::GpuPsf;
    use bevy_windshield_diffraction::windshield_optics::{Field, Grid, Method, Propagation, Propagator};
    let Some((kernels, queue)) = device() else { return };
    let (n, pitch, lambda, d) = (64usize, 10e-6, 550e-9, 0.7);
    let gpu = GpuPsf::new(&kernels, n).unwrap();
    let run = |mask: &[[f32; 2]]| gpu.psf_blocking(&queue, mask, pitch, lambda, d, false);
    let scale = ((pitch * pitch / (lambda * d)) as f32).powi(2);

    let opaque = run(&vec![[0.0; 2]; n * n]).unwrap();
    assert!(opaque.iter().all(|v| *v == 0.0), "opaque: all zero");

    let mut one = vec![[0.0f32; 2]; n * n];
    one[(n / 2) * n + n / 2] = [1.0, 0.0];
    let flat = run(&one).unwrap();
    let spread = flat.iter().map(|v| (v / scale - 1.0).abs()).fold(0.0f32, f32::max);
    assert!(spread < 1e-6, "one open sample: flat at the scale (worst {spread:e})");

    let clear = run(&vec![[1.0, 0.0]; n * n]).unwrap();
    let peak = clear[(n / 2) * n + n / 2];
    let side = clear.iter().enumerate().filter(|(i, _)| *i != (n / 2) * n + n / 2).map(|(_, v)| *v).fold(0.0, f32::max);
    assert!((peak / (scale * (n * n) as f32 * (n * n) as f32) - 1.0).abs() < 1e-5, "clear: the delta's height");
    assert!(side <= 1e-6 * peak, "clear: nothing off the delta ({side:e} vs {peak:e})");

    let tiny = run(&vec![[1e-40, 0.0]; n * n]).unwrap();
    assert!(tiny.iter().all(|v| v.is_finite() && *v >= 0.0), "subnormal input: finite and non-negative");

    let mut nan = vec![[0.5f32, 0.0]; n * n];
    nan[7] = [f32::NAN, 0.0];
    assert!(run(&nan).unwrap_err().contains("mask[7]"), "NaN refused, the sample named");
    let mut bright = vec![[0.5f32, 0.0]; n * n];
    bright[3] = [1.5, 0.0];
    assert!(run(&bright).unwrap_err().contains("magnitude at most 1"));
    let err = gpu.psf_blocking(&queue, &bright, pitch, lambda, 0.0, false).unwrap_err();
    assert!(err.contains("mask[3]") || err.contains("distance_m"));
    let err = gpu.psf_blocking(&queue, &one, pitch, lambda, 0.0, true).unwrap_err();
    assert!(err.contains("distance_m"), "{err}");
    // After refusals the planned pipeline still works.
    assert_eq!(run(&one).unwrap(), flat, "refusals leave the GPU PSF usable");

    // Energy: the GPU sum over the CPU's for a random half-open mask.
    let mut r = windshield_optics_rng(5);
    let half: Vec<f64> = (0..n * n).map(|_| if r() < 0.5 { 1.0 } else { 0.0 }).collect();
    let field = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &half).unwrap();
    let want = Propagator::<f64>::new(n)
        .unwrap()
        .psf(&field, Propagation::try_new(lambda, d).unwrap(), Method::Fraunhofer)
        .unwrap();
    let input: Vec<[f32; 2]> = half.iter().map(|a| [*a as f32, 0.0]).collect();
    let got: f64 = run(&input).unwrap().iter().map(|v| *v as f64).sum();
    let cpu: f64 = want.intensity.iter().sum();
    assert!((got / cpu - 1.0).abs() < 1e-5, "energy: GPU {got:e} vs CPU {cpu:e}");
}

/// The far-field spectral PSF summed on the GPU (one transform at the
/// band's centre, rescaled per wavelength) against the optics crate's
/// `spectral_psf` with `SpectralMethod::Rescale` in f64: XYZ rel-L2 ≤ 1e-5,
/// max ≤ 1e-5 × peak, for an LED and illuminant A over 8 and 64
/// wavelengths at N = 256.
#[test]
fn gpu_spectral_far_field_matches_the_optics_crate() {
    use bevy_windshield_diffraction::gpu::GpuPsf;
    use bevy_windshield_diffraction::windshield_optics::spectral::{
        Band, SourceSpectrum, SpectralMethod, spectral_psf,
    };
    use bevy_windshield_diffraction::windshield_optics::{Field, Grid, Method, masks};
    let Some((kernels, queue)) = device() else { return };
    let n = 256;
    let (amp, pitch) = masks::default_patch(n);
    let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
    let input: Vec<[f32; 2]> = mask.data().iter().map(|z| [z.re as f32, z.im as f32]).collect();
    let gpu = GpuPsf::new(&kernels, n).unwrap();
    for (source, count) in [(SourceSpectrum::WhiteLed, 8), (SourceSpectrum::IlluminantA, 64)] {
        let band = Band::try_new(380e-9, 780e-9, count).unwrap();
        let want = spectral_psf(&mask, 0.7, &band, &source, Method::Fraunhofer, SpectralMethod::Rescale).unwrap().xyz;
        let got = gpu.spectral_far_field_blocking(&queue, &input, pitch, 0.7, &band, &source).unwrap();
        let peak = want.iter().map(|v| v[1]).fold(0.0, f64::max);
        let (mut num, mut den, mut worst) = (0.0, 0.0, 0.0f64);
        for (g, w) in got.iter().zip(&want) {
            for k in 0..3 {
                num += (g[k] as f64 - w[k]).powi(2);
                den += w[k] * w[k];
                worst = worst.max((g[k] as f64 - w[k]).abs());
            }
        }
        let rel = (num / den).sqrt();
        eprintln!("{source:?}, {count} wavelengths: rel-L2 {rel:.2e}, max {:.2e} x peak", worst / peak);
        assert!(rel <= 1e-5 && worst <= 1e-5 * peak, "{source:?}: rel {rel:e}, max {:e} x peak", worst / peak);
    }
}

/// Batched PSFs (a frame's sources in one dispatch per pass): each equals
/// the unbatched PSF of its mask bit for bit, on the workgroup kernel (256²,
/// 5 masks in a plan of 8) and the global-memory one (2048², 2 of 2); a
/// partial batch reads back only its own PSFs; a bad mask is named by index
/// and too many masks are refused.
#[test]
fn batched_psfs_equal_single_ones() {
    use bevy_windshield_diffraction::gpu::GpuPsf;
    use bevy_windshield_diffraction::windshield_optics::masks;
    let Some((kernels, queue)) = device() else { return };
    let (lambda, d) = (587.5618e-9, 0.7);
    for (n, capacity, count) in [(256usize, 8usize, 5usize), (2048, 2, 2)] {
        let (amp, pitch) = masks::default_patch(n);
        // Different masks: the patch rolled by b rows and dimmed by b/10.
        let inputs: Vec<Vec<[f32; 2]>> = (0..count)
            .map(|b| {
                (0..n * n).map(|i| [amp[(i + b * 7 * n) % (n * n)] as f32 * (1.0 - 0.1 * b as f32), 0.0]).collect()
            })
            .collect();
        let single = GpuPsf::new(&kernels, n).unwrap();
        let batched = GpuPsf::new_batched(&kernels, n, capacity).unwrap();
        assert_eq!(batched.batch(), capacity);
        for chirp in [false, true] {
            let refs: Vec<&[[f32; 2]]> = inputs.iter().map(|v| v.as_slice()).collect();
            let got = batched.psf_batch_blocking(&queue, &refs, pitch, lambda, d, chirp).unwrap();
            assert_eq!(got.len(), count, "one PSF per mask");
            for (b, input) in inputs.iter().enumerate() {
                let want = single.psf_blocking(&queue, input, pitch, lambda, d, chirp).unwrap();
                assert!(got[b] == want, "N = {n}, chirp {chirp}: batched PSF {b} differs from its single PSF");
            }
            // A batched plan also serves single PSFs.
            let one = batched.psf_blocking(&queue, &inputs[count - 1], pitch, lambda, d, chirp).unwrap();
            assert!(one == got[count - 1], "a batch of one");
        }
    }
    let (n, pitch) = (64usize, 1e-5);
    let batched = GpuPsf::new_batched(&kernels, n, 2).unwrap();
    let good = vec![[0.5f32, 0.0]; n * n];
    let mut bad = good.clone();
    bad[9] = [f32::NAN, 0.0];
    let err = batched.psf_batch_blocking(&queue, &[&good, &bad], pitch, lambda, d, false).unwrap_err();
    assert!(err.contains("masks[1][9]"), "{err}");
    let err = batched.psf_batch_blocking(&queue, &[&good, &good, &good], pitch, lambda, d, false).unwrap_err();
    assert!(err.contains("1 to 2"), "{err}");
    assert!(GpuPsf::new_batched(&kernels, 2048, 1000).is_err(), "beyond the device's largest storage binding");
}
