//! Hard cases stay numerically stable: each case with its
//! tolerance and why. Property tests at the end search for the rest.

mod support;

use proptest::prelude::*;
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, spectral_psf};
use windshield_optics::storage::F16Psf;
use windshield_optics::{
    Complex, Field, Grid, Method, OpticsError, Propagation, Propagator, Real, fresnel_limit_m, masks,
};

const METHODS: [Method; 4] = [Method::Fresnel, Method::Fraunhofer, Method::AngularSpectrum, Method::Huygens];

fn field<T: Real>(n: usize, pitch: f64, amp: &[f64]) -> Field<T> {
    Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), amp).unwrap().cast()
}

fn psf<T: Real>(mask: &Field<T>, lambda: f64, d: f64, m: Method) -> Result<Vec<f64>, OpticsError> {
    let p = Propagator::<T>::new(mask.grid().n())?.psf(mask, Propagation::try_new(lambda, d)?, m)?;
    Ok(p.intensity.iter().map(|v| v.as_f64()).collect())
}

/// An opaque mask has zero energy: every method returns exact zeros, no
/// NaN (nothing divides by the energy).
#[test]
fn opaque_mask_gives_a_zero_psf() {
    let n = 16;
    for m in METHODS {
        let a = psf(&field::<f32>(n, 1e-5, &vec![0.0; n * n]), 550e-9, 1.0, m).unwrap();
        assert!(a.iter().all(|v| *v == 0.0), "{m:?}");
        let b = psf(&field::<f64>(n, 1e-5, &vec![0.0; n * n]), 550e-9, 1.0, m).unwrap();
        assert!(b.iter().all(|v| *v == 0.0), "{m:?}");
    }
}

/// A fully clear mask in the far field puts all energy in the DC sample
/// (≥ 1 − 1e-6 of it; exactly 1 in exact arithmetic, docs/PHYSICS.md §6 D23).
#[test]
fn fully_clear_mask_is_a_delta_in_the_far_field() {
    let n = 64;
    for f32_path in [false, true] {
        let amp = vec![1.0; n * n];
        let i = if f32_path {
            psf(&field::<f32>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fraunhofer)
        } else {
            psf(&field::<f64>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fraunhofer)
        }
        .unwrap();
        let c = n / 2;
        let frac = i[c * n + c] / i.iter().sum::<f64>();
        assert!(frac >= 1.0 - 1e-6, "f32={f32_path}: DC holds {frac}");
    }
}

/// A single open pixel has a flat |DFT|: (max − min)/mean ≤ 1e-12 (f64),
/// 5e-6 (f32), centred and off-centre (docs/PHYSICS.md §6 D24: measured
/// ≤ 1.25e-6 off-centre in f32). A direct test of |twiddle| = 1.
#[test]
fn single_open_pixel_is_flat() {
    let n = 128;
    for (y, x) in [(64usize, 64usize), (3, 101), (127, 0)] {
        let mut amp = vec![0.0; n * n];
        amp[y * n + x] = 1.0;
        for (f32_path, bound) in [(false, 1e-12), (true, 5e-6)] {
            let i = if f32_path {
                psf(&field::<f32>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fresnel)
            } else {
                psf(&field::<f64>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fresnel)
            }
            .unwrap();
            let (lo, hi) = i.iter().fold((f64::MAX, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
            let mean = i.iter().sum::<f64>() / i.len() as f64;
            assert!((hi - lo) / mean <= bound, "pixel ({y},{x}) f32={f32_path}: {:e}", (hi - lo) / mean);
        }
    }
}

/// One NaN or Inf sample is refused before any transform (one would
/// poison every output), naming its position; the output buffer is untouched.
#[test]
fn non_finite_samples_are_refused_before_any_transform() {
    let n = 32;
    let grid = Grid::try_new(n, 1e-5).unwrap();
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut data = vec![Complex::new(0.5f32, 0.0); n * n];
        data[5 * n + 7] = Complex::new(0.5, bad);
        assert!(Field::try_new(grid, data.clone()).is_err());
        // A field made finite and then poisoned through data_mut.
        let mut f = Field::try_new(grid, vec![Complex::new(0.5f32, 0.0); n * n]).unwrap();
        f.data_mut()[5 * n + 7] = Complex::new(bad, 0.0);
        let mut p = Propagator::<f32>::new(n).unwrap();
        let mut out = windshield_optics::Psf::empty(n);
        out.intensity = vec![7.0; n * n];
        for m in METHODS {
            let e = p.psf_into(&f, Propagation::try_new(550e-9, 1.0).unwrap(), m, &mut out).unwrap_err();
            assert!(e.to_string().contains("row 5, column 7"), "{e}");
            assert!(out.intensity.iter().all(|v| *v == 7.0), "output untouched on error");
        }
    }
}

/// Values just outside [0, 1]: an amplitude of 1 + 1e-9 or −1e-9 is
/// refused; a complex transmittance may exceed 1 by 1e-6 (rounding of
/// 16-bit files and phase factors), not by 2e-6.
#[test]
fn values_just_outside_the_range() {
    let g = Grid::try_new(2, 1e-5).unwrap();
    assert!(Field::<f64>::try_from_amplitude(g, &[1.0 + 1e-9, 0.0, 0.0, 0.0]).is_err());
    assert!(Field::<f64>::try_from_amplitude(g, &[-1e-9, 0.0, 0.0, 0.0]).is_err());
    let z = |m: f64| vec![Complex::new(m, 0.0), Complex::new(0.0, 0.0), Complex::new(0.0, 0.0), Complex::new(0.0, 0.0)];
    assert!(Field::try_transmittance(g, z(1.0 + 5e-7)).is_ok());
    assert!(Field::try_transmittance(g, z(1.0 + 2e-6)).is_err());
}

/// N = 2, a prime N and an odd N work and conserve energy (1e-12 in f64:
/// rustfft handles any length; prime lengths run Bluestein/Rader).
#[test]
fn tiny_and_prime_sizes() {
    for n in [2usize, 3, 61, 127] {
        let amp = support::uniform(n as u64, n * n);
        let m = field::<f64>(n, 1e-5, &amp);
        for method in [Method::Fresnel, Method::Fraunhofer] {
            let d = 2.0 * fresnel_limit_m(&m, 550e-9).max(1e-3);
            let p =
                Propagator::<f64>::new(n).unwrap().psf(&m, Propagation::try_new(550e-9, d).unwrap(), method).unwrap();
            assert!((p.energy() / m.energy() - 1.0).abs() < 1e-12, "n={n} {method:?}");
        }
    }
    assert!(Propagator::<f32>::new(1).is_err());
    assert!(Propagator::<f32>::new(16385).is_err(), "beyond MAX_N is refused, not attempted");
}

/// The largest size this test suite runs: 4096² in f32 (two 128 MiB
/// buffers), energy conserved to 1e-6 (f32 FFT, f64 sums).
#[test]
fn a_large_grid() {
    let n = 4096;
    let (amp, pitch) = masks::default_patch(n);
    let m = field::<f32>(n, pitch, &amp);
    let p = Propagator::<f32>::new(n)
        .unwrap()
        .psf(&m, Propagation::try_new(550e-9, 1.0).unwrap(), Method::Fresnel)
        .unwrap();
    assert!((p.energy() / m.energy() - 1.0).abs() < 1e-6);
    assert!(p.intensity.iter().all(|v| v.is_finite()));
}

/// Just below the single-FFT sampling limit the Fresnel method refuses; at
/// and just above it, it runs.
#[test]
fn distances_around_the_sampling_limit() {
    let n = 64;
    let m = field::<f64>(n, 1e-5, &vec![1.0; n * n]);
    let limit = fresnel_limit_m(&m, 550e-9);
    let mut p = Propagator::<f64>::new(n).unwrap();
    let below = Propagation::try_new(550e-9, limit * (1.0 - 1e-9)).unwrap();
    assert!(matches!(p.psf(&m, below, Method::Fresnel), Err(OpticsError::BelowSamplingLimit { .. })));
    // The limit is found while the row pass loads the mask: the refusal
    // still leaves a previous PSF as it was.
    let mut out = windshield_optics::Psf::empty(n);
    out.intensity = vec![7.0; n * n];
    assert!(p.psf_into(&m, below, Method::Fresnel, &mut out).is_err());
    assert!(out.intensity.iter().all(|v| *v == 7.0) && out.wavelength_m == 0.0, "output untouched on refusal");
    for factor in [1.0, 1.0 + 1e-9] {
        assert!(p.psf(&m, Propagation::try_new(550e-9, limit * factor).unwrap(), Method::Fresnel).is_ok());
    }
}

/// Very large distances reach the far field smoothly: at 1000·z_c the
/// Fresnel PSF equals the far-field one to 1e-3 rel-L2 (docs/PHYSICS.md §6 D30;
/// the residual chirp phase is π·N²/4/1000 rad at the corner).
#[test]
fn far_distances_approach_the_far_field() {
    let n = 128;
    let amp = masks::disc(n, 40.0, 4);
    let m = field::<f64>(n, 1e-5, &amp);
    let zc = n as f64 * 1e-10 / 550e-9;
    let mut last = f64::INFINITY;
    for ratio in [10.0, 100.0, 1000.0] {
        let f = psf(&m, 550e-9, ratio * zc, Method::Fresnel).unwrap();
        let g = psf(&m, 550e-9, ratio * zc, Method::Fraunhofer).unwrap();
        let e = support::rel_l2(&f, &g);
        assert!(e < last, "error must fall with distance");
        last = e;
    }
    assert!(last < 1e-3, "at 1000 z_c: {last:e}");
}

/// Bad scalars are errors naming the parameter, never panics.
#[test]
fn bad_scalars_are_named_errors() {
    for (l, d, name) in [
        (0.0, 1.0, "wavelength_m"),
        (-5e-7, 1.0, "wavelength_m"),
        (f64::NAN, 1.0, "wavelength_m"),
        (5e-7, 0.0, "distance_m"),
        (5e-7, f64::INFINITY, "distance_m"),
    ] {
        assert!(Propagation::try_new(l, d).unwrap_err().to_string().contains(name));
    }
    assert!(Grid::try_new(8, -1.0).unwrap_err().to_string().contains("pitch_m"));
    let m = field::<f32>(8, 1e-5, &vec![1.0; 64]);
    let e = Propagator::<f32>::new(16)
        .unwrap()
        .psf(&m, Propagation::try_new(5e-7, 1.0).unwrap(), Method::Fresnel)
        .unwrap_err();
    assert!(matches!(e, OpticsError::SizeMismatch { .. }), "{e:?}");
}

/// Summing 64 wavelengths in f32 against f64: rel-L2 ≤ 1e-5
/// (docs/PHYSICS.md §6 E34: naive f32 accumulation errs ~1e-6 at 401 terms).
#[test]
fn many_wavelengths_in_f32_match_f64() {
    let n = 64;
    let (amp, _) = masks::default_patch(n);
    let m64 = field::<f64>(n, 1e-5, &amp);
    let band = Band::try_new(380e-9, 780e-9, 64).unwrap();
    let a = spectral_psf(
        &m64.cast::<f32>(),
        0.5,
        &band,
        &SourceSpectrum::EqualEnergy,
        Method::Fraunhofer,
        SpectralMethod::PerWavelength,
    )
    .unwrap();
    let b =
        spectral_psf(&m64, 0.5, &band, &SourceSpectrum::EqualEnergy, Method::Fraunhofer, SpectralMethod::PerWavelength)
            .unwrap();
    let ya: Vec<f64> = a.xyz.iter().map(|v| v[1]).collect();
    let yb: Vec<f64> = b.xyz.iter().map(|v| v[1]).collect();
    assert!(support::rel_l2(&ya, &yb) < 1e-5, "{:e}", support::rel_l2(&ya, &yb));
}

/// f16 storage: peak-normalised with an f32 scale, a 1e5 headlight's PSF
/// keeps its energy to 1e-3 and has no Inf (raw f16 would overflow at 65504).
#[test]
fn f16_storage_keeps_energy_and_never_overflows() {
    let n = 256;
    let (amp, pitch) = masks::default_patch(n);
    let m = field::<f32>(n, pitch, &amp);
    let p = Propagator::<f32>::new(n)
        .unwrap()
        .psf(&m, Propagation::try_new(550e-9, 0.7).unwrap(), Method::Fraunhofer)
        .unwrap();
    let bright: Vec<f32> = p.intensity.iter().map(|v| v * 1e5).collect();
    let stored = F16Psf::from_intensity(&bright);
    let back = stored.to_intensity();
    assert!(back.iter().all(|v| v.is_finite()));
    let (e0, e1): (f64, f64) = (bright.iter().map(|v| *v as f64).sum(), back.iter().map(|v| *v as f64).sum());
    assert!((e1 / e0 - 1.0).abs() < 1e-3, "energy {e0} -> {e1}");
    assert!(half::f16::from_f32(1e5).is_infinite(), "raw f16 would overflow");
    assert_eq!(F16Psf::from_intensity(&[0.0; 4]).to_intensity(), vec![0.0; 4], "an opaque PSF stores as zeros");
}

/// Denormal inputs (f32 subnormal amplitudes) give finite outputs.
#[test]
fn denormal_inputs_stay_finite() {
    let n = 32;
    let amp = vec![1e-40f64; n * n];
    let m = field::<f32>(n, 1e-5, &amp);
    for method in [Method::Fresnel, Method::Fraunhofer] {
        let i = psf(&m, 550e-9, 1.0, method).unwrap();
        assert!(i.iter().all(|v| v.is_finite() && *v >= 0.0), "{method:?}");
    }
}

fn mask_strategy() -> impl Strategy<Value = (usize, Vec<f64>)> {
    prop::sample::select(vec![4usize, 8, 15, 16, 31, 32])
        .prop_flat_map(|n| (Just(n), prop::collection::vec(0.0f64..=1.0, n * n)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random valid masks and parameters: finite output, energy conserved
    /// (1e-10 in f64), and the mirrored mask's PSF is the mirrored PSF.
    #[test]
    fn random_masks_conserve_energy_and_mirror((n, amp) in mask_strategy(), lambda_nm in 380.0f64..780.0, pitch_um in 2.0f64..50.0, d_factor in 1.0f64..100.0, far in any::<bool>()) {
        let (lambda, pitch) = (lambda_nm * 1e-9, pitch_um * 1e-6);
        let m = field::<f64>(n, pitch, &amp);
        let d = d_factor * (n as f64 * pitch * pitch / lambda);
        let method = if far { Method::Fraunhofer } else { Method::Fresnel };
        let i = psf(&m, lambda, d, method).unwrap();
        prop_assert!(i.iter().all(|v| v.is_finite() && *v >= 0.0));
        let p_out = lambda * d / (n as f64 * pitch);
        let energy: f64 = i.iter().sum::<f64>() * p_out * p_out;
        if m.energy() > 0.0 {
            prop_assert!((energy / m.energy() - 1.0).abs() < 1e-10);
        }
        if n % 2 == 1 {
            let mirrored: Vec<f64> = (0..n * n).map(|k| amp[(k / n) * n + (n - 1 - k % n)]).collect();
            let j = psf(&field::<f64>(n, pitch, &mirrored), lambda, d, method).unwrap();
            let peak = i.iter().cloned().fold(0.0, f64::max).max(1e-300);
            for k in 0..n * n {
                prop_assert!((i[k] - j[(k / n) * n + (n - 1 - k % n)]).abs() <= 1e-10 * peak);
            }
        }
    }

    /// Features scale with λd: doubling the distance doubles the output
    /// pitch and leaves the far-field intensity pattern (per sample) × 1/4.
    #[test]
    fn far_field_scales_with_lambda_d((n, amp) in mask_strategy(), d in 0.1f64..10.0) {
        let m = field::<f64>(n, 1e-5, &amp);
        let a = psf(&m, 550e-9, d, Method::Fraunhofer).unwrap();
        let b = psf(&m, 550e-9, 2.0 * d, Method::Fraunhofer).unwrap();
        let peak = a.iter().cloned().fold(0.0, f64::max).max(1e-300);
        for k in 0..n * n {
            prop_assert!((a[k] - 4.0 * b[k]).abs() <= 1e-12 * peak);
        }
    }

    /// Invalid parameters are errors that name the parameter, never
    /// panics; valid ones are accepted and propagate to a finite PSF.
    #[test]
    fn invalid_parameters_are_errors(n in 0usize..4, pitch in prop::num::f64::ANY, lambda in prop::num::f64::ANY, d in prop::num::f64::ANY) {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        match Grid::try_new(n, pitch) {
            Ok(_) => prop_assert!(n >= 2 && ok(pitch)),
            Err(e) => {
                prop_assert!(n < 2 || !ok(pitch));
                let named = if n < 2 { "n" } else { "pitch_m" };
                prop_assert!(e.to_string().contains(named), "{e} names {named}");
            }
        }
        match Propagation::try_new(lambda, d) {
            Ok(_) => prop_assert!(ok(lambda) && ok(d)),
            Err(e) => {
                prop_assert!(!ok(lambda) || !ok(d));
                let named = if !ok(lambda) { "wavelength_m" } else { "distance_m" };
                prop_assert!(e.to_string().contains(named), "{e} names {named}");
            }
        }
        if let (Ok(g), Ok(prop)) = (Grid::try_new(n.max(2), pitch), Propagation::try_new(lambda, d)) {
            let m = Field::<f64>::try_from_amplitude(g, &vec![1.0; g.len()]).unwrap();
            // Auto picks a method that applies, or refuses with a reason.
            if let Ok(psf) = Propagator::<f64>::new(g.n()).unwrap().psf(&m, prop, Method::Auto) {
                prop_assert!(psf.intensity.iter().all(|v| v.is_finite() && *v >= 0.0));
            }
        }
    }
}
