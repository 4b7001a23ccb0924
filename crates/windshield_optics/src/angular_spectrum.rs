//! The band-limited angular spectrum, the propagator below the Fresnel
//! sampling limit ([`crate::Propagator`] dispatches to it).

use crate::fft2::Fft2;
use crate::grid::Field;
use crate::real::Real;
use rayon::prelude::*;
use rustfft::num_complex::Complex;

/// The band-limited angular-spectrum method on a 2N-padded grid
/// (Matsushima & Shimobaba 2009): `u2 = IFFT{FFT{u1}·H}`,
/// `H = exp(j2πd(√(1/λ² − f²) − 1/λ))` for propagating waves inside the
/// band limit `|f_x|,|f_y| ≤ 1/(λ√((2Δf·d)² + 1))`, `Δf = 1/(2NΔx)`, else 0.
/// The constant phase `e^{jkd}` is dropped (intensity only).
pub(crate) struct AngularSpectrum<T: Real> {
    n: usize,
    fft: Fft2<T>,
    buf: Vec<Complex<T>>,
    transfer: Vec<Complex<T>>,
    transfer_key: Option<(f64, f64, f64)>,
}

impl<T: Real> AngularSpectrum<T> {
    pub(crate) fn new(n: usize) -> Self {
        Self { n, fft: Fft2::new(2 * n), buf: Vec::new(), transfer: Vec::new(), transfer_key: None }
    }

    /// `|u2|²` of `mask` after `distance_m` at `wavelength_m` into `out`
    /// (N² samples, the mask's grid).
    pub(crate) fn intensity(&mut self, mask: &Field<T>, wavelength_m: f64, distance_m: f64, out: &mut [T]) {
        let (n, m) = (self.n, 2 * self.n);
        let dx = mask.grid().pitch_m();
        self.update_transfer(dx, wavelength_m, distance_m);
        let zero = Complex::new(T::zero(), T::zero());
        self.buf.clear();
        crate::memory::resize_scratch(&mut self.buf, m * m, zero);
        // Centred sample i sits at padded index i − ⌊N/2⌋ + N, centre N = ⌊M/2⌋.
        let off = n - n / 2;
        for (y, row) in mask.data().chunks_exact(n).enumerate() {
            self.buf[(y + off) * m + off..(y + off) * m + off + n].copy_from_slice(row);
        }
        self.fft.forward(&mut self.buf);
        self.buf.par_iter_mut().zip(self.transfer.par_iter()).for_each(|(v, h)| *v = *v * *h);
        self.fft.inverse(&mut self.buf);
        let scale = T::of_f64(1.0 / (m as f64 * m as f64).powi(2));
        for (y, dst) in out.chunks_exact_mut(n).enumerate() {
            let src = &self.buf[(y + off) * m + off..][..n];
            for (o, v) in dst.iter_mut().zip(src) {
                *o = v.norm_sqr() * scale;
            }
        }
    }

    fn update_transfer(&mut self, dx: f64, wavelength_m: f64, distance_m: f64) {
        let key = (dx, wavelength_m, distance_m);
        if self.transfer_key == Some(key) {
            return;
        }
        let m = 2 * self.n;
        let (lambda, d) = (wavelength_m, distance_m);
        let df = 1.0 / (m as f64 * dx);
        let f_limit = 1.0 / (lambda * ((2.0 * df * d).powi(2) + 1.0).sqrt());
        let inv_l2 = 1.0 / (lambda * lambda);
        let freq = |k: usize| if k < m.div_ceil(2) { k as f64 * df } else { (k as f64 - m as f64) * df };
        self.transfer.clear();
        self.transfer.extend((0..m * m).map(|i| {
            let (fy, fx) = (freq(i / m), freq(i % m));
            let f2 = fx * fx + fy * fy;
            if fx.abs() > f_limit || fy.abs() > f_limit || f2 >= inv_l2 {
                return Complex::new(T::zero(), T::zero());
            }
            // √(1/λ² − f²) − 1/λ = −f²/(√(1/λ² − f²) + 1/λ): no cancellation.
            let dkz = -f2 / ((inv_l2 - f2).sqrt() + 1.0 / lambda);
            let turns = (d * dkz).rem_euclid(1.0);
            let (s, c) = (2.0 * std::f64::consts::PI * turns).sin_cos();
            Complex::new(T::of_f64(c), T::of_f64(s))
        }));
        self.transfer_key = Some(key);
    }
}
