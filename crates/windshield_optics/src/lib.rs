//! # windshield_optics
//!
//! Diffraction of light by wiper residue on a windshield, with no Bevy:
//! the optics core of `bevy_windshield_diffraction`, and of the
//! `windshield-optics` command line that bakes PSFs for any engine.
//!
//! ```
//! use windshield_optics::{Field, Grid, Method, Propagation, Propagator};
//! // A 64² mask of 10 µm pitch: a clear square of 16² samples.
//! let grid = Grid::try_new(64, 10e-6).unwrap();
//! let mut alpha = vec![0.0f32; 64 * 64];
//! for y in 24..40 { for x in 24..40 { alpha[y * 64 + x] = 1.0; } }
//! let mask = Field::try_from_amplitude(grid, &alpha).unwrap();
//! let prop = Propagation::try_new(587.5618e-9, 1.0).unwrap();
//! let psf = Propagator::new(64).unwrap().psf(&mask, prop, Method::Fresnel).unwrap();
//! // Energy is conserved (Parseval): Σ I·Δx2² = Σ |t|²·Δx1².
//! assert!((psf.energy() / mask.energy() - 1.0).abs() < 1e-5);
//! // Index ⌊N/2⌋ is the optical axis: the peak of a centred square.
//! assert_eq!(psf.intensity[32 * 64 + 32], psf.intensity.iter().cloned().fold(0.0, f32::max));
//! ```
//!
//! The glare an eye focused on a lamp sees through the built-in streaked
//! glass, out to 6.4° ([`multiscale`]):
//!
//! ```
//! use windshield_optics::multiscale::{MultiScale, multiscale_psf};
//! use windshield_optics::wiper::WiperSystem;
//!
//! let glass = WiperSystem::night_after_rain(24301);
//! let glare = multiscale_psf(&glass, glass.default_patch_center_m(), &MultiScale::DEFAULT).unwrap();
//! // n² samples in sr⁻¹ of the incident light, the core left out; with the
//! // core's fraction they hold the light the pupil passes.
//! let sum: f64 = glare.psf_sr.iter().sum::<f64>() * glare.angular_pitch_rad.powi(2);
//! assert!((sum - glare.glare_fraction()).abs() < 1e-9);
//! assert!(glare.glare_fraction() > 0.0 && glare.core_fraction < glare.transmitted_fraction);
//! ```
//!
//! ## Conventions
//! - Units: metres and radians throughout the API (nm only in user text).
//! - Grids: N×N, sample `i` at `(i − ⌊N/2⌋)·Δx`, row-major `[y][x]`
//!   ([`grid`]).
//! - FFT: forward `e^{−2πi kn/N}`, unnormalised ([`fft2`]); the
//!   propagators scale so that energy is conserved ([`propagate`]).
//! - Phases, sums and normalisations in f64; storage and FFTs in f32 or
//!   f64 ([`Real`]).
//!
//! ## Dependencies and why
//! rustfft (the FFT), rayon (row/column parallelism with exact thread
//! counts), glam (glass geometry, the version Bevy uses), half (f16 storage);
//! behind the default features, image (feature `io`, file readers),
//! sha2 and serde_json (feature `batch`, sharded runs with checksums) and
//! clap/serde (feature `cli`, the command line, which takes both others).
//! The random generator is SplitMix64 in [`rng`], so that golden hashes
//! depend on this crate alone.

pub mod amplitude_mask;
mod angular_spectrum;
#[cfg(feature = "batch")]
pub mod batch;
pub mod chirp;
pub mod column_fft;
pub mod cpu_clock;
pub mod error;
pub mod fft2;
pub mod glass;
pub mod grid;
pub mod huygens;
#[cfg(feature = "io")]
pub mod io;
pub mod masks;
pub mod memory;
pub mod multiscale;
pub mod npy;
pub mod propagate;
pub mod real;
pub mod rng;
pub mod sampling;
pub mod spectral;
pub mod storage;
pub mod straylight;
pub mod threads;
pub mod wiper;

pub use amplitude_mask::AmplitudeMask;
pub use error::OpticsError;
pub use glam;
pub use grid::{Field, Grid};
pub use propagate::{Method, Propagation, Propagator, Psf, fresnel_limit_m};
pub use real::Real;
pub use rustfft::num_complex::Complex;

/// The helium d-line, the paper's default wavelength, metres.
pub const HELIUM_D_M: f64 = 587.5618e-9;
