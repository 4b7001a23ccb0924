//! The PSF of an [`AmplitudeMask`] is the PSF of the same mask as a complex
//! [`Field`]: every method, both precisions, odd and even N, masks that fill
//! the grid and padded ones whose empty rows the row pass skips. The real
//! row pass differs from the complex one only in the sign of zeros, which
//! |·|² removes, so the intensities are compared bit for bit.

use windshield_optics::{AmplitudeMask, Field, Grid, Method, OpticsError, Propagation, Propagator, Psf, Real, masks};

/// The built-in residue patch, or a disc of it inside a zero border of
/// `pad` samples a side.
fn amplitude(n: usize, pad: usize) -> (Vec<f64>, f64) {
    let (mut amp, pitch) = masks::default_patch(n);
    let c = n as f64 / 2.0;
    let r = (n - 2 * pad) as f64 / 2.0;
    for y in 0..n {
        for x in 0..n {
            if pad > 0 && ((x as f64 - c).powi(2) + (y as f64 - c).powi(2)).sqrt() > r {
                amp[y * n + x] = 0.0;
            }
        }
    }
    (amp, pitch)
}

fn both_paths<T: Real>(n: usize, pad: usize, prop: Propagation, method: Method) -> (Psf<T>, Psf<T>) {
    let (amp, pitch) = amplitude(n, pad);
    let grid = Grid::try_new(n, pitch).unwrap();
    let amp_t: Vec<T> = amp.iter().map(|&a| T::of_f64(a)).collect();
    let field = Field::try_from_amplitude(grid, &amp_t).unwrap();
    let mask = AmplitudeMask::try_new(grid, amp_t).unwrap();
    let mut p = Propagator::<T>::new(n).unwrap();
    let (mut a, mut b) = (Psf::empty(n), Psf::empty(n));
    let ma = p.psf_into(&field, prop, method, &mut a).unwrap();
    let mb = p.amplitude_psf_into(&mask, prop, method, &mut b).unwrap();
    assert_eq!(ma, mb, "n = {n}, {method:?}: the same method resolved");
    (a, b)
}

fn assert_same_bits<T: Real>(a: &Psf<T>, b: &Psf<T>, what: &str) {
    assert_eq!(a.grid, b.grid, "{what}");
    assert_eq!(a.intensity.len(), b.intensity.len(), "{what}");
    // Widening to f64 is exact and one to one, so equal f64 bits are equal
    // bits of T.
    let differ = a.intensity.iter().zip(&b.intensity).filter(|(x, y)| x.as_f64().to_bits() != y.as_f64().to_bits());
    assert_eq!(differ.count(), 0, "{what}: samples differ");
    assert!(a.intensity.iter().any(|v| v.as_f64() > 0.0), "{what}: a PSF with light in it");
}

#[test]
fn every_method_gives_the_fields_bits() {
    for n in [24usize, 33, 64, 128] {
        // Past the Fresnel sampling limit of the built-in patch at this N.
        let (amp, pitch) = amplitude(n, 0);
        let field = Field::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
        let far = Propagation::try_new(550e-9, 1.5 * windshield_optics::fresnel_limit_m(&field, 550e-9)).unwrap();
        for pad in [0, n / 4] {
            for method in [Method::Fresnel, Method::Fraunhofer, Method::Auto, Method::AngularSpectrum] {
                let what = format!("n = {n}, pad {pad}, {method:?}");
                let (a, b) = both_paths::<f32>(n, pad, far, method);
                assert_same_bits(&a, &b, &format!("f32 {what}"));
                let (a, b) = both_paths::<f64>(n, pad, far, method);
                assert_same_bits(&a, &b, &format!("f64 {what}"));
            }
        }
    }
    // Huygens, a direct sum, on a small grid.
    let far = Propagation::try_new(550e-9, 1.0).unwrap();
    let (a, b) = both_paths::<f64>(16, 2, far, Method::Huygens);
    assert_same_bits(&a, &b, "Huygens");
}

/// Below the Fresnel sampling limit `Auto` takes the angular spectrum and
/// Fresnel refuses, naming the limit, on both paths alike; `out` is left as
/// it was.
#[test]
fn below_the_sampling_limit_both_paths_agree() {
    let n = 64;
    let (amp, pitch) = amplitude(n, 0);
    let grid = Grid::try_new(n, pitch).unwrap();
    let mask = AmplitudeMask::try_new(grid, amp.clone()).unwrap();
    let field = mask.to_field();
    let limit = windshield_optics::fresnel_limit_m(&field, 550e-9);
    let near = Propagation::try_new(550e-9, 0.5 * limit).unwrap();
    let mut p = Propagator::<f64>::new(n).unwrap();
    let mut out = Psf::empty(n);
    match p.amplitude_psf_into(&mask, near, Method::Fresnel, &mut out) {
        Err(OpticsError::BelowSamplingLimit { limit_m, .. }) => assert!((limit_m - limit).abs() <= 1e-12 * limit),
        other => panic!("{other:?}"),
    }
    assert!(out.intensity.is_empty(), "nothing written on error");
    let (a, b) = both_paths::<f64>(n, 0, near, Method::Auto);
    assert_eq!(a.method, Method::AngularSpectrum);
    assert_same_bits(&a, &b, "Auto below the limit");
}

#[test]
fn a_mask_of_another_size_is_refused() {
    let grid = Grid::try_new(32, 1e-5).unwrap();
    let mask = AmplitudeMask::try_new(grid, vec![1.0f32; 32 * 32]).unwrap();
    let mut p = Propagator::<f32>::new(64).unwrap();
    let mut out = Psf::empty(64);
    let prop = Propagation::try_new(550e-9, 1.0).unwrap();
    assert!(matches!(
        p.amplitude_psf_into(&mask, prop, Method::Fresnel, &mut out),
        Err(OpticsError::SizeMismatch { name: "mask", .. })
    ));
}
