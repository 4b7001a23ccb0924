//! A real amplitude transmittance on a [`Grid`]: what a residue film with
//! no phase is, stored as one real number a sample.
//!
//! A [`Field`] stores every sample complex, so a mask with no phase is read
//! as twice the bytes it holds. The Fresnel and far-field PSFs of an
//! [`AmplitudeMask`] ([`crate::Propagator::amplitude_psf_into`]) read half
//! of that: at 1024² in f32, 4 MiB instead of 8, on the pass that loads the
//! mask from memory. The PSF is the one of the same mask as a [`Field`]
//! (tested bit for bit).

use crate::error::OpticsError;
use crate::grid::{Field, Grid};
use crate::real::Real;
use rustfft::num_complex::Complex;

/// A real amplitude transmittance (the paper's alpha) sampled on a [`Grid`],
/// row-major `[y][x]`: every sample finite and in [0, 1]. Immutable once
/// checked, so the transforms need not check it again.
#[derive(Debug, Clone, PartialEq)]
pub struct AmplitudeMask<T: Real> {
    grid: Grid,
    data: Vec<T>,
}

impl<T: Real> AmplitudeMask<T> {
    /// The mask of `data`; every sample must be finite and in [0, 1] (the
    /// error names the first that is not).
    pub fn try_new(grid: Grid, data: Vec<T>) -> Result<Self, OpticsError> {
        if data.len() != grid.len() {
            return Err(OpticsError::SizeMismatch { name: "mask", expected: grid.len(), got: data.len() });
        }
        if let Some(i) = data.iter().position(|a| !(a.is_finite() && *a >= T::zero() && *a <= T::one())) {
            return Err(OpticsError::BadSample {
                name: "mask",
                row: i / grid.n(),
                col: i % grid.n(),
                value: data[i].as_f64(),
                valid: "finite and in [0, 1]",
            });
        }
        Ok(Self { grid, data })
    }

    /// The field's amplitude where it has no phase: every imaginary part
    /// exactly zero and every real part in [0, 1]; `None` otherwise (a phase
    /// film, or a real part of −1, a phase of π, which is not an amplitude).
    pub fn from_real_field(field: &Field<T>) -> Option<Self> {
        let amplitude = |z: &Complex<T>| (z.im == T::zero() && z.re >= T::zero() && z.re <= T::one()).then_some(z.re);
        let data = field.data().iter().map(amplitude).collect::<Option<Vec<T>>>()?;
        Some(Self { grid: field.grid(), data })
    }

    /// The grid the mask is sampled on.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The samples, row-major `[y][x]`.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The same mask as a complex [`Field`] (a copy at twice the bytes), for
    /// the methods that transform a complex field in place.
    pub fn to_field(&self) -> Field<T> {
        let data = self.data.iter().map(|&a| Complex::new(a, T::zero())).collect();
        // Amplitudes in [0, 1] are a transmittance already checked.
        Field::from_checked_transmittance(self.grid, data)
    }

    /// Half-width in samples of the support, as [`Field::support_half_width`].
    pub fn support_half_width(&self) -> usize {
        crate::grid::support_half_width_of(&self.data, self.grid, T::zero())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_samples_are_named_with_their_place() {
        let grid = Grid::try_new(4, 1e-5).unwrap();
        let mut data = vec![0.5f32; 16];
        data[6] = 1.5;
        match AmplitudeMask::try_new(grid, data.clone()) {
            Err(OpticsError::BadSample { name: "mask", row: 1, col: 2, .. }) => {}
            other => panic!("{other:?}"),
        }
        data[6] = f32::NAN;
        assert!(AmplitudeMask::try_new(grid, data).is_err());
        assert!(matches!(
            AmplitudeMask::try_new(grid, vec![0.5f32; 15]),
            Err(OpticsError::SizeMismatch { name: "mask", expected: 16, got: 15 })
        ));
    }

    /// A field is an amplitude only without phase: a zero imaginary part and
    /// a real part in [0, 1].
    #[test]
    fn a_field_is_an_amplitude_only_without_phase() {
        let grid = Grid::try_new(2, 1e-5).unwrap();
        let field = |z: [Complex<f64>; 4]| Field::try_new(grid, z.to_vec()).unwrap();
        let one = Complex::new(1.0, 0.0);
        let real = field([one, Complex::new(0.25, 0.0), Complex::new(0.0, 0.0), one]);
        let mask = AmplitudeMask::from_real_field(&real).expect("no phase");
        assert_eq!(mask.data(), &[1.0, 0.25, 0.0, 1.0]);
        assert_eq!(mask.to_field(), real);
        assert!(AmplitudeMask::from_real_field(&field([one, Complex::new(0.0, 1e-9), one, one])).is_none());
        assert!(AmplitudeMask::from_real_field(&field([one, Complex::new(-1.0, 0.0), one, one])).is_none());
    }

    #[test]
    fn support_matches_the_fields() {
        let n = 9;
        let grid = Grid::try_new(n, 1e-5).unwrap();
        let mut data = vec![0.0f64; n * n];
        data[2 * n + 3] = 0.5;
        data[5 * n + 7] = 1.0;
        let mask = AmplitudeMask::try_new(grid, data).unwrap();
        assert_eq!(mask.support_half_width(), mask.to_field().support_half_width());
        assert_eq!(mask.support_half_width(), 3);
        assert_eq!(AmplitudeMask::try_new(grid, vec![0.0f64; n * n]).unwrap().support_half_width(), 0);
    }
}
