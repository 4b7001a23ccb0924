//! The GPU side. So far: the 2-D FFT compute shader and a standalone
//! runner used by the GPU-vs-CPU parity tests; the render systems that add
//! glare to the HDR frame come next (issue 6).

pub mod fft;
