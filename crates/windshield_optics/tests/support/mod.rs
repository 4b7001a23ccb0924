//! Test support: independent references (Fresnel integrals, a naive DFT)
//! and small metrics, all in f64.
#![allow(dead_code)]

use windshield_optics::Complex;

/// Fresnel integrals `(C(x), S(x))` with `C(x) = ∫₀ˣ cos(πt²/2) dt`, to
/// ~1e-14: the power series below 1.5 and the continued fraction of the
/// complementary error function above (Press et al., *Numerical Recipes in
/// C*, 2nd ed., §6.9, routine `frenel`), in f64 with EPS = 1e-15.
pub fn fresnel_cs(x: f64) -> (f64, f64) {
    use std::f64::consts::{FRAC_PI_2, PI};
    const EPS: f64 = 1e-15;
    const FPMIN: f64 = 1e-300;
    let ax = x.abs();
    let (c, s) = if ax < FPMIN.sqrt() {
        (ax, 0.0)
    } else if ax <= 1.5 {
        let (mut sum, mut sums, mut sumc) = (0.0, 0.0, ax);
        let (mut sign, fact, mut odd, mut term, mut n) = (1.0, FRAC_PI_2 * ax * ax, true, ax, 3.0);
        for k in 1..200 {
            term *= fact / k as f64;
            sum += sign * term / n;
            let test = sum.abs() * EPS;
            if odd {
                sign = -sign;
                sums = sum;
                sum = sumc;
            } else {
                sumc = sum;
                sum = sums;
            }
            if term < test {
                break;
            }
            odd = !odd;
            n += 2.0;
        }
        (sumc, sums)
    } else {
        let pix2 = PI * ax * ax;
        let one = Complex::new(1.0, 0.0);
        let mut b = Complex::new(1.0, -pix2);
        let mut cc = Complex::new(1.0 / FPMIN, 0.0);
        let mut d = one / b;
        let mut h = d;
        let mut n = -1.0;
        for _ in 2..200 {
            n += 2.0;
            let a = -n * (n + 1.0);
            b += Complex::new(4.0, 0.0);
            d = one / (d * a + b);
            cc = b + Complex::new(a, 0.0) / cc;
            let del = cc * d;
            h *= del;
            if (del.re - 1.0).abs() + del.im.abs() < EPS {
                break;
            }
        }
        h *= Complex::new(ax, -ax);
        let cs = Complex::new(0.5, 0.5) * (one - Complex::new((0.5 * pix2).cos(), (0.5 * pix2).sin()) * h);
        (cs.re, cs.im)
    };
    if x < 0.0 { (-c, -s) } else { (c, s) }
}

/// Intensity (unit plane wave) at `x` of a 1-D slit of width `a` centred
/// at 0, at distance `d`, wavelength `lambda` (Goodman, *Introduction to
/// Fourier Optics*, 3rd ed., §4.5.1, eq. 4-33 to 4-35): `½|ΔC + jΔS|²`.
pub fn slit_intensity(x: f64, a: f64, d: f64, lambda: f64) -> f64 {
    let k = (2.0 / (lambda * d)).sqrt();
    let (c1, s1) = fresnel_cs(-k * (a / 2.0 + x));
    let (c2, s2) = fresnel_cs(k * (a / 2.0 - x));
    0.5 * ((c2 - c1).powi(2) + (s2 - s1).powi(2))
}

/// Relative L2 distance `‖a − b‖/‖b‖`.
pub fn rel_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// Centred naive 2-D DFT in f64, `Σ_n x_n e^{−2πi(n−c)(k−c)/N}`, with the
/// twiddle index reduced mod N in integers (exact twiddles).
pub fn naive_centred_dft(x: &[Complex<f64>], n: usize) -> Vec<Complex<f64>> {
    let c = (n / 2) as i64;
    let n_i = n as i64;
    let tw: Vec<Complex<f64>> = (0..n)
        .map(|m| {
            let a = -2.0 * std::f64::consts::PI * m as f64 / n as f64;
            Complex::new(a.cos(), a.sin())
        })
        .collect();
    let mut out = vec![Complex::new(0.0, 0.0); n * n];
    for ky in 0..n {
        for kx in 0..n {
            let mut s = Complex::new(0.0, 0.0);
            for y in 0..n {
                for xi in 0..n {
                    let m = ((ky as i64 - c) * (y as i64 - c) + (kx as i64 - c) * (xi as i64 - c)).rem_euclid(n_i);
                    s += x[y * n + xi] * tw[m as usize];
                }
            }
            out[ky * n + kx] = s;
        }
    }
    out
}

/// Deterministic uniform numbers in [0, 1).
pub fn uniform(seed: u64, count: usize) -> Vec<f64> {
    let mut rng = windshield_optics::rng::SplitMix64::new(seed);
    (0..count).map(|_| rng.next_f64()).collect()
}

#[test]
fn fresnel_integrals_match_published_values() {
    // Abramowitz & Stegun, Table 7.7 (C(1), S(1), C(2), S(2), C(3.5)).
    let cases = [
        (1.0, 0.779_893_400_4, 0.438_259_147_4),
        (2.0, 0.488_253_406_1, 0.343_415_678_4),
        (0.5, 0.492_344_225_9, 0.064_732_432_9),
    ];
    for (x, c, s) in cases {
        let (gc, gs) = fresnel_cs(x);
        assert!((gc - c).abs() < 1e-9 && (gs - s).abs() < 1e-9, "x={x}: {gc} {gs}");
    }
    let (c, s) = fresnel_cs(1e4);
    assert!((c - 0.5).abs() < 1e-4 && (s - 0.5).abs() < 1e-4);
}
