//! Sampled planes and the complex fields on them.
//!
//! Convention (docs/PHYSICS.md §2, the fftshift convention of numpy and
//! LightPipes): an N-sample axis with pitch Δx has sample `i` at
//! `x = (i − ⌊N/2⌋)·Δx`, so index `⌊N/2⌋` is the optical axis for even and
//! odd N alike. Arrays are row-major `[y][x]`: element `y * n + x`.

use crate::error::{OpticsError, positive};
use crate::real::Real;
use rustfft::num_complex::Complex;

/// Smallest number of samples per axis.
pub const MIN_N: usize = 2;
/// Largest number of samples per axis this crate accepts (a 16384² complex
/// f64 field is 4 GiB; beyond that a single patch is not a sensible PSF).
pub const MAX_N: usize = 16384;

/// An N×N square grid of sample pitch `pitch_m` metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    n: usize,
    pitch_m: f64,
}

impl Grid {
    /// A validated grid: `MIN_N ≤ n ≤ MAX_N`, `pitch_m` finite and > 0.
    pub fn try_new(n: usize, pitch_m: f64) -> Result<Self, OpticsError> {
        if !(MIN_N..=MAX_N).contains(&n) {
            return Err(OpticsError::BadSize { name: "n", value: n, valid: "between 2 and 16384" });
        }
        positive("pitch_m", pitch_m)?;
        Ok(Self { n, pitch_m })
    }

    /// Samples per axis.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Sample pitch in metres.
    pub fn pitch_m(&self) -> f64 {
        self.pitch_m
    }

    /// Number of samples, N².
    pub fn len(&self) -> usize {
        self.n * self.n
    }

    /// Always false: a grid has at least 2×2 samples.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of the optical axis along each axis, ⌊N/2⌋.
    pub fn center(&self) -> usize {
        self.n / 2
    }

    /// Side length N·Δx in metres.
    pub fn extent_m(&self) -> f64 {
        self.n as f64 * self.pitch_m
    }

    /// Position in metres of sample `i` along an axis: `(i − ⌊N/2⌋)·Δx`.
    pub fn coord_m(&self, i: usize) -> f64 {
        (i as f64 - self.center() as f64) * self.pitch_m
    }
}

/// A complex field (or complex transmittance) sampled on a [`Grid`].
#[derive(Debug, Clone, PartialEq)]
pub struct Field<T: Real> {
    grid: Grid,
    data: Vec<Complex<T>>,
}

impl<T: Real> Field<T> {
    /// A field of zeros.
    pub fn zeros(grid: Grid) -> Self {
        Self { grid, data: vec![Complex::new(T::zero(), T::zero()); grid.len()] }
    }

    /// A field from complex samples; every sample must be finite.
    pub fn try_new(grid: Grid, data: Vec<Complex<T>>) -> Result<Self, OpticsError> {
        check_len("field", grid, data.len())?;
        // One branch-free pass; the position only on failure.
        if !all_finite(&data)
            && let Some(i) = data.iter().position(|z| !(z.re.is_finite() && z.im.is_finite()))
        {
            return Err(bad_sample("field", grid, i, data[i].norm().as_f64(), "finite"));
        }
        Ok(Self { grid, data })
    }

    /// A complex transmittance: finite samples with modulus ≤ 1 (a passive
    /// film cannot add light). A tolerance of 1e-6 absorbs rounding from
    /// 16-bit files and phase factors.
    pub fn try_transmittance(grid: Grid, data: Vec<Complex<T>>) -> Result<Self, OpticsError> {
        let field = Self::try_new(grid, data)?;
        // |z|² against the squared bound (no hypot per sample), in one
        // branch-free pass; the position only on failure.
        let too_bright = |z: &Complex<T>| z.norm_sqr().as_f64() > (1.0 + 1e-6f64).powi(2);
        if max_norm_sqr(&field.data).as_f64() > (1.0 + 1e-6f64).powi(2)
            && let Some(i) = field.data.iter().position(too_bright)
        {
            let value = field.data[i].norm().as_f64();
            return Err(bad_sample("mask", grid, i, value, "finite with modulus in [0, 1]"));
        }
        Ok(field)
    }

    /// A transmittance whose samples the caller has already found finite
    /// with modulus ≤ 1 + 1e-6 (what [`Field::try_transmittance`] checks),
    /// while it wrote them: no second pass over the data.
    pub(crate) fn from_checked_transmittance(grid: Grid, data: Vec<Complex<T>>) -> Self {
        debug_assert_eq!(data.len(), grid.len());
        Self { grid, data }
    }

    /// Moves the samples out, leaving none: only for a caller that puts a
    /// whole field back before anyone reads this one.
    pub(crate) fn take_data(&mut self) -> Vec<Complex<T>> {
        std::mem::take(&mut self.data)
    }

    /// An amplitude transmittance (the paper's alpha): real samples in [0, 1].
    pub fn try_from_amplitude(grid: Grid, amplitude: &[T]) -> Result<Self, OpticsError> {
        check_len("mask", grid, amplitude.len())?;
        if let Some(i) = amplitude.iter().position(|a| !(a.is_finite() && *a >= T::zero() && *a <= T::one())) {
            return Err(bad_sample("mask", grid, i, amplitude[i].as_f64(), "finite and in [0, 1]"));
        }
        let data = amplitude.iter().map(|&a| Complex::new(a, T::zero())).collect();
        Ok(Self { grid, data })
    }

    /// The grid the field is sampled on.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The samples, row-major `[y][x]`.
    pub fn data(&self) -> &[Complex<T>] {
        &self.data
    }

    /// Mutable samples. The caller keeps them finite: the transforms check
    /// again (one NaN would poison every output sample).
    pub fn data_mut(&mut self) -> &mut [Complex<T>] {
        &mut self.data
    }

    /// Energy `Σ|u|²·Δx²` in W for a field in √(W/m²), summed in f64.
    pub fn energy(&self) -> f64 {
        let dx2 = self.grid.pitch_m * self.grid.pitch_m;
        self.data.iter().map(|z| z.norm_sqr().as_f64()).sum::<f64>() * dx2
    }

    /// The same field in another precision (rounding once).
    pub fn cast<U: Real>(&self) -> Field<U> {
        let data = self.data.iter().map(|z| Complex::new(U::of_f64(z.re.as_f64()), U::of_f64(z.im.as_f64()))).collect();
        Field { grid: self.grid, data }
    }

    /// Half-width in samples of the support: the largest `|i − ⌊N/2⌋|` over
    /// rows and columns that hold a non-zero sample (0 for an opaque field).
    pub fn support_half_width(&self) -> usize {
        support_half_width_of(&self.data, self.grid, Complex::new(T::zero(), T::zero()))
    }

    /// Checks every sample is finite (what each transform does first).
    /// `x − x` is 0 for finite `x` and NaN for NaN or ±Inf; eight
    /// independent lanes let the sum vectorise, and rows run in parallel.
    #[allow(clippy::eq_op)] // `x − x` is the point: it is NaN exactly for non-finite x
    pub fn check_finite(&self) -> Result<(), OpticsError> {
        use rayon::prelude::*;
        let n = self.grid.n;
        let bad_row = self.data.par_chunks_exact(n).position_first(|row| !all_finite(row));
        match bad_row {
            None => Ok(()),
            Some(y) => {
                let row = &self.data[y * n..(y + 1) * n];
                let x = row.iter().position(|z| !(z.re.is_finite() && z.im.is_finite())).unwrap_or(0);
                Err(bad_sample("mask", self.grid, y * n + x, row[x].norm().as_f64(), "finite"))
            }
        }
    }
}

/// Whether every sample is finite, in one branch-free pass: `x − x` is 0
/// for a finite `x` and NaN for ±∞ or NaN, summed in eight independent lanes
/// so that the loop vectorises.
// `x − x` is the test itself, not a slip: clippy's `eq_op` cannot tell.
#[allow(clippy::eq_op)]
pub(crate) fn all_finite<T: Real>(data: &[Complex<T>]) -> bool {
    let mut lanes = [T::zero(); 8];
    let mut chunks = data.chunks_exact(4);
    for ch in &mut chunks {
        for (k, z) in ch.iter().enumerate() {
            lanes[2 * k] = lanes[2 * k] + (z.re - z.re);
            lanes[2 * k + 1] = lanes[2 * k + 1] + (z.im - z.im);
        }
    }
    let rest = chunks.remainder().iter().fold(T::zero(), |a, z| a + (z.re - z.re) + (z.im - z.im));
    lanes.iter().fold(rest, |a, &l| a + l) == T::zero()
}

/// The largest |z|² of finite samples, in eight independent lanes.
fn max_norm_sqr<T: Real>(data: &[Complex<T>]) -> T {
    let mut lanes = [T::zero(); 8];
    let mut chunks = data.chunks_exact(8);
    for ch in &mut chunks {
        for (l, z) in lanes.iter_mut().zip(ch) {
            let m = z.norm_sqr();
            *l = if m > *l { m } else { *l };
        }
    }
    let rest = chunks.remainder().iter().map(|z| z.norm_sqr());
    lanes.into_iter().chain(rest).fold(T::zero(), |a, m| if m > a { m } else { a })
}

/// [`Field::support_half_width`] of row-major samples on `grid`, `zero`
/// the empty sample (a complex or a real zero).
pub(crate) fn support_half_width_of<S: PartialEq>(data: &[S], grid: Grid, zero: S) -> usize {
    let c = grid.center();
    let mut half = 0usize;
    for (y, row) in data.chunks_exact(grid.n).enumerate() {
        // Scanning in from both ends stops at the first non-zero sample:
        // a mask that fills its grid costs two reads per row.
        let Some(first) = row.iter().position(|z| *z != zero) else { continue };
        let last = row.iter().rposition(|z| *z != zero).unwrap_or(first);
        half = half.max(first.abs_diff(c)).max(last.abs_diff(c)).max(y.abs_diff(c));
    }
    half
}

fn check_len(name: &'static str, grid: Grid, got: usize) -> Result<(), OpticsError> {
    if got == grid.len() { Ok(()) } else { Err(OpticsError::SizeMismatch { name, expected: grid.len(), got }) }
}

fn bad_sample(name: &'static str, grid: Grid, i: usize, value: f64, valid: &'static str) -> OpticsError {
    OpticsError::BadSample { name, row: i / grid.n, col: i % grid.n, value, valid }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_rejects_bad_sizes_and_pitches() {
        assert!(matches!(Grid::try_new(1, 1e-5), Err(OpticsError::BadSize { name: "n", .. })));
        for p in [0.0, -1e-6, f64::NAN, f64::INFINITY] {
            let e = Grid::try_new(8, p).unwrap_err();
            assert!(e.to_string().contains("pitch_m"), "{e}");
        }
    }

    #[test]
    fn axis_is_at_floor_half_for_even_and_odd_n() {
        let even = Grid::try_new(4, 1.0).unwrap();
        assert_eq!((even.coord_m(0), even.coord_m(2), even.coord_m(3)), (-2.0, 0.0, 1.0));
        let odd = Grid::try_new(5, 1.0).unwrap();
        assert_eq!((odd.coord_m(0), odd.coord_m(2), odd.coord_m(4)), (-2.0, 0.0, 2.0));
    }

    #[test]
    fn transmittance_checks_name_the_sample() {
        let g = Grid::try_new(2, 1e-5).unwrap();
        let e = Field::<f32>::try_from_amplitude(g, &[0.0, 0.5, 1.5, 1.0]).unwrap_err();
        assert!(e.to_string().contains("row 1, column 0"), "{e}");
        let e = Field::<f64>::try_from_amplitude(g, &[0.0, f64::NAN, 1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("row 0, column 1"), "{e}");
    }

    #[test]
    fn support_of_a_centred_square() {
        let g = Grid::try_new(8, 1.0).unwrap();
        let mut a = vec![0.0f64; 64];
        for y in 3..6 {
            for x in 3..6 {
                a[y * 8 + x] = 1.0;
            }
        }
        // Rows/columns 3..=5 around the axis at 4: half-width 1.
        assert_eq!(Field::try_from_amplitude(g, &a).unwrap().support_half_width(), 1);
        assert_eq!(Field::<f64>::zeros(g).support_half_width(), 0);
    }
}
