//! The propagators against references independent of their code:
//! a naive DFT, Parseval, Airy, slit zeros, grating orders, Talbot
//! self-imaging, analytic Fresnel integrals, and the Huygens integral.
//! Tolerances and their sources are stated per test (docs/PHYSICS.md §6).

mod support;

use support::*;
use windshield_optics::{Complex, Field, Grid, Method, OpticsError, Propagation, Propagator, Real, masks};

fn field<T: Real>(n: usize, pitch: f64, amp: &[f64]) -> Field<T> {
    Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), amp).unwrap().cast()
}

fn intensity<T: Real>(mask: &Field<T>, lambda: f64, d: f64, method: Method) -> (Vec<f64>, f64) {
    let psf = Propagator::<T>::new(mask.grid().n())
        .unwrap()
        .psf(mask, Propagation::try_new(lambda, d).unwrap(), method)
        .unwrap();
    (psf.intensity.iter().map(|v| v.as_f64()).collect(), psf.grid.pitch_m())
}

/// Fresnel and far field against the naive f64 DFT of the chirped mask:
/// f64 rel-L2 ≤ 1e-12 (docs/PHYSICS.md §6 A1 gives 1e-13 for the bare FFT; the
/// chirp product adds a few ulps), for even and odd N.
#[test]
fn fresnel_and_fraunhofer_match_a_naive_dft() {
    for n in [8usize, 15, 16] {
        let (pitch, lambda, d) = (10e-6, 550e-9, 2.0 * n as f64 * 1e-10 / 550e-9);
        let amp = uniform(n as u64, n * n);
        let mask = field::<f64>(n, pitch, &amp);
        for method in [Method::Fresnel, Method::Fraunhofer] {
            let alpha = if method == Method::Fresnel { pitch * pitch / (lambda * d) } else { 0.0 };
            let c = (n / 2) as f64;
            let chirped: Vec<Complex<f64>> = (0..n * n)
                .map(|i| {
                    let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
                    let ph = std::f64::consts::PI * alpha * (x * x + y * y);
                    Complex::new(amp[i], 0.0) * Complex::new(ph.cos(), ph.sin())
                })
                .collect();
            let scale = (pitch * pitch / (lambda * d)).powi(2);
            let want: Vec<f64> = naive_centred_dft(&chirped, n).iter().map(|z| z.norm_sqr() * scale).collect();
            let (got, _) = intensity(&mask, lambda, d, method);
            let e = rel_l2(&got, &want);
            assert!(e < 1e-12, "n={n} {method:?}: rel L2 {e:e}");
        }
    }
}

/// Parseval with the physical K: Σ I·Δx2² = Σ|t|²·Δx1². f64 ≤ 1e-12, f32
/// ≤ 1e-6 (docs/PHYSICS.md §6 C19), at d ∈ {1, 10}·z_c and λ ∈ {380, 550, 780} nm.
#[test]
fn energy_is_conserved_by_the_fft_methods() {
    let n = 256;
    let pitch = 8e-6;
    let (amp, _) = masks::default_patch(n);
    for lambda in [380e-9, 550e-9, 780e-9] {
        let zc = n as f64 * pitch * pitch / lambda;
        for d in [zc, 10.0 * zc] {
            for method in [Method::Fresnel, Method::Fraunhofer] {
                let m64 = field::<f64>(n, pitch, &amp);
                let (i64_, p64) = intensity(&m64, lambda, d, method);
                let e64 = i64_.iter().sum::<f64>() * p64 * p64 / m64.energy() - 1.0;
                assert!(e64.abs() < 1e-12, "f64 {method:?} λ={lambda} d={d}: {e64:e}");
                let m32 = field::<f32>(n, pitch, &amp);
                let (i32_, p32) = intensity(&m32, lambda, d, method);
                let e32 = i32_.iter().sum::<f64>() * p32 * p32 / m32.energy() - 1.0;
                assert!(e32.abs() < 1e-6, "f32 {method:?} λ={lambda} d={d}: {e32:e}");
            }
        }
    }
}

/// Huygens conserves energy only up to what leaves its window and to its
/// obliquity factor; for a small aperture whose pattern fits the window,
/// the loss measured is 2e-3 of the energy: bound 1e-2. The angular
/// spectrum loses only evanescent and band-limited waves: bound 1e-3.
#[test]
fn energy_of_huygens_and_angular_spectrum() {
    let n = 64;
    let (pitch, lambda) = (10e-6, 500e-9);
    let amp = masks::disc(n, 16.0, 4);
    let mask = field::<f64>(n, pitch, &amp);
    let zc = n as f64 * pitch * pitch / lambda;
    let (ih, ph) = intensity(&mask, lambda, 4.0 * zc, Method::Huygens);
    let eh = ih.iter().sum::<f64>() * ph * ph / mask.energy() - 1.0;
    assert!(eh.abs() < 1e-2, "huygens energy error {eh:e}");
    let (ia, pa) = intensity(&mask, lambda, 0.2 * zc, Method::AngularSpectrum);
    let ea = ia.iter().sum::<f64>() * pa * pa / mask.energy() - 1.0;
    assert!(ea.abs() < 1e-3, "angular spectrum energy error {ea:e}");
}

/// Airy: a disc of M = 64 px in a 1024² far field has its first zero at
/// 1.2197·N/M = 19.515 px (Goodman eq. 4-31) within 1 % (measured 0.1 %,
/// docs/PHYSICS.md §6 C16), 83.8 % of the energy inside it (± 2 %: the
/// pixel-sum discretisation), and its peak on the axis sample.
#[test]
fn airy_first_zero_and_encircled_energy() {
    let (n, m) = (1024usize, 64.0);
    let mask = field::<f64>(n, 1e-5, &masks::disc(n, m, 8));
    let (i, _) = intensity(&mask, 550e-9, 10.0, Method::Fraunhofer);
    let c = n / 2;
    let peak = i.iter().cloned().fold(0.0, f64::max);
    assert_eq!(i[c * n + c], peak, "peak is on the axis sample");
    // First local minimum along +x, refined by a parabola through 3 samples.
    let row = &i[c * n..(c + 1) * n];
    let k = (c + 1..c + 40).find(|&k| row[k] < row[k - 1] && row[k] <= row[k + 1]).unwrap();
    let (a, b, cc) = (row[k - 1], row[k], row[k + 1]);
    let zero = (k - c) as f64 + 0.5 * (a - cc) / (a - 2.0 * b + cc);
    let want = 1.2197 * n as f64 / m;
    assert!((zero / want - 1.0).abs() < 0.01, "first zero at {zero} px, theory {want}");
    let inside: f64 = (0..n * n)
        .filter(|&j| {
            let (y, x) = ((j / n) as f64 - c as f64, (j % n) as f64 - c as f64);
            (x * x + y * y).sqrt() < want
        })
        .map(|j| i[j])
        .sum();
    let frac = inside / i.iter().sum::<f64>();
    assert!((frac - 0.838).abs() < 0.02, "encircled energy {frac}");
}

/// A slit of W samples with W dividing N has exact far-field zeros at bins
/// m·N/W: |X|²/peak ≤ 1e-20 (f64) and 1e-10 (f32) (docs/PHYSICS.md §6 C17).
#[test]
fn slit_has_exact_zeros() {
    let (n, w) = (256usize, 16usize);
    let amp = masks::rect(n, w, n);
    let c = n / 2;
    for (bound, is_f32) in [(1e-20, false), (1e-10, true)] {
        let i = if is_f32 {
            intensity(&field::<f32>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fraunhofer).0
        } else {
            intensity(&field::<f64>(n, 1e-5, &amp), 550e-9, 1.0, Method::Fraunhofer).0
        };
        let peak = i[c * n + c];
        for m in 1..w / 2 {
            let k = c + m * n / w;
            assert!(i[c * n + k] / peak <= bound, "f32={is_f32} order {m}: {:e}", i[c * n + k] / peak);
        }
        // And it is symmetric about the axis (odd-free: the slit spans c−8…c+7,
        // so compare |X| which is symmetric for a real mask).
        for k in 1..c {
            let (a, b) = (i[c * n + c + k], i[c * n + c - k]);
            assert!((a - b).abs() <= 1e-6 * peak, "asymmetry at {k}");
        }
    }
}

/// 50 % grating of period P = 16 px: orders at m·N/P with the discrete
/// ratios [sin(πm/2)/((P/2)·sin(πm/P))]² (I₁/I₀ = 0.4105), even orders
/// zero; 1e-9 relative in f64 (docs/PHYSICS.md §6 C18).
#[test]
fn grating_order_ratios() {
    let (n, p) = (256usize, 16usize);
    let (i, _) = intensity(&field::<f64>(n, 1e-5, &masks::grating(n, p)), 550e-9, 1.0, Method::Fraunhofer);
    let c = n / 2;
    let i0 = i[c * n + c];
    for m in 1..p / 2 {
        let want = ((std::f64::consts::PI * m as f64 / 2.0).sin()
            / ((p as f64 / 2.0) * (std::f64::consts::PI * m as f64 / p as f64).sin()))
        .powi(2);
        let got = i[c * n + c + m * n / p] / i0;
        if m % 2 == 0 {
            assert!(got < 1e-20, "even order {m}: {got:e}");
        } else {
            assert!((got / want - 1.0).abs() < 1e-9, "order {m}: {got} vs {want}");
        }
    }
    let off: f64 = (0..n).filter(|k| (k + n - c) % (n / p) != 0).map(|k| i[c * n + k]).fold(0.0, f64::max);
    assert!(off / i0 < 1e-20, "off-order energy {:e}", off / i0);
}

/// Talbot self-imaging: grating period P px, N = 2P², d = 2p²/λ: the
/// intensity equals |t|² to 1e-10 (f64) and 1e-5 (f32) (docs/PHYSICS.md
/// §6 C15, measured 6.7e-14). Catches chirp sign, centring and |K| at once.
#[test]
fn talbot_self_image() {
    let (p, n) = (16usize, 512usize);
    let (pitch, lambda) = (5e-6, 600e-9);
    let period = p as f64 * pitch;
    let d = 2.0 * period * period / lambda;
    let amp = masks::grating(n, p);
    let (i64_, p_out) = intensity(&field::<f64>(n, pitch, &amp), lambda, d, Method::Fresnel);
    assert!((p_out / pitch - 1.0).abs() < 1e-12, "output pitch equals input pitch at z_T = z_c");
    let e64 = i64_.iter().zip(&amp).map(|(a, t)| (a - t * t).abs()).fold(0.0, f64::max);
    assert!(e64 < 1e-10, "f64 Talbot error {e64:e}");
    let (i32_, _) = intensity(&field::<f32>(n, pitch, &amp), lambda, d, Method::Fresnel);
    let e32 = i32_.iter().zip(&amp).map(|(a, t)| (a - t * t).abs()).fold(0.0, f64::max);
    assert!(e32 < 1e-5, "f32 Talbot error {e32:e}");
}

/// Max |ΔI| of the single-FFT Fresnel PSF of an odd square against the
/// analytic product of Fresnel-integral slits.
fn square_error(n: usize, side: usize, pitch: f64, lambda: f64, d: f64, method: Method) -> f64 {
    square_errors(n, side, pitch, lambda, d, method).0
}

/// (max |ΔI|, rel-L2) of a square's PSF against the Fresnel integrals.
fn square_errors(n: usize, side: usize, pitch: f64, lambda: f64, d: f64, method: Method) -> (f64, f64) {
    let mask = field::<f64>(n, pitch, &masks::rect(n, side, side));
    let (i, p_out) = intensity(&mask, lambda, d, method);
    let a = side as f64 * pitch;
    let grid = Grid::try_new(n, p_out).unwrap();
    let line: Vec<f64> = (0..n).map(|k| slit_intensity(grid.coord_m(k), a, d, lambda)).collect();
    // 2-D intensity = product of the 1-D slit intensities (separable).
    let want: Vec<f64> = (0..n * n).map(|j| line[j / n] * line[j % n]).collect();
    let worst = i.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    (worst, rel_l2(&i, &want))
}

/// Square of side L/8 against Fresnel integrals at N = 1024 (docs/PHYSICS.md
/// §6 C13: measured 4.1e-2, 1.3e-2, 4.3e-3, 1.7e-3 at 0.5, 1, 2, 5·z_c; bounds
/// are ~2× what this code measures, 2.08e-2, 6.28e-3, 2.05e-3, 8.63e-4,
/// since the error is deterministic discretisation). The error falls as d
/// grows.
#[test]
fn square_aperture_against_fresnel_integrals() {
    let (n, pitch, lambda) = (1024usize, 10e-6, 550e-9);
    let zc = n as f64 * pitch * pitch / lambda;
    let mut last = f64::INFINITY;
    for (ratio, bound) in [(0.5, 4.2e-2), (1.0, 1.3e-2), (2.0, 4.1e-3), (5.0, 1.7e-3)] {
        let e = square_error(n, 127, pitch, lambda, ratio * zc, Method::Fresnel);
        assert!(e < bound, "d = {ratio} z_c: max |dI| = {e:e} > {bound:e}");
        assert!(e < last, "error must fall with d: {e:e} after {last:e}");
        last = e;
    }
}

/// The same physical square (1.27 mm, window 10 mm) sampled ever finer:
/// the discretisation error falls as N grows.
#[test]
fn square_aperture_error_shrinks_with_n() {
    let (lambda, d, window) = (550e-9, 1.0, 10.24e-3);
    let mut errors = vec![];
    for (n, side) in [(256usize, 31usize), (512, 63), (1024, 127)] {
        errors.push(square_error(n, side, window / n as f64, lambda, d, Method::Fresnel));
    }
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "errors {errors:?}");
}

/// Below the sampling limit the single FFT refuses (docs/PHYSICS.md §6 C14);
/// the band-limited angular spectrum is valid there. Against Fresnel
/// integrals at 0.1·z_c its rel-L2 is 8.9e-2 (bound 0.18), dominated by the
/// hard edge's discretisation at Fresnel number 62, as for any sampled
/// method; the single FFT would be off by 3.8 (max) here. At z_c both
/// methods agree with the integrals to 7.7e-3 / 7.8e-3.
#[test]
fn below_the_limit_fresnel_refuses_and_angular_spectrum_works() {
    let (n, pitch, lambda) = (256usize, 10e-6, 550e-9);
    let zc = n as f64 * pitch * pitch / lambda;
    let mask = field::<f64>(n, pitch, &masks::rect(n, 63, 63));
    let prop = Propagation::try_new(lambda, 0.1 * zc).unwrap();
    let mut p = Propagator::<f64>::new(n).unwrap();
    match p.psf(&mask, prop, Method::Fresnel) {
        Err(OpticsError::BelowSamplingLimit { limit_m, .. }) => {
            // Support ±31 samples about the axis: D = 62·Δx, limit = D·Δx/λ.
            assert!((limit_m / (62.0 * pitch * pitch / lambda) - 1.0).abs() < 1e-12, "limit {limit_m}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let auto = p.psf(&mask, prop, Method::Auto).unwrap();
    assert_eq!(auto.method, Method::AngularSpectrum);
    let (_, e) = square_errors(n, 63, pitch, lambda, 0.1 * zc, Method::AngularSpectrum);
    assert!(e < 0.18, "angular spectrum rel-L2 {e}");
    let (_, e_as) = square_errors(n, 63, pitch, lambda, zc, Method::AngularSpectrum);
    let (_, e_fr) = square_errors(n, 63, pitch, lambda, zc, Method::Fresnel);
    assert!(e_as < 1.6e-2 && e_fr < 1.6e-2, "at z_c: AS {e_as:e}, Fresnel {e_fr:e}");
    let above = Propagation::try_new(lambda, zc).unwrap();
    assert_eq!(p.psf(&mask, above, Method::Auto).unwrap().method, Method::Fresnel);
}

/// The direct Huygens–Fresnel integral approaches the single-FFT Fresnel
/// pattern as d grows (the paraxial error falls as (D/d)²), compared over
/// the central half of the window where neither aliases.
#[test]
fn huygens_converges_to_fresnel_with_distance() {
    let (n, pitch, lambda) = (64usize, 10e-6, 500e-9);
    let mask = field::<f64>(n, pitch, &masks::disc(n, 20.0, 4));
    let zc = n as f64 * pitch * pitch / lambda;
    let c = n / 2;
    let centre = |v: &[f64]| -> Vec<f64> {
        (0..n * n).filter(|i| (i / n).abs_diff(c) < n / 4 && (i % n).abs_diff(c) < n / 4).map(|i| v[i]).collect()
    };
    let mut errors = vec![];
    for ratio in [1.0, 4.0, 16.0] {
        let (h, _) = intensity(&mask, lambda, ratio * zc, Method::Huygens);
        let (f, _) = intensity(&mask, lambda, ratio * zc, Method::Fresnel);
        errors.push(rel_l2(&centre(&h), &centre(&f)));
    }
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "errors {errors:?}");
    assert!(errors[2] < 1e-2, "at 16 z_c rel-L2 {:e}", errors[2]);
}

/// f32 against f64 on a streaked 1024² patch at d = z_c: max |ΔI| ≤ 2e-6 ×
/// peak (docs/PHYSICS.md §6 B12: measured 4.3e-7 with the reduced chirp,
/// 1.4e-5 without).
#[test]
fn f32_matches_f64_to_the_hdr_floor() {
    let n = 1024;
    let (amp, pitch) = masks::default_patch(n);
    let lambda = 587.5618e-9;
    let d = n as f64 * pitch * pitch / lambda;
    let (a, _) = intensity(&field::<f32>(n, pitch, &amp), lambda, d, Method::Fresnel);
    let (b, _) = intensity(&field::<f64>(n, pitch, &amp), lambda, d, Method::Fresnel);
    let peak = b.iter().cloned().fold(0.0, f64::max);
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst <= 2e-6 * peak, "max |dI| = {:e} x peak", worst / peak);
}

/// Mirroring the mask left-right mirrors the PSF (docs/PHYSICS.md §6 C21).
#[test]
fn mirrored_mask_gives_mirrored_psf() {
    let n = 65; // odd: the mirror about the axis sample is exact
    let amp = uniform(3, n * n);
    let mirrored: Vec<f64> = (0..n * n).map(|i| amp[(i / n) * n + (n - 1 - i % n)]).collect();
    for method in [Method::Fresnel, Method::Fraunhofer] {
        let (a, _) = intensity(&field::<f64>(n, 1e-5, &amp), 550e-9, 1.0, method);
        let (b, _) = intensity(&field::<f64>(n, 1e-5, &mirrored), 550e-9, 1.0, method);
        let peak = a.iter().cloned().fold(0.0, f64::max);
        for i in 0..n * n {
            let j = (i / n) * n + (n - 1 - i % n);
            assert!((a[i] - b[j]).abs() <= 1e-12 * peak, "{method:?} sample {i}");
        }
    }
}

/// Below the single-FFT limit z_c the band-limited angular spectrum is the
/// better of the two (what `Method::Auto` picks there), and its error
/// against the Fresnel integrals falls as the distance grows (a square of
/// 63 samples at N = 256; measured rel-L2 8.9e-2, 2.0e-2, 7.7e-3 at 0.1,
/// 0.5, 1 z_c, single-FFT Fresnel 2.4e-2 at 0.5 z_c).
#[test]
fn angular_spectrum_error_falls_with_distance_and_beats_single_fft_below_z_c() {
    let (n, pitch, lambda) = (256usize, 10e-6, 550e-9);
    let zc = n as f64 * pitch * pitch / lambda;
    let errors: Vec<(f64, f64)> =
        [0.1, 0.5, 1.0].iter().map(|r| square_errors(n, 63, pitch, lambda, r * zc, Method::AngularSpectrum)).collect();
    for w in errors.windows(2) {
        assert!(w[1].0 < w[0].0 && w[1].1 < w[0].1, "the error must fall with distance: {errors:?}");
    }
    let (as_max, as_l2) = errors[1];
    let (fr_max, fr_l2) = square_errors(n, 63, pitch, lambda, 0.5 * zc, Method::Fresnel);
    assert!(
        as_max < fr_max && as_l2 < fr_l2,
        "at 0.5 z_c: AS ({as_max:e}, {as_l2:e}) vs Fresnel ({fr_max:e}, {fr_l2:e})"
    );
    assert!(as_l2 < 4e-2, "angular spectrum at 0.5 z_c: rel-L2 {as_l2:e} (measured 2.0e-2)");
}
