//! The scalar types the transforms run in: `f32` and `f64`, one generic
//! implementation for both.

use rustfft::FftNum;
use rustfft::num_traits::Float;

/// A floating-point type a field can be sampled in (`f32` or `f64`).
///
/// Phases, normalisations and sums are always computed in `f64` and cast
/// once (docs/PHYSICS.md §4); `Real` is only the storage and FFT precision.
pub trait Real: FftNum + Float + Default + Send + Sync + 'static {
    /// Name used in reports: `"f32"` or `"f64"`.
    const NAME: &'static str;
    /// Rounds an `f64` to this type.
    fn of_f64(x: f64) -> Self;
    /// Widens to `f64` (exact).
    fn as_f64(self) -> f64;
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    #[inline]
    fn of_f64(x: f64) -> Self {
        x as f32
    }
    #[inline]
    fn as_f64(self) -> f64 {
        self as f64
    }
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    #[inline]
    fn of_f64(x: f64) -> Self {
        x
    }
    #[inline]
    fn as_f64(self) -> f64 {
        self
    }
}
