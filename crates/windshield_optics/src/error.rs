//! The one error type of the crate: every variant names the offending
//! parameter and the range it had to lie in, so a caller (the command line,
//! the Bevy plugin) can show it to a user as it is.

use std::fmt;

/// What went wrong, with the parameter's name and its valid range.
#[derive(Debug, Clone, PartialEq)]
pub enum OpticsError {
    /// A scalar parameter lies outside its valid range (or is NaN/Inf).
    OutOfRange {
        /// Parameter name as the user spells it, e.g. `"wavelength_m"`.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The valid range in words, e.g. `"finite and > 0"`.
        valid: &'static str,
    },
    /// An integer size lies outside its valid range.
    BadSize {
        /// Parameter name, e.g. `"n"`.
        name: &'static str,
        /// The offending value.
        value: usize,
        /// The valid range in words.
        valid: &'static str,
    },
    /// A sample of a field is non-finite or outside the physical range.
    BadSample {
        /// What is being checked, e.g. `"mask"`.
        name: &'static str,
        /// Row (y) of the first bad sample.
        row: usize,
        /// Column (x) of the first bad sample.
        col: usize,
        /// The offending value (its modulus for complex samples).
        value: f64,
        /// The valid range in words.
        valid: &'static str,
    },
    /// Two buffers that must agree in size do not.
    SizeMismatch {
        /// What is being checked.
        name: &'static str,
        /// The expected number of elements.
        expected: usize,
        /// The number of elements given.
        got: usize,
    },
    /// The single-FFT Fresnel transform would alias its chirp: the distance
    /// is below `D·Δx/λ` (docs/PHYSICS.md §2). Use the angular-spectrum method
    /// (`Method::AngularSpectrum`, or `Method::Auto`) there.
    BelowSamplingLimit {
        /// The requested distance in metres.
        distance_m: f64,
        /// The smallest distance at which the single FFT is valid, metres.
        limit_m: f64,
    },
    /// A problem with an input or output file (command line).
    File {
        /// The path.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl fmt::Display for OpticsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::OutOfRange { name, value, valid } => {
                write!(f, "{name} = {value:e} is invalid: must be {valid}")
            }
            Self::BadSize { name, value, valid } => {
                write!(f, "{name} = {value} is invalid: must be {valid}")
            }
            Self::BadSample { name, row, col, value, valid } => {
                write!(f, "{name} sample at row {row}, column {col} is {value:e}: every sample must be {valid}")
            }
            Self::SizeMismatch { name, expected, got } => {
                write!(f, "{name} has {got} elements, expected {expected}")
            }
            Self::BelowSamplingLimit { distance_m, limit_m } => write!(
                f,
                "distance_m = {distance_m:e} is below the single-FFT Fresnel sampling limit \
                 D*pitch/wavelength = {limit_m:e} m (the chirp would alias): use a distance >= \
                 {limit_m:e} m, or the angular-spectrum method (--method angular-spectrum or auto)"
            ),
            Self::File { path, reason } => write!(f, "{path}: {reason}"),
        }
    }
}

impl std::error::Error for OpticsError {}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, OpticsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(OpticsError::OutOfRange { name, value, valid: "finite and > 0" })
    }
}

/// Checks that `value` is finite and lies in `[lo, hi]`.
pub(crate) fn in_range(
    name: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    valid: &'static str,
) -> Result<f64, OpticsError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(OpticsError::OutOfRange { name, value, valid })
    }
}
