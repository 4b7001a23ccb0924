//! A row of the micro patch stored as its transmittance, with the check
//! that every sample's modulus is within [`MODULUS_LIMIT`].
//!
//! The store of a patch without a film (each amplitude rounded once to the
//! field's precision, its imaginary part zero) is compiled three times, for
//! the baseline x86-64 target, AVX2 and AVX-512, and the widest the CPU has
//! is chosen at run time: built inside the row's closure it ran on the
//! baseline's two-lane vectors only, 12 % of a 512² patch. Conversions and
//! comparisons round the same way in every copy, so all three give the same
//! bits.

use crate::real::Real;
use rustfft::num_complex::Complex;
use std::mem::MaybeUninit;

/// The largest |amplitude| a transmittance may have: 1, with room for
/// rounding.
pub(super) const MODULUS_LIMIT: f64 = 1.0 + 1e-6;

/// Whether every |a| of a row is within [`MODULUS_LIMIT`] (false where one
/// is NaN, whose comparisons fail). One comparison and an `and` a value,
/// with no branch, so that the loop packs several values to an instruction
/// (the NaN-aware running maximum it replaced was a compare and a branch
/// per value, 8 % of a 512² patch).
pub(super) fn bounded_moduli(amp: &[f64]) -> bool {
    amp.iter().fold(true, |ok, &a| ok & (a.abs() <= MODULUS_LIMIT))
}

/// `row[j] = amp[j] + 0i`, rounded once to `T`; returns
/// [`bounded_moduli`] of `amp`. Writes `min(len)` samples.
pub(super) fn store_amplitude<T: Real>(amp: &[f64], row: &mut [MaybeUninit<Complex<T>>]) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { store_amplitude_avx512(amp, row) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { store_amplitude_avx2(amp, row) };
        }
    }
    store_amplitude_body(amp, row)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn store_amplitude_avx512<T: Real>(amp: &[f64], row: &mut [MaybeUninit<Complex<T>>]) -> bool {
    store_amplitude_body(amp, row)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn store_amplitude_avx2<T: Real>(amp: &[f64], row: &mut [MaybeUninit<Complex<T>>]) -> bool {
    store_amplitude_body(amp, row)
}

#[inline(always)]
fn store_amplitude_body<T: Real>(amp: &[f64], row: &mut [MaybeUninit<Complex<T>>]) -> bool {
    let mut bounded = true;
    for (t, &a) in row.iter_mut().zip(amp) {
        t.write(Complex::new(T::of_f64(a), T::zero()));
        bounded &= a.abs() <= MODULUS_LIMIT;
    }
    bounded
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every copy the CPU has stores the baseline's bits and finds the same
    /// bound, NaN and values past the limit included.
    type Store = dyn Fn(&[f64], &mut [MaybeUninit<Complex<f32>>]) -> bool;

    #[test]
    fn every_copy_stores_the_same_bits() {
        let mut amp: Vec<f64> = (0..1029).map(|i| (i as f64 * 0.37).sin().abs() * (1.0 - 1e-9)).collect();
        amp[7] = 1.0 + 1e-7; // within the limit
        amp[700] = 0.1 + 1e-12;
        let cases = [
            amp.clone(),
            {
                let mut a = amp.clone();
                a[1000] = 1.0 + 2e-6;
                a
            },
            {
                let mut a = amp.clone();
                a[3] = f64::NAN;
                a
            },
        ];
        for (case, a) in cases.iter().enumerate() {
            let store = |f: &Store| {
                let mut row = vec![MaybeUninit::uninit(); a.len()];
                let bounded = f(a, &mut row);
                // SAFETY: every element was written (a and row are as long).
                let bits: Vec<(u32, u32)> =
                    row.iter().map(|t| unsafe { t.assume_init() }).map(|z| (z.re.to_bits(), z.im.to_bits())).collect();
                (bounded, bits)
            };
            let want = store(&|a, r| store_amplitude_body(a, r));
            assert_eq!(want.0, case == 0, "case {case}: the bound");
            assert_eq!(store(&|a, r| store_amplitude(a, r)), want, "case {case}: the chosen copy");
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2 (checked just above).
                    assert_eq!(store(&|a, r| unsafe { store_amplitude_avx2(a, r) }), want, "case {case}: AVX2");
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512 F (checked just above).
                    assert_eq!(store(&|a, r| unsafe { store_amplitude_avx512(a, r) }), want, "case {case}: AVX-512");
                }
            }
        }
    }
}
