//! The GPU side: the 2-D FFT compute shader with its PSF runner ([`fft`]),
//! used by the PSF jobs and the GPU-vs-CPU parity tests, and the
//! convolution glare ([`convolution`]) that the plugin's `Core3d` system
//! records into the frame ([`crate::convolution`]).

pub mod convolution;
pub mod fft;
