//! The Fresnel chirp `exp(jk(x²+y²)/(2d))`, computed so that f32 keeps it.
//!
//! On the grid `x = (i − ⌊N/2⌋)·Δx` the phase is `π·α·(i'² + j'²)` with
//! `α = Δx²/(λd)`. The phase reaches 10³–10⁴ rad at the corners; cast to f32
//! directly it loses ~1e-4 rad (docs/PHYSICS.md §4). Here it is reduced
//! modulo 2π in f64 *per axis* (the chirp is separable) and only the unit
//! phasor is cast: the 2-D phasor is the product of two f32 phasors,
//! accurate to a few 1e-8 rad. LightPipes' `Forvard` and rustfft's Bluestein
//! twiddles reduce their phases the same way (docs/PHYSICS.md §4).

use crate::real::Real;
use rustfft::num_complex::Complex;

/// `exp(jπ·α·(i − ⌊N/2⌋)²)` for `i` in `0..n`, phases reduced in f64.
pub fn axis_chirp<T: Real>(n: usize, alpha: f64, out: &mut Vec<Complex<T>>) {
    out.clear();
    let c = (n / 2) as f64;
    out.extend((0..n).map(|i| {
        let ip = i as f64 - c;
        // (α·i'²) mod 2, then ·π: the reduced phase lies in [0, 2π).
        let half_turns = (alpha * ip * ip).rem_euclid(2.0);
        let (s, co) = (std::f64::consts::PI * half_turns).sin_cos();
        Complex::new(T::of_f64(co), T::of_f64(s))
    }));
}

/// Row `src` of a mask times the chirp, rotated by `c = ⌊N/2⌋` (the row's
/// ifftshift): `dst[k] = src[(k + c) mod N]·(chirp[(k + c) mod N]·cy)`, with
/// `cy` the row's own axis phasor. Returns whether every sample of `src` is
/// finite (`grid::all_finite`, made while the row is in cache).
///
/// The loop is compiled three times, for the baseline target, AVX2 and
/// AVX-512, and the widest the CPU has is chosen at run time: the row pass
/// calls it from a closure that the compiler otherwise builds for the
/// baseline's two-lane vectors only. No fused multiply-add is formed (Rust
/// never contracts `a·b + c`), so all three give the same bits.
pub fn chirped_row<T: Real>(src: &[Complex<T>], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) -> bool {
    assert!(src.len() == dst.len() && chirp.len() == dst.len(), "row of {}, chirp of {}", src.len(), chirp.len());
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { chirped_row_avx512(src, chirp, cy, dst) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { chirped_row_avx2(src, chirp, cy, dst) };
        }
    }
    chirped_row_body(src, chirp, cy, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn chirped_row_avx512<T: Real>(
    src: &[Complex<T>],
    chirp: &[Complex<T>],
    cy: Complex<T>,
    dst: &mut [Complex<T>],
) -> bool {
    chirped_row_body(src, chirp, cy, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chirped_row_avx2<T: Real>(src: &[Complex<T>], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) -> bool {
    chirped_row_body(src, chirp, cy, dst)
}

#[inline(always)]
fn chirped_row_body<T: Real>(src: &[Complex<T>], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) -> bool {
    let n = dst.len();
    let c = n / 2;
    let finite = crate::grid::all_finite(src);
    // The rotation by ⌊N/2⌋: two runs.
    let (head, tail) = dst.split_at_mut(n - c);
    for (v, (s, ch)) in head.iter_mut().zip(src[c..].iter().zip(&chirp[c..])) {
        *v = *s * (*ch * cy);
    }
    for (v, (s, ch)) in tail.iter_mut().zip(src[..c].iter().zip(&chirp[..c])) {
        *v = *s * (*ch * cy);
    }
    finite
}

/// [`chirped_row`] of a real row (an amplitude mask's): `dst[k] =
/// (chirp[(k + c) mod N]·cy)·src[(k + c) mod N]`, the same bits as the
/// complex row with zero imaginary parts up to the sign of zeros (a zero
/// imaginary part adds `±0`), reading half the bytes. The row is finite by
/// construction ([`crate::AmplitudeMask`] checks its samples), so nothing
/// is checked here.
pub fn chirped_real_row<T: Real>(src: &[T], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) {
    assert!(src.len() == dst.len() && chirp.len() == dst.len(), "row of {}, chirp of {}", src.len(), chirp.len());
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { chirped_real_row_avx512(src, chirp, cy, dst) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { chirped_real_row_avx2(src, chirp, cy, dst) };
        }
    }
    chirped_real_row_body(src, chirp, cy, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn chirped_real_row_avx512<T: Real>(src: &[T], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) {
    chirped_real_row_body(src, chirp, cy, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chirped_real_row_avx2<T: Real>(src: &[T], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) {
    chirped_real_row_body(src, chirp, cy, dst)
}

#[inline(always)]
fn chirped_real_row_body<T: Real>(src: &[T], chirp: &[Complex<T>], cy: Complex<T>, dst: &mut [Complex<T>]) {
    let n = dst.len();
    let c = n / 2;
    let (head, tail) = dst.split_at_mut(n - c);
    for (v, (s, ch)) in head.iter_mut().zip(src[c..].iter().zip(&chirp[c..])) {
        let w = *ch * cy;
        *v = Complex::new(*s * w.re, *s * w.im);
    }
    for (v, (s, ch)) in tail.iter_mut().zip(src[..c].iter().zip(&chirp[..c])) {
        let w = *ch * cy;
        *v = Complex::new(*s * w.re, *s * w.im);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/PHYSICS.md §6 B11: the f32 phasor against f64 `e^{jπα(i²+j²)}` at
    /// N = 4096, d = z_c (α = 1/N), max phase error ≤ 1e-6 rad. A direct f32
    /// phase evaluation reaches ~6e-4 rad here.
    #[test]
    fn f32_chirp_phase_error_is_below_a_microradian() {
        let n = 4096usize;
        let alpha = 1.0 / n as f64;
        let mut chirp = Vec::new();
        axis_chirp::<f32>(n, alpha, &mut chirp);
        let c = (n / 2) as f64;
        let mut worst = 0.0f64;
        for &(i, j) in &[(0usize, 0usize), (1, 4095), (17, 3001), (2048, 0), (4095, 4095), (100, 2900)] {
            let z = chirp[i] * chirp[j];
            let got = (z.im as f64).atan2(z.re as f64);
            let (ip, jp) = (i as f64 - c, j as f64 - c);
            let want = (std::f64::consts::PI * ((alpha * (ip * ip + jp * jp)) % 2.0))
                .sin()
                .atan2((std::f64::consts::PI * ((alpha * (ip * ip + jp * jp)) % 2.0)).cos());
            let mut d = (got - want).abs();
            if d > std::f64::consts::PI {
                d = 2.0 * std::f64::consts::PI - d;
            }
            worst = worst.max(d);
        }
        assert!(worst < 1e-6, "worst phase error {worst:e} rad");
    }

    #[test]
    fn naive_f32_phase_would_fail_the_same_bound() {
        // Guard that the test above is sharp: evaluating the phase in f32
        // without reduction errs by far more than 1e-6 rad near the corners.
        let n = 4096usize;
        let mut worst = 0.0f64;
        for (i, j) in [(-2048i64, -2048i64), (-1999, 1234), (2047, -1777), (-1500, 1999)] {
            let s = (i * i + j * j) as f64;
            let phase32 = std::f32::consts::PI * (1.0f32 / n as f32) * s as f32;
            let phase64 = std::f64::consts::PI * s / n as f64;
            let z32 = Complex::new(phase32.cos() as f64, phase32.sin() as f64);
            let z64 = Complex::new(phase64.cos(), phase64.sin());
            worst = worst.max((z32 - z64).norm());
        }
        assert!(worst > 1e-5, "{worst:e}");
    }
}
