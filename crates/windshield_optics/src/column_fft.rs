//! The column FFTs of [`crate::fft2`]: sixteen neighbouring columns at a
//! time, each row of the block one 16-lane vector of real parts and one of
//! imaginary parts ([`Lanes`]), so that every butterfly is the same
//! operation on 16 lanes and the block is never transposed (what FFTW does
//! with its vector loops across columns).
//!
//! The transform is Stockham's autosort form, radix 4 with one radix-2 stage
//! first where log₂ N is odd: each stage reads one buffer and writes the
//! other in natural order, so no bit reversal is needed (C. Van Loan,
//! *Computational Frameworks for the Fast Fourier Transform*, SIAM 1992,
//! §1.7; the indexing as in E. Bainville, "OpenCL Fast Fourier Transform",
//! 2010). A stage of radix r that has sub-transforms of length p so far maps
//! input `i + m·N/r` (m < r), twiddled by `e^{−2πi·m·k/(r·p)}` with
//! `k = i mod p`, through an r-point DFT to output `(i − k)·r + k + m·p`.
//!
//! Sign convention as rustfft's forward transform, unnormalised:
//! `X_k = Σ_n x_n e^{−2πi kn/N}`. Twiddles are computed in f64 and rounded
//! once.

use crate::real::Real;
use rustfft::num_complex::Complex;

/// Columns per block, and lanes per [`Lanes`] vector.
pub const LANES: usize = 16;

/// One row of a column block: the values of 16 neighbouring columns, real
/// and imaginary parts apart. 64-byte aligned, so that a row of f32 is
/// two whole cache lines.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<T> {
    /// Real parts, column by column.
    pub re: [T; LANES],
    /// Imaginary parts, column by column.
    pub im: [T; LANES],
}

impl<T: Real> Lanes<T> {
    /// All lanes zero.
    pub fn zero() -> Self {
        Self { re: [T::zero(); LANES], im: [T::zero(); LANES] }
    }
}

/// One stage's radix, the sub-transform length it starts from, and its
/// twiddles `e^{−2πi·m·k/(r·p)}` at `[k·(r − 1) + m − 1]`.
struct Stage<T> {
    radix: usize,
    p: usize,
    twiddles: Vec<Complex<T>>,
}

/// A planned length-N transform of 16 columns at a time (N a power of two).
pub struct ColumnFft<T> {
    n: usize,
    stages: Vec<Stage<T>>,
}

impl<T: Real> ColumnFft<T> {
    /// The plan for length `n`, or None unless `n` is a power of two ≥ 2
    /// (other lengths keep rustfft's mixed radices).
    pub fn new(n: usize) -> Option<Self> {
        if n < 2 || !n.is_power_of_two() {
            return None;
        }
        let mut radices = Vec::new();
        if n.trailing_zeros() % 2 == 1 {
            radices.push(2);
        }
        while radices.iter().product::<usize>() < n {
            radices.push(4);
        }
        let mut p = 1;
        let stages = radices
            .into_iter()
            .map(|radix| {
                let mut twiddles = Vec::with_capacity(p * (radix - 1));
                for k in 0..p {
                    for m in 1..radix {
                        // The exponent reduced in integers keeps it exact.
                        let turns = ((m * k) % (radix * p)) as f64 / (radix * p) as f64;
                        let (s, c) = (-std::f64::consts::TAU * turns).sin_cos();
                        twiddles.push(Complex::new(T::of_f64(c), T::of_f64(s)));
                    }
                }
                let stage = Stage { radix, p, twiddles };
                p *= radix;
                stage
            })
            .collect();
        Some(Self { n, stages })
    }

    /// The transform length.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Transforms the `n` rows of `a` forward, with `b` (also `n` rows) as
    /// the other buffer; returns whichever holds the result, in natural
    /// order. Both buffers' contents are overwritten.
    pub fn forward<'a>(&self, a: &'a mut [Lanes<T>], b: &'a mut [Lanes<T>]) -> &'a [Lanes<T>] {
        assert!(
            a.len() == self.n && b.len() == self.n,
            "column block of {} and {} rows, plan {}",
            a.len(),
            b.len(),
            self.n
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { self.forward_avx512(a, b) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.forward_avx2(a, b) };
        }
        self.forward_body(a, b)
    }

    /// With AVX-512 a row of a block of f32 is one register of real parts
    /// and one of imaginary parts: every butterfly half the instructions of
    /// AVX2's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn forward_avx512<'a>(&self, a: &'a mut [Lanes<T>], b: &'a mut [Lanes<T>]) -> &'a [Lanes<T>] {
        self.forward_body(a, b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2<'a>(&self, a: &'a mut [Lanes<T>], b: &'a mut [Lanes<T>]) -> &'a [Lanes<T>] {
        self.forward_body(a, b)
    }

    #[inline(always)]
    fn forward_body<'a>(&self, a: &'a mut [Lanes<T>], b: &'a mut [Lanes<T>]) -> &'a [Lanes<T>] {
        let (mut x, mut y) = (a, b);
        for stage in &self.stages {
            match (stage.radix, stage.p) {
                (2, _) => radix2(x, y, stage.p, &stage.twiddles),
                (_, 1) => radix4::<T, false>(x, y, 1, &stage.twiddles),
                _ => radix4::<T, true>(x, y, stage.p, &stage.twiddles),
            }
            std::mem::swap(&mut x, &mut y);
        }
        x
    }
}

impl<T: Real> ColumnFft<T> {
    /// Loads columns `x0 .. x0 + width` (width ≤ [`LANES`]; the lanes beyond
    /// it are zero) of the row-major N×N `buf` into `a`, row by row, and
    /// transforms them: [`ColumnFft::forward`] of that block.
    pub fn transform_columns<'a>(
        &self,
        buf: &[Complex<T>],
        x0: usize,
        width: usize,
        a: &'a mut [Lanes<T>],
        b: &'a mut [Lanes<T>],
    ) -> &'a [Lanes<T>] {
        let n = self.n;
        assert!(width <= LANES && x0 + width <= n && buf.len() == n * n, "columns {x0}+{width} of {n}");
        for (y, row) in a.iter_mut().enumerate().take(n) {
            prefetch_ahead(buf, (y + PREFETCH_ROWS) * n + x0, width);
            let src = &buf[y * n + x0..y * n + x0 + width];
            if let Ok(src) = <&[Complex<T>; LANES]>::try_from(src) {
                split_lanes(src, row);
                continue;
            }
            *row = Lanes::zero();
            for (c, v) in src.iter().enumerate() {
                (row.re[c], row.im[c]) = (v.re, v.im);
            }
        }
        self.forward(a, b)
    }
}

/// A whole row of a block, real and imaginary parts apart: for f32 with
/// AVX2 eight shuffles of whole registers (the compiler left the generic
/// loop as 32 scalar moves), else that loop.
#[inline(always)]
fn split_lanes<T: Real>(src: &[Complex<T>; LANES], row: &mut Lanes<T>) {
    #[cfg(target_arch = "x86_64")]
    if std::mem::size_of::<T>() == 4 && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: T is f32 (the only 4-byte Real), so both are arrays of
        // f32 of the lengths read and written; the CPU has AVX2.
        unsafe { split_f32_avx2(src.as_ptr() as *const f32, row as *mut Lanes<T> as *mut f32) };
        return;
    }
    for (c, v) in src.iter().enumerate() {
        (row.re[c], row.im[c]) = (v.re, v.im);
    }
}

/// 16 interleaved complex f32 at `src` → 16 real parts at `dst`, then 16
/// imaginary parts.
///
/// # Safety
/// The CPU has AVX2; `src` holds 32 readable f32 and `dst` 32 writable ones.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn split_f32_avx2(src: *const f32, dst: *mut f32) {
    use std::arch::x86_64::*;
    unsafe {
        for half in 0..2 {
            let a = _mm256_loadu_ps(src.add(16 * half));
            let b = _mm256_loadu_ps(src.add(16 * half + 8));
            // Within each 128-bit lane: [a0r a1r b0r b1r | a2r a3r b2r b3r].
            let re = _mm256_shuffle_ps::<0b10_00_10_00>(a, b);
            let im = _mm256_shuffle_ps::<0b11_01_11_01>(a, b);
            // Put the 64-bit pairs in column order: a0 a1 a2 a3 b0 b1 b2 b3.
            let order = |v: __m256| _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(v)));
            _mm256_storeu_ps(dst.add(8 * half), order(re));
            _mm256_storeu_ps(dst.add(16 + 8 * half), order(im));
        }
    }
}

/// Rows ahead of the load that are asked for early. A block's rows lie a
/// whole row apart, so each starts a new page, where the hardware
/// prefetchers stop: without the hint every row's read waits on memory
/// (measured in docs/SPEED.md). Eight rows cover the latency of the last
/// cache level at the load's pace.
pub const PREFETCH_ROWS: usize = 8;

/// Asks for the cache lines of `buf[at..at + len]` to be loaded, where they
/// exist; a hint that never faults and changes no value.
#[inline(always)]
pub fn prefetch_ahead<T>(buf: &[T], at: usize, len: usize) {
    #[cfg(target_arch = "x86_64")]
    if at + len <= buf.len() {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let first = buf[at..].as_ptr() as *const i8;
        let bytes = len * std::mem::size_of::<T>();
        let mut offset = 0;
        while offset < bytes {
            // SAFETY: the address is inside `buf` (checked above); a prefetch
            // reads nothing into the program and cannot fault.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(first.wrapping_add(offset)) };
            offset += 64;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (buf, at, len);
}

#[inline(always)]
fn add<T: Real>(a: &Lanes<T>, b: &Lanes<T>) -> Lanes<T> {
    let mut o = *a;
    for l in 0..LANES {
        o.re[l] = a.re[l] + b.re[l];
        o.im[l] = a.im[l] + b.im[l];
    }
    o
}

#[inline(always)]
fn sub<T: Real>(a: &Lanes<T>, b: &Lanes<T>) -> Lanes<T> {
    let mut o = *a;
    for l in 0..LANES {
        o.re[l] = a.re[l] - b.re[l];
        o.im[l] = a.im[l] - b.im[l];
    }
    o
}

/// `a − i·b`.
#[inline(always)]
fn sub_i<T: Real>(a: &Lanes<T>, b: &Lanes<T>) -> Lanes<T> {
    let mut o = *a;
    for l in 0..LANES {
        o.re[l] = a.re[l] + b.im[l];
        o.im[l] = a.im[l] - b.re[l];
    }
    o
}

/// `a + i·b`.
#[inline(always)]
fn add_i<T: Real>(a: &Lanes<T>, b: &Lanes<T>) -> Lanes<T> {
    let mut o = *a;
    for l in 0..LANES {
        o.re[l] = a.re[l] - b.im[l];
        o.im[l] = a.im[l] + b.re[l];
    }
    o
}

/// Every lane times the one complex `w`.
#[inline(always)]
fn mul<T: Real>(a: &Lanes<T>, w: Complex<T>) -> Lanes<T> {
    let mut o = *a;
    for l in 0..LANES {
        o.re[l] = a.re[l] * w.re - a.im[l] * w.im;
        o.im[l] = a.re[l] * w.im + a.im[l] * w.re;
    }
    o
}

#[inline(always)]
fn radix2<T: Real>(x: &[Lanes<T>], y: &mut [Lanes<T>], p: usize, twiddles: &[Complex<T>]) {
    let h = x.len() / 2;
    let (x0, x1) = x.split_at(h);
    for (i, (u0, u1)) in x0.iter().zip(x1).enumerate() {
        let k = i & (p - 1);
        let u1 = mul(u1, twiddles[k]);
        let j = ((i - k) << 1) + k;
        y[j] = add(u0, &u1);
        y[j + p] = sub(u0, &u1);
    }
}

/// A radix-4 stage; `TWIDDLE` false for the first (p = 1), whose twiddles
/// are all 1.
#[inline(always)]
fn radix4<T: Real, const TWIDDLE: bool>(x: &[Lanes<T>], y: &mut [Lanes<T>], p: usize, twiddles: &[Complex<T>]) {
    let q = x.len() / 4;
    let (x0, rest) = x.split_at(q);
    let (x1, rest) = rest.split_at(q);
    let (x2, x3) = rest.split_at(q);
    for i in 0..q {
        let k = i & (p - 1);
        let (u0, mut u1, mut u2, mut u3) = (x0[i], x1[i], x2[i], x3[i]);
        if TWIDDLE {
            let w = &twiddles[3 * k..3 * k + 3];
            u1 = mul(&u1, w[0]);
            u2 = mul(&u2, w[1]);
            u3 = mul(&u3, w[2]);
        }
        let (v0, v1, v2, v3) = (add(&u0, &u2), sub(&u0, &u2), add(&u1, &u3), sub(&u1, &u3));
        let j = ((i - k) << 2) + k;
        let out = &mut y[j..j + 3 * p + 1];
        out[0] = add(&v0, &v2);
        out[p] = sub_i(&v1, &v3);
        out[2 * p] = sub(&v0, &v2);
        out[3 * p] = add_i(&v1, &v3);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every length from 2 to 1024 against a direct DFT in f64, each lane its
    /// own random column (so lanes that mix would show).
    #[test]
    fn matches_a_direct_dft_in_every_lane() {
        let mut rng = crate::rng::SplitMix64::new(11);
        for n in [2usize, 4, 8, 16, 32, 64, 128, 256, 1024] {
            let plan = ColumnFft::<f64>::new(n).expect("power of two");
            let rows: Vec<Lanes<f64>> = (0..n)
                .map(|_| {
                    let mut r = Lanes::zero();
                    for l in 0..LANES {
                        r.re[l] = rng.next_f64() - 0.5;
                        r.im[l] = rng.next_f64() - 0.5;
                    }
                    r
                })
                .collect();
            let (mut a, mut b) = (rows.clone(), vec![Lanes::zero(); n]);
            let got = plan.forward(&mut a, &mut b).to_vec();
            let mut worst = 0.0f64;
            for l in 0..LANES {
                for k in 0..n {
                    let mut s = Complex::new(0.0, 0.0);
                    for (t, r) in rows.iter().enumerate() {
                        let turns = ((k * t) % n) as f64 / n as f64;
                        let w = Complex::from_polar(1.0, -std::f64::consts::TAU * turns);
                        s += Complex::new(r.re[l], r.im[l]) * w;
                    }
                    worst = worst.max((Complex::new(got[k].re[l], got[k].im[l]) - s).norm());
                }
            }
            // Rounding grows as log N; a wrong index or twiddle errs by O(1).
            assert!(worst < 1e-12 * (n as f64).sqrt(), "n = {n}: worst error {worst}");
        }
        assert!(ColumnFft::<f32>::new(24).is_none() && ColumnFft::<f32>::new(1).is_none());
    }
}
