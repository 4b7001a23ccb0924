//! A far-field glare density in colour from one wavelength's grid.
//!
//! In the far field of a mask that only absorbs, the pattern depends on
//! θ/λ alone (J. W. Goodman, *Introduction to Fourier Optics*, 3rd ed.,
//! §4.2), so the density at wavelength λ is the one computed at `base_m`
//! shrunk by s = base/λ about the centre sample and scaled by s² (energy
//! kept): `p_λ(θ) = s²·p_base(s·θ)`. Each wavelength's rescaled density is
//! weighted by its tristimulus weights ([`super::xyz_weights`]) and summed
//! into X, Y and Z.
//!
//! The definition, sample by sample: output index k (row-major, centre
//! c = ⌊n/2⌋) reads the base grid bilinearly at c + (k − c)·s on each axis,
//! any base sample outside the grid being 0; what it reads is multiplied by
//! s twice. [`rescaled_xyz`] computes exactly that (bit for bit, the test
//! below checks it against the definition), with the interpolation's
//! indices and weights tabulated once per axis and wavelength, and the base
//! grid's empty rows and columns skipped: a streaked residue's glare fills
//! a band a few samples wide around each streak's line, and the rest of the
//! grid is zero.

/// The X, Y and Z densities of `density` (n², row-major, computed at
/// `base_m`) over the wavelengths of `weights` (each its wavelength in
/// metres and its X, Y, Z weights), and the sum of the weights (the
/// source's own XYZ).
pub fn rescaled_xyz(density: &[f64], n: usize, base_m: f64, weights: &[(f64, [f64; 3])]) -> ([Vec<f64>; 3], [f64; 3]) {
    assert_eq!(density.len(), n * n, "density holds n² samples");
    let mut out = [vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]];
    let mut total = [0.0; 3];
    for (_, w) in weights {
        for (t, wc) in total.iter_mut().zip(w) {
            *t += wc;
        }
    }
    if n == 0 {
        return (out, total);
    }
    // The base grid with a border of zeros, so that every read the
    // definition makes inside [−1, n] is one load.
    let p = n + 2;
    let mut padded = vec![0.0; p * p];
    // Each base row's span of non-zero samples (first, last), in padded
    // columns; None where the row is empty.
    let mut spans: Vec<Option<(usize, usize)>> = vec![None; p];
    for (y, row) in density.chunks_exact(n).enumerate() {
        padded[(y + 1) * p + 1..(y + 1) * p + 1 + n].copy_from_slice(row);
        let first = row.iter().position(|v| *v != 0.0);
        let last = row.iter().rposition(|v| *v != 0.0);
        if let (Some(a), Some(b)) = (first, last) {
            spans[y + 1] = Some((a + 1, b + 1));
        }
    }
    let c = (n / 2) as f64;
    for (lambda, w) in weights {
        let s = base_m / lambda;
        // Per output index: the padded index of the lower sample read and
        // its weight, or None where both samples lie outside the grid.
        let axis: Vec<Option<(usize, f64)>> = (0..n)
            .map(|k| {
                let pos = (k as f64 - c) * s + c;
                let lo = pos.floor();
                (lo >= -1.0 && lo <= (n - 1) as f64).then(|| ((lo + 1.0) as usize, pos - lo))
            })
            .collect();
        for (ky, ay) in axis.iter().enumerate() {
            let Some((y0, fy)) = *ay else { continue };
            let span = match (spans[y0], spans[y0 + 1]) {
                (None, None) => continue,
                (Some(a), None) | (None, Some(a)) => a,
                (Some(a), Some(b)) => (a.0.min(b.0), a.1.max(b.1)),
            };
            let (r0, r1) = (&padded[y0 * p..(y0 + 1) * p], &padded[(y0 + 1) * p..(y0 + 2) * p]);
            let row = ky * n;
            for (kx, ax) in axis.iter().enumerate() {
                let Some((x0, fx)) = *ax else { continue };
                // Both samples left of the span or right of it: 0.
                if x0 + 1 < span.0 || x0 > span.1 {
                    continue;
                }
                let v = ((r0[x0] * (1.0 - fx) + r0[x0 + 1] * fx) * (1.0 - fy)
                    + (r1[x0] * (1.0 - fx) + r1[x0 + 1] * fx) * fy)
                    * s
                    * s;
                if v != 0.0 {
                    for (o, wc) in out.iter_mut().zip(w) {
                        o[row + kx] += wc * v;
                    }
                }
            }
        }
    }
    (out, total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multiscale::{MultiScale, multiscale_psf};
    use crate::spectral::{Band, SourceSpectrum, xyz_weights};
    use crate::wiper::WiperSystem;

    /// The definition of the module docs, one output sample at a time.
    fn by_definition(density: &[f64], n: usize, base_m: f64, weights: &[(f64, [f64; 3])]) -> [Vec<f64>; 3] {
        let at = |y: f64, x: f64| {
            if y < 0.0 || x < 0.0 || y >= n as f64 || x >= n as f64 {
                0.0
            } else {
                density[y as usize * n + x as usize]
            }
        };
        let c = (n / 2) as f64;
        let mut out = [vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]];
        for (lambda, w) in weights {
            let s = base_m / lambda;
            for k in 0..n * n {
                let (y, x) = (((k / n) as f64 - c) * s + c, ((k % n) as f64 - c) * s + c);
                let (y0, x0) = (y.floor(), x.floor());
                let (fy, fx) = (y - y0, x - x0);
                let v = ((at(y0, x0) * (1.0 - fx) + at(y0, x0 + 1.0) * fx) * (1.0 - fy)
                    + (at(y0 + 1.0, x0) * (1.0 - fx) + at(y0 + 1.0, x0 + 1.0) * fx) * fy)
                    * s
                    * s;
                if v != 0.0 {
                    for ch in 0..3 {
                        out[ch][k] += w[ch] * v;
                    }
                }
            }
        }
        out
    }

    fn assert_same(a: &[Vec<f64>; 3], b: &[Vec<f64>; 3]) {
        for ch in 0..3 {
            for (k, (x, y)) in a[ch].iter().zip(&b[ch]).enumerate() {
                assert_eq!(x.to_bits(), y.to_bits(), "channel {ch}, sample {k}: {x} against {y}");
            }
        }
    }

    #[test]
    fn a_streaked_glare_rescales_as_its_definition() {
        let glass = WiperSystem::night_after_rain(7);
        let band = Band::try_new(380e-9, 780e-9, 8).unwrap();
        let ms = MultiScale { wavelength_m: band.start_m(), out_n: 128, core_n: 64, ..MultiScale::DEFAULT };
        let grid = multiscale_psf(&glass, glass.default_patch_center_m(), &ms).unwrap();
        let weights = xyz_weights(&band, &SourceSpectrum::WhiteLed);
        let (fast, total) = rescaled_xyz(&grid.psf_sr, grid.n, band.start_m(), &weights);
        assert_same(&fast, &by_definition(&grid.psf_sr, grid.n, band.start_m(), &weights));
        assert!((total[1] - 1.0).abs() < 1e-12, "Y of the source is 1: {}", total[1]);
        // The streaked glare is sparse enough for the skipping to matter.
        assert!(grid.psf_sr.iter().filter(|v| **v == 0.0).count() > grid.n * grid.n / 4);
    }

    #[test]
    fn dense_odd_grids_and_enlarging_scales_match_the_definition() {
        // A dense grid of an odd side, with wavelengths both sides of the
        // base (s > 1 reads beyond the grid's edge, which is 0).
        for n in [1, 2, 7, 33] {
            let density: Vec<f64> =
                (0..n * n).map(|k| if k % 5 == 0 { 0.0 } else { 1.0 + (k as f64 * 0.37).sin() }).collect();
            let weights = [(400e-9, [0.1, 0.2, 0.7]), (550e-9, [0.3, 0.6, 0.1]), (700e-9, [0.6, 0.2, 0.0])];
            let (fast, _) = rescaled_xyz(&density, n, 550e-9, &weights);
            assert_same(&fast, &by_definition(&density, n, 550e-9, &weights));
        }
    }

    #[test]
    fn energy_is_kept_inside_the_grid() {
        // A blob of σ = 6 samples at the centre: each wavelength's copy holds the
        // base's energy (s² compensates the shrink), so Y sums to Σp, but
        // for the bilinear read's bias, which falls as 1/σ² (0.26 % at
        // σ = 3 samples).
        let n = 64;
        let c = (n / 2) as f64;
        let density: Vec<f64> = (0..n * n)
            .map(|k| {
                let (y, x) = ((k / n) as f64 - c, (k % n) as f64 - c);
                (-(x * x + y * y) / 72.0).exp()
            })
            .collect();
        let weights = [(500e-9, [0.0, 0.5, 0.0]), (650e-9, [0.0, 0.5, 0.0])];
        let (xyz, _) = rescaled_xyz(&density, n, 450e-9, &weights);
        let (base, y): (f64, f64) = (density.iter().sum(), xyz[1].iter().sum());
        assert!((y / base - 1.0).abs() < 1e-3, "Y over the base's energy: {}", y / base);
    }
}
