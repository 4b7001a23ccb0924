//! The 2-D FFT behind every propagator: planned once, reused every call.
//!
//! Conventions (as rustfft's): forward is `X_k = Σ_n x_n e^{−2πi kn/N}`,
//! unnormalised; the inverse has `+i` and is unnormalised too, so
//! `inverse(forward(x)) = N²·x` in 2-D. The centred variant used by the
//! propagators places index ⌊N/2⌋ at zero in both planes (see
//! [`crate::grid`]); it costs nothing extra because the shift is folded into
//! the copy that loads the input and the pass that reads the output.
//!
//! Layout of the work: rows are transformed in place; columns go in blocks
//! of [`COLUMN_BLOCK`] neighbouring columns. For a power-of-two N a block is
//! loaded row by row into 16-lane vectors and transformed there without a
//! transpose ([`crate::column_fft`]); other lengths are gathered into a
//! transposed block (stride N + 8, so that a column does not alias one cache
//! set) and transformed by rustfft. Either way the transformed block is
//! handed to the caller while still in cache ([`Fft2::columns_forward_each`]:
//! the propagators write |·|² straight from it). The full transforms
//! ([`Fft2::forward`], [`Fft2::inverse`]) keep the transposed path. Rows and
//! column blocks are split into one contiguous range per rayon thread, each
//! with its own preallocated scratch, so a call in steady state allocates
//! nothing (tests/no_alloc.rs counts it).

use crate::column_fft::{ColumnFft, LANES, Lanes, PREFETCH_ROWS, prefetch_ahead};
use crate::real::Real;
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Columns gathered per block: 16 complex f32 are two cache lines per row read.
pub const COLUMN_BLOCK: usize = LANES;

/// A planned N×N transform with its scratch.
pub struct Fft2<T: Real> {
    n: usize,
    forward: Arc<dyn Fft<T>>,
    inverse: Arc<dyn Fft<T>>,
    scratch: Vec<Vec<Complex<T>>>,
    transposed: Vec<Complex<T>>,
    blocks: Vec<Complex<T>>,
    /// The column pass's own plan where N is a power of two.
    columns: Option<ColumnFft<T>>,
    /// Two blocks of N rows per thread for the column pass.
    lanes: Vec<Lanes<T>>,
}

impl<T: Real> Fft2<T> {
    /// Plans forward and inverse transforms of length `n`.
    pub fn new(n: usize) -> Self {
        let mut planner = FftPlanner::new();
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        Self {
            n,
            forward,
            inverse,
            scratch: Vec::new(),
            transposed: Vec::new(),
            blocks: Vec::new(),
            columns: ColumnFft::new(n),
            lanes: Vec::new(),
        }
    }

    /// Samples per axis.
    pub fn n(&self) -> usize {
        self.n
    }

    fn prepare(&mut self) -> usize {
        let tasks = rayon::current_num_threads().clamp(1, self.n);
        let len = self.forward.get_inplace_scratch_len().max(self.inverse.get_inplace_scratch_len());
        let zero = Complex::new(T::zero(), T::zero());
        if self.scratch.len() < tasks {
            self.scratch.resize_with(tasks, Vec::new);
        }
        for s in &mut self.scratch[..tasks] {
            s.resize(len, zero);
        }
        tasks
    }

    /// Fills each row with `fill(y, row)` and transforms it forward in place.
    /// `fill` returns false for a row it left all zero: its FFT is skipped
    /// (a padded mask's empty rows cost one `memset`).
    pub fn rows_forward<F>(&mut self, buf: &mut [Complex<T>], fill: F)
    where
        F: Fn(usize, &mut [Complex<T>]) -> bool + Sync,
    {
        let n = self.n;
        let tasks = self.prepare();
        let rows_per_task = n.div_ceil(tasks);
        let fft = &self.forward;
        buf.par_chunks_mut(rows_per_task * n).zip(self.scratch.par_iter_mut()).enumerate().for_each(
            |(t, (chunk, scratch))| {
                for (i, row) in chunk.chunks_exact_mut(n).enumerate() {
                    if fill(t * rows_per_task + i, row) {
                        fft.process_with_scratch(row, scratch);
                    }
                }
            },
        );
    }

    fn columns_transposed(&mut self, buf: &[Complex<T>], forward: bool) {
        let n = self.n;
        let tasks = self.prepare();
        let cols_per_task = n.div_ceil(tasks);
        let fft = if forward { &self.forward } else { &self.inverse };
        self.transposed.par_chunks_mut(cols_per_task * n).zip(self.scratch.par_iter_mut()).enumerate().for_each(
            |(t, (chunk, scratch))| {
                let x_first = t * cols_per_task;
                for (b, block) in chunk.chunks_mut(COLUMN_BLOCK * n).enumerate() {
                    let x0 = x_first + b * COLUMN_BLOCK;
                    let width = block.len() / n;
                    for y in 0..n {
                        prefetch_ahead(buf, (y + PREFETCH_ROWS) * n + x0, width);
                        let src = &buf[y * n + x0..y * n + x0 + width];
                        for (c, &v) in src.iter().enumerate() {
                            block[c * n + y] = v;
                        }
                    }
                    fft.process_with_scratch(block, scratch);
                }
            },
        );
    }

    /// Transforms the columns of `buf` forward, [`LANES`] neighbouring
    /// columns at a time, handing each transformed block to `emit(x0, width,
    /// rows)` while it is still in cache: `rows[y].re[c]`, `rows[y].im[c]`
    /// is column `x0 + c`, row `y` (natural order), for `c < width`. Blocks
    /// start at multiples of [`LANES`] and run in parallel, each on distinct
    /// columns. `buf` is left untouched.
    ///
    /// For a power-of-two N the block is loaded row by row (two cache lines
    /// of f32 a row, no transpose) and transformed as 16-lane vectors
    /// ([`crate::column_fft`]); other lengths are gathered and transformed
    /// column by column with rustfft, then handed over in the same layout.
    pub fn columns_forward_each<F>(&mut self, buf: &[Complex<T>], emit: F)
    where
        F: Fn(usize, usize, &[Lanes<T>]) + Sync,
    {
        let n = self.n;
        let tasks = self.prepare();
        crate::memory::resize_scratch(&mut self.lanes, tasks * 2 * n, Lanes::zero());
        let blocks = n.div_ceil(LANES);
        let blocks_per_task = blocks.div_ceil(tasks);
        let stride = block_stride(n);
        let task_blocks = |t: usize| t * blocks_per_task..((t + 1) * blocks_per_task).min(blocks);
        if let Some(plan) = &self.columns {
            self.lanes.par_chunks_mut(2 * n).enumerate().for_each(|(t, pair)| {
                let (a, b) = pair.split_at_mut(n);
                for index in task_blocks(t) {
                    let x0 = index * LANES;
                    let width = LANES.min(n - x0);
                    emit(x0, width, plan.transform_columns(buf, x0, width, a, b));
                }
            });
            return;
        }
        self.blocks.resize(tasks * LANES * stride, Complex::new(T::zero(), T::zero()));
        let fft = &self.forward;
        self.lanes
            .par_chunks_mut(2 * n)
            .zip(self.blocks.par_chunks_mut(LANES * stride))
            .zip(self.scratch.par_iter_mut())
            .enumerate()
            .for_each(|(t, ((pair, block), scratch))| {
                let rows = &mut pair[..n];
                for index in task_blocks(t) {
                    let x0 = index * LANES;
                    let width = LANES.min(n - x0);
                    for y in 0..n {
                        prefetch_ahead(buf, (y + PREFETCH_ROWS) * n + x0, width);
                        for (c, &v) in buf[y * n + x0..y * n + x0 + width].iter().enumerate() {
                            block[c * stride + y] = v;
                        }
                    }
                    for c in 0..width {
                        fft.process_with_scratch(&mut block[c * stride..c * stride + n], scratch);
                    }
                    for (y, row) in rows.iter_mut().enumerate() {
                        *row = Lanes::zero();
                        for c in 0..width {
                            let v = block[c * stride + y];
                            (row.re[c], row.im[c]) = (v.re, v.im);
                        }
                    }
                    emit(x0, width, rows);
                }
            });
    }

    /// Full forward 2-D transform in place (natural, unshifted order).
    pub fn forward(&mut self, buf: &mut [Complex<T>]) {
        self.full(buf, true);
    }

    /// Full inverse 2-D transform in place (unnormalised: divide by N²).
    pub fn inverse(&mut self, buf: &mut [Complex<T>]) {
        self.full(buf, false);
    }

    fn full(&mut self, buf: &mut [Complex<T>], forward: bool) {
        let n = self.n;
        let tasks = self.prepare();
        crate::memory::resize_scratch(&mut self.transposed, n * n, Complex::new(T::zero(), T::zero()));
        let rows_per_task = n.div_ceil(tasks);
        let fft = if forward { &self.forward } else { &self.inverse };
        buf.par_chunks_mut(rows_per_task * n)
            .zip(self.scratch.par_iter_mut())
            .for_each(|(chunk, scratch)| fft.process_with_scratch(chunk, scratch));
        self.columns_transposed(buf, forward);
        // Transpose back, blocked over output rows.
        let t = &self.transposed;
        buf.par_chunks_mut(COLUMN_BLOCK * n).enumerate().for_each(|(b, rows)| {
            let y0 = b * COLUMN_BLOCK;
            let height = rows.len() / n;
            for x in 0..n {
                let src = &t[x * n + y0..x * n + y0 + height];
                for (dy, &v) in src.iter().enumerate() {
                    rows[dy * n + x] = v;
                }
            }
        });
    }
}

/// Distance between consecutive columns of a gathered block, in samples:
/// `n` plus 8 so that the 16 columns of a block do not fall into one cache
/// set when `n` is a power of two (a stride of 2^k bytes makes every
/// strided write of the transpose evict the last).
#[inline]
pub fn block_stride(n: usize) -> usize {
    n + 8
}

/// Index into FFT order of centred sample `i`: the ifftshift of numpy,
/// `(i + ⌊N/2⌋) mod N` read as "centred sample at natural index".
#[inline]
pub fn ifftshift_index(i: usize, n: usize) -> usize {
    (i + n / 2) % n
}

/// Natural (FFT-order) index that lands at centred output index `k`: the
/// fftshift of numpy, `(k + N − ⌊N/2⌋) mod N`.
#[inline]
pub fn fftshift_source(k: usize, n: usize) -> usize {
    (k + n - n / 2) % n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(input: &[Complex<f64>], n: usize, sign: f64) -> Vec<Complex<f64>> {
        let mut out = vec![Complex::new(0.0, 0.0); n * n];
        for ky in 0..n {
            for kx in 0..n {
                let mut s = Complex::new(0.0, 0.0);
                for y in 0..n {
                    for x in 0..n {
                        // Index reduction in integers keeps the twiddle exact.
                        let m = (ky * y + kx * x) % n;
                        let a = sign * 2.0 * std::f64::consts::PI * m as f64 / n as f64;
                        s += input[y * n + x] * Complex::new(a.cos(), a.sin());
                    }
                }
                out[ky * n + kx] = s;
            }
        }
        out
    }

    fn random(n: usize, seed: u64) -> Vec<Complex<f64>> {
        let mut rng = crate::rng::SplitMix64::new(seed);
        (0..n * n).map(|_| Complex::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5)).collect()
    }

    #[test]
    fn forward_and_inverse_match_a_naive_dft() {
        for n in [2, 3, 8, 17, 24, 33] {
            let x = random(n, n as u64);
            let mut f = Fft2::<f64>::new(n);
            let mut buf = x.clone();
            f.forward(&mut buf);
            let want = naive(&x, n, -1.0);
            let err: f64 = buf.iter().zip(&want).map(|(a, b)| (a - b).norm_sqr()).sum::<f64>().sqrt();
            let norm: f64 = want.iter().map(|b| b.norm_sqr()).sum::<f64>().sqrt();
            // A correct f64 2-D FFT sits at ~1e-16·sqrt(log N); 1e-13 is the
            // docs/PHYSICS.md §6 A1 bound for the f64 path.
            assert!(err / norm < 1e-13, "n={n}: rel L2 {}", err / norm);
            f.inverse(&mut buf);
            let back: f64 = buf.iter().zip(&x).map(|(a, b)| (a / (n * n) as f64 - b).norm_sqr()).sum::<f64>().sqrt();
            assert!(back < 1e-13, "n={n}: round trip {back}");
        }
    }

    /// The propagators' path: rows filled and transformed, then the column
    /// blocks handed over, against the direct DFT. The lengths cover both
    /// column paths (powers of two in 16-lane vectors, others through
    /// rustfft), blocks narrower than 16 columns and a last partial block.
    #[test]
    fn rows_then_column_blocks_match_a_naive_dft() {
        for n in [2, 8, 17, 24, 32, 64] {
            let x = random(n, 100 + n as u64);
            let mut f = Fft2::<f64>::new(n);
            let mut work = vec![Complex::new(0.0, 0.0); n * n];
            f.rows_forward(&mut work, |y, row| {
                row.copy_from_slice(&x[y * n..(y + 1) * n]);
                true
            });
            let got = std::sync::Mutex::new(vec![Complex::new(f64::NAN, 0.0); n * n]);
            f.columns_forward_each(&work, |x0, width, rows| {
                assert_eq!(x0 % COLUMN_BLOCK, 0, "blocks start on multiples of the block");
                let mut got = got.lock().unwrap();
                for (y, r) in rows.iter().enumerate() {
                    for c in 0..width {
                        got[y * n + x0 + c] = Complex::new(r.re[c], r.im[c]);
                    }
                }
            });
            let got = got.into_inner().unwrap();
            let want = naive(&x, n, -1.0);
            let err: f64 = got.iter().zip(&want).map(|(a, b)| (a - b).norm_sqr()).sum::<f64>().sqrt();
            let norm: f64 = want.iter().map(|b| b.norm_sqr()).sum::<f64>().sqrt();
            // NaN where a column was never handed over fails this too.
            assert!(err / norm < 1e-13, "n={n}: rel L2 {}", err / norm);
        }
    }

    #[test]
    fn shift_indices_are_inverse_permutations() {
        for n in [2, 5, 8, 9] {
            for i in 0..n {
                assert_eq!(fftshift_source(ifftshift_index(i, n), n), i, "n={n}");
            }
            // The centred axis sample maps to natural index 0.
            assert_eq!(ifftshift_index(0, n), n / 2);
        }
    }
}
