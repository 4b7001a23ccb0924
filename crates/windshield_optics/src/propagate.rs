//! Mask → PSF: the single-FFT Fresnel transform, the far field, and the
//! band-limited angular spectrum for distances below the Fresnel sampling
//! limit (the Huygens–Fresnel reference is in [`crate::huygens`]).
//!
//! Sources: docs/PHYSICS.md §2 (the paper's eq. 5–8 with the Δx1² factor);
//! Goodman, *Introduction to Fourier Optics*, 3rd ed., eq. 4-17 (Fresnel)
//! and 4-25 (Fraunhofer); Matsushima & Shimobaba, Opt. Express 17(22):19662
//! (2009), eq. 13 (the band limit of the angular spectrum).
//!
//! Output: the intensity `|u2|²` in W/m² for a unit-amplitude plane wave
//! (1 W/m²) on the mask, on the grid of pitch `Δx2 = λd/(NΔx1)` (Fresnel,
//! far field, Huygens) or `Δx1` (angular spectrum), centred at index ⌊N/2⌋.
//! Energy `Σ I·Δx2²` equals `Σ |u1|²·Δx1²` (Parseval) up to rounding.

use crate::amplitude_mask::AmplitudeMask;
use crate::angular_spectrum::AngularSpectrum;
use crate::chirp::{axis_chirp, chirped_real_row, chirped_row};
use crate::column_fft::{LANES, Lanes, prefetch_ahead};
use crate::error::{OpticsError, positive};
use crate::fft2::{Fft2, ifftshift_index};
use crate::grid::{Field, Grid};
use crate::huygens;
use crate::real::Real;
use rustfft::num_complex::Complex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Wavelength and distance of a propagation, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Propagation {
    wavelength_m: f64,
    distance_m: f64,
}

impl Propagation {
    /// Wavelength in metres and distance in metres, both finite and > 0.
    pub fn try_new(wavelength_m: f64, distance_m: f64) -> Result<Self, OpticsError> {
        Ok(Self {
            wavelength_m: positive("wavelength_m", wavelength_m)?,
            distance_m: positive("distance_m", distance_m)?,
        })
    }

    /// Wavelength in metres.
    pub fn wavelength_m(&self) -> f64 {
        self.wavelength_m
    }

    /// Distance from the mask to the observation plane, metres.
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }

    /// Output pitch of the single-FFT transforms, `λd/(NΔx1)` metres.
    pub fn fft_pitch_m(&self, input: Grid) -> f64 {
        self.wavelength_m * self.distance_m / input.extent_m()
    }
}

/// How a PSF is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Single-FFT Fresnel transform (docs/PHYSICS.md §2, eq. 5–8). Refuses distances
    /// below the sampling limit `D·Δx/λ`.
    Fresnel,
    /// Far field: the same transform without the quadratic input phase.
    Fraunhofer,
    /// The direct Huygens–Fresnel integral (eq. 1–3): O(N⁴), the reference.
    Huygens,
    /// Band-limited angular spectrum on a 2N-padded grid: valid at short
    /// distances; output pitch = input pitch.
    AngularSpectrum,
    /// Fresnel where it is valid, the angular spectrum below its limit.
    Auto,
}

impl Method {
    /// Name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fresnel => "fresnel",
            Self::Fraunhofer => "fraunhofer",
            Self::Huygens => "huygens",
            Self::AngularSpectrum => "angular-spectrum",
            Self::Auto => "auto",
        }
    }
}

/// A point-spread function: intensity on a known grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Psf<T: Real> {
    /// The output grid (pitch in metres at `distance_m`).
    pub grid: Grid,
    /// Wavelength, metres.
    pub wavelength_m: f64,
    /// Distance, metres.
    pub distance_m: f64,
    /// The method that produced it (never `Auto`).
    pub method: Method,
    /// Intensity in W/m² for a 1 W/m² plane wave on the mask, `[y][x]`.
    pub intensity: Vec<T>,
}

impl<T: Real> Psf<T> {
    /// An empty PSF to be filled by [`Propagator::psf_into`].
    pub fn empty(n: usize) -> Self {
        Self {
            grid: Grid::try_new(n.max(2), 1.0).expect("n >= 2, pitch 1"),
            wavelength_m: 0.0,
            distance_m: 0.0,
            method: Method::Fresnel,
            intensity: Vec::new(),
        }
    }

    /// Takes on the grid and parameters of a PSF of `input` by `method`
    /// (never `Auto`) and sizes the intensity buffer, reusing it; on error
    /// (an output pitch that is not a finite positive number) it is
    /// left untouched.
    fn start(&mut self, input: Grid, prop: Propagation, method: Method) -> Result<(), OpticsError> {
        self.grid = match method {
            Method::AngularSpectrum => input,
            _ => Grid::try_new(input.n(), prop.fft_pitch_m(input))?,
        };
        self.wavelength_m = prop.wavelength_m;
        self.distance_m = prop.distance_m;
        self.method = method;
        crate::memory::resize_scratch(&mut self.intensity, input.len(), T::zero());
        Ok(())
    }

    /// Energy `Σ I·Δx2²` in W, summed in f64.
    pub fn energy(&self) -> f64 {
        let p = self.grid.pitch_m();
        self.intensity.iter().map(|v| v.as_f64()).sum::<f64>() * p * p
    }

    /// Angular pitch of the output samples, radians (`Δx2/d`, paraxial).
    pub fn angular_pitch_rad(&self) -> f64 {
        self.grid.pitch_m() / self.distance_m
    }

    /// Largest intensity.
    pub fn peak(&self) -> f64 {
        self.intensity.iter().fold(0.0f64, |m, v| m.max(v.as_f64()))
    }
}

/// The smallest distance, metres, at which the single-FFT Fresnel transform
/// of `mask` does not alias its chirp: `D·Δx/λ` with `D = 2·h·Δx` the
/// support's width about the axis (`h`: [`Field::support_half_width`]).
/// The chirp's local frequency `x/(λd)` must stay below Nyquist `1/(2Δx)`
/// over the support (docs/PHYSICS.md §2; Voelz and Roggemann 2009).
pub fn fresnel_limit_m<T: Real>(mask: &Field<T>, wavelength_m: f64) -> f64 {
    sampling_limit_m(mask.support_half_width(), mask.grid().pitch_m(), wavelength_m)
}

/// [`fresnel_limit_m`] of a support `half_width` samples of `pitch_m` about
/// the axis.
fn sampling_limit_m(half_width: usize, pitch_m: f64, wavelength_m: f64) -> f64 {
    2.0 * half_width as f64 * pitch_m * pitch_m / wavelength_m
}

/// Computes PSFs of N×N masks, reusing plans and buffers across calls: a
/// PSF per frame allocates nothing once the first call has sized them.
pub struct Propagator<T: Real> {
    fft: Fft2<T>,
    work: Vec<Complex<T>>,
    chirp: Vec<Complex<T>>,
    angular: Option<AngularSpectrum<T>>,
}

impl<T: Real> Propagator<T> {
    /// A propagator for N×N masks (`2 ≤ n ≤ 16384`).
    pub fn new(n: usize) -> Result<Self, OpticsError> {
        Grid::try_new(n, 1.0)?;
        Ok(Self { fft: Fft2::new(n), work: Vec::new(), chirp: Vec::new(), angular: None })
    }

    /// Samples per axis this propagator was planned for.
    pub fn n(&self) -> usize {
        self.fft.n()
    }

    /// A mask on another grid than this propagator's is refused, by name.
    fn check_size(&self, grid: Grid) -> Result<(), OpticsError> {
        let n = self.n();
        if grid.n() == n {
            Ok(())
        } else {
            Err(OpticsError::SizeMismatch { name: "mask", expected: n * n, got: grid.len() })
        }
    }

    /// Computes the PSF of `mask` into a new buffer.
    pub fn psf(&mut self, mask: &Field<T>, prop: Propagation, method: Method) -> Result<Psf<T>, OpticsError> {
        let mut out = Psf::empty(mask.grid().n());
        self.psf_into(mask, prop, method, &mut out)?;
        Ok(out)
    }

    /// Computes the PSF of `mask` into `out` (reusing its buffer) and returns
    /// the method used (`Auto` resolved). On error `out` is left untouched.
    pub fn psf_into(
        &mut self,
        mask: &Field<T>,
        prop: Propagation,
        method: Method,
        out: &mut Psf<T>,
    ) -> Result<Method, OpticsError> {
        self.check_size(mask.grid())?;
        let n = self.n();
        if matches!(method, Method::Fresnel | Method::Fraunhofer) {
            return self.single_fft_into(mask, prop, method, out);
        }
        mask.check_finite()?;
        let limit_m = fresnel_limit_m(mask, prop.wavelength_m);
        let method = match method {
            // Fresnel where its sampling allows; its own pass checks again,
            // which a Fresnel transform of an unchecked mask must do anyway.
            Method::Auto if prop.distance_m >= limit_m => {
                return self.single_fft_into(mask, prop, Method::Fresnel, out);
            }
            Method::Auto => Method::AngularSpectrum,
            m => m,
        };
        let input = mask.grid();
        out.start(input, prop, method)?;
        match method {
            Method::AngularSpectrum => {
                let angular = self.angular.get_or_insert_with(|| AngularSpectrum::new(n));
                angular.intensity(mask, prop.wavelength_m, prop.distance_m, &mut out.intensity);
            }
            Method::Huygens => huygens::intensity_into(mask, prop, out.grid, &mut out.intensity),
            Method::Fresnel | Method::Fraunhofer | Method::Auto => unreachable!("resolved above"),
        }
        Ok(method)
    }

    /// Computes the PSF of a real amplitude mask into `out`, as
    /// [`Propagator::psf_into`] of the same mask as a [`Field`] gives it
    /// (the same bits), and returns the method used. The Fresnel and
    /// far-field transforms (and `Auto` where it resolves to Fresnel) read
    /// the mask's real samples only, half the bytes of the complex field's;
    /// the angular spectrum and Huygens transform a complex copy. On error
    /// `out` is left untouched.
    pub fn amplitude_psf_into(
        &mut self,
        mask: &AmplitudeMask<T>,
        prop: Propagation,
        method: Method,
        out: &mut Psf<T>,
    ) -> Result<Method, OpticsError> {
        self.check_size(mask.grid())?;
        let limit_m = || sampling_limit_m(mask.support_half_width(), mask.grid().pitch_m(), prop.wavelength_m);
        let method = match method {
            Method::Fresnel | Method::Fraunhofer => method,
            Method::Auto if prop.distance_m >= limit_m() => Method::Fresnel,
            _ => return self.psf_into(&mask.to_field(), prop, method, out),
        };
        let rows = self.chirped_real_rows(mask, prop, method == Method::Fresnel);
        self.finish_single_fft(mask.grid(), rows, prop, method, out)
    }

    /// The Fresnel and far-field PSFs, which read the mask once: its checks
    /// (finite samples, the support behind the Fresnel limit) are made while
    /// the row pass loads each row, and the output is written only once they
    /// have passed. At 1024² this spares two of the three passes over the
    /// 8 MiB mask that checking first took.
    fn single_fft_into(
        &mut self,
        mask: &Field<T>,
        prop: Propagation,
        method: Method,
        out: &mut Psf<T>,
    ) -> Result<Method, OpticsError> {
        let rows = self.chirped_rows(mask, prop, method == Method::Fresnel);
        if !rows.finite {
            // The full scan names the first bad sample.
            mask.check_finite()?;
        }
        self.finish_single_fft(mask.grid(), rows, prop, method, out)
    }

    /// The column pass of a single-FFT PSF whose row pass found `rows`:
    /// the Fresnel sampling limit checked on the support it measured, then
    /// |·|² written into `out` (untouched on error).
    fn finish_single_fft(
        &mut self,
        input: Grid,
        rows: RowChecks,
        prop: Propagation,
        method: Method,
        out: &mut Psf<T>,
    ) -> Result<Method, OpticsError> {
        if method == Method::Fresnel {
            let dx = input.pitch_m();
            let limit_m = sampling_limit_m(rows.support_half_width, dx, prop.wavelength_m);
            if prop.distance_m < limit_m {
                return Err(OpticsError::BelowSamplingLimit { distance_m: prop.distance_m, limit_m });
            }
        }
        out.start(input, prop, method)?;
        self.squared_columns(input, prop, &mut out.intensity);
        Ok(method)
    }

    /// Chirp (optional) × mask → the row FFTs in `work`, checking each row
    /// as it is loaded (see [`RowChecks`]).
    fn chirped_rows(&mut self, mask: &Field<T>, prop: Propagation, with_chirp: bool) -> RowChecks {
        let n = mask.grid().n();
        let data = mask.data();
        let zero = Complex::new(T::zero(), T::zero());
        self.chirped_rows_by(mask.grid(), prop, with_chirp, |m, ys, chirp, row| {
            prefetch_mask_row(data, m, n);
            let src = &data[ys * n..(ys + 1) * n];
            // As Field::support_half_width: scanning in from both ends stops
            // at the first non-zero sample, in a row that is in cache.
            let Some(first) = src.iter().position(|z| *z != zero) else {
                return LoadedRow { ends: None, finite: crate::grid::all_finite(src) };
            };
            let last = src.iter().rposition(|z| *z != zero).unwrap_or(first);
            // The ifftshift of the row is a rotation by ⌊N/2⌋.
            let finite = chirped_row(src, chirp, chirp[ys], row);
            LoadedRow { ends: Some((first, last)), finite }
        })
    }

    /// [`Propagator::chirped_rows`] of a real mask: half the bytes read, no
    /// finite check (an [`AmplitudeMask`] is checked when made).
    fn chirped_real_rows(&mut self, mask: &AmplitudeMask<T>, prop: Propagation, with_chirp: bool) -> RowChecks {
        let n = mask.grid().n();
        let data = mask.data();
        self.chirped_rows_by(mask.grid(), prop, with_chirp, |m, ys, chirp, row| {
            prefetch_mask_row(data, m, n);
            let src = &data[ys * n..(ys + 1) * n];
            let Some(first) = src.iter().position(|a| *a != T::zero()) else {
                return LoadedRow { ends: None, finite: true };
            };
            let last = src.iter().rposition(|a| *a != T::zero()).unwrap_or(first);
            chirped_real_row(src, chirp, chirp[ys], row);
            LoadedRow { ends: Some((first, last)), finite: true }
        })
    }

    /// The row pass around `load(m, ys, chirp, row)`, which fills FFT row
    /// `m` from centred mask row `ys` times the chirp and says what it
    /// found; a row it found empty is zeroed here and not transformed.
    fn chirped_rows_by<L>(&mut self, grid: Grid, prop: Propagation, with_chirp: bool, load: L) -> RowChecks
    where
        L: Fn(usize, usize, &[Complex<T>], &mut [Complex<T>]) -> LoadedRow + Sync,
    {
        let n = grid.n();
        let alpha = if with_chirp { grid.pitch_m().powi(2) / (prop.wavelength_m * prop.distance_m) } else { 0.0 };
        axis_chirp::<T>(n, alpha, &mut self.chirp);
        crate::memory::resize_scratch(&mut self.work, grid.len(), Complex::new(T::zero(), T::zero()));
        let chirp = &self.chirp;
        let zero = Complex::new(T::zero(), T::zero());
        let c = n / 2;
        let non_finite = AtomicBool::new(false);
        let support = AtomicUsize::new(0);
        self.fft.rows_forward(&mut self.work, |m, row| {
            // Natural row m of the FFT holds centred mask row ys (ifftshift).
            let ys = ifftshift_index(m, n);
            let loaded = load(m, ys, chirp, row);
            if !loaded.finite {
                non_finite.store(true, Ordering::Relaxed);
            }
            let Some((first, last)) = loaded.ends else {
                row.fill(zero);
                return false;
            };
            let reach = first.abs_diff(c).max(last.abs_diff(c)).max(ys.abs_diff(c));
            support.fetch_max(reach, Ordering::Relaxed);
            true
        });
        RowChecks { finite: !non_finite.into_inner(), support_half_width: support.into_inner() }
    }

    /// The column FFTs of `work` → scaled |·|² into `out`, centred.
    fn squared_columns(&mut self, grid: Grid, prop: Propagation, out: &mut [T]) {
        let n = grid.n();
        let c = n / 2;
        // |K|²·Δx1⁴ = (Δx1²/(λd))², in f64 then cast once.
        let scale = T::of_f64((grid.pitch_m().powi(2) / (prop.wavelength_m * prop.distance_m)).powi(2));
        let out_ptr = SharedOut(out.as_mut_ptr());
        self.fft.columns_forward_each(&self.work, |x0, width, rows| {
            // Natural column x lands at centred column (x + ⌊N/2⌋) mod N.
            let kx0 = (x0 + c) % n;
            // The whole wrapper borrowed (its field alone is not Sync).
            let out = &out_ptr;
            // SAFETY: `out` has n² elements (resized by the caller); each
            // block owns columns x0..x0+width, and x -> kx is a bijection, so
            // no two blocks write the same element.
            unsafe { squared_block(rows, out.0, n, kx0, width, scale) };
        });
    }
}

/// One column block's |·|²·`scale` into the centred output: block row `y`
/// (the natural row) to row (y + ⌊N/2⌋) mod N, its columns from `kx0`, in
/// one run unless the rotation splits it. (A copy compiled for AVX2 ran
/// the 1024² PSF 5 % slower than this baseline one.)
///
/// # Safety
/// `out` holds n² elements, `kx0 < n`, `width ≤ LANES`, and no other
/// thread writes columns kx0..kx0+width (mod n) of it meanwhile.
#[inline(always)]
unsafe fn squared_block<T: Real>(rows: &[Lanes<T>], out: *mut T, n: usize, kx0: usize, width: usize, scale: T) {
    let c = n / 2;
    let split = (kx0 + width).saturating_sub(n);
    let head = width - split;
    for (y, r) in rows.iter().enumerate() {
        let ky = if y + c >= n { y + c - n } else { y + c };
        let row = ky * n;
        let value = |i: usize| (r.re[i] * r.re[i] + r.im[i] * r.im[i]) * scale;
        // The runs row + kx0 .. + head and row .. row + split lie inside row
        // ky (the caller's promise).
        if head == LANES {
            // A whole block in one run: the values computed into a local
            // array, then stored. Written straight through the pointer, the
            // compiler could not know the stores miss the block's rows, and
            // wrote one value at a time.
            let values: [T; LANES] = std::array::from_fn(value);
            // SAFETY: as above, with split = 0 and head = LANES.
            unsafe { (out.add(row + kx0) as *mut [T; LANES]).write_unaligned(values) };
            continue;
        }
        // SAFETY: as above.
        let (dst, wrapped) = unsafe {
            (
                std::slice::from_raw_parts_mut(out.add(row + kx0), head),
                std::slice::from_raw_parts_mut(out.add(row), split),
            )
        };
        for (i, d) in dst.iter_mut().enumerate() {
            *d = value(i);
        }
        for (i, d) in wrapped.iter_mut().enumerate() {
            *d = value(head + i);
        }
    }
}

/// Mask rows ahead of the row pass that are asked for early (a row of a
/// 1024² f32 mask is 8 KiB; 2, 4 and 8 rows ahead measured alike).
const MASK_PREFETCH_ROWS: usize = 8;

/// What the row pass found while it loaded the mask.
struct RowChecks {
    /// Every sample is finite.
    finite: bool,
    /// [`Field::support_half_width`] of the mask.
    support_half_width: usize,
}

/// What loading one mask row found.
struct LoadedRow {
    /// The row's first and last non-zero samples; `None` for an empty row.
    ends: Option<(usize, usize)>,
    /// Every sample of the row is finite.
    finite: bool,
}

/// Asks for the mask row that the row pass loads [`MASK_PREFETCH_ROWS`]
/// after FFT row `m`. The mask is the caller's buffer, on ordinary 4 KiB
/// pages where the hardware prefetchers stop at every page; at 1024² it is
/// read from memory, not cache, once the PSF's other buffers have passed
/// through. Asking for the row ahead took 0.86–0.94 of the 1024² PSF's time
/// (docs/SPEED.md).
#[inline(always)]
fn prefetch_mask_row<S>(data: &[S], m: usize, n: usize) {
    if m + MASK_PREFETCH_ROWS < n {
        prefetch_ahead(data, ifftshift_index(m + MASK_PREFETCH_ROWS, n) * n, n);
    }
}

/// The output buffer shared by the column blocks, which write disjoint
/// columns of it (see the SAFETY note at the write).
struct SharedOut<T>(*mut T);
// SAFETY: blocks write disjoint elements; the pointer outlives the scope of
// `columns_forward_each`, which joins all tasks before returning.
unsafe impl<T: Send> Sync for SharedOut<T> {}
unsafe impl<T: Send> Send for SharedOut<T> {}
