//! Spectral PSFs: linearity of the spectral sum, colour bookkeeping,
//! chromatic ordering, energy at the band edges, the two strategies.

use windshield_optics::spectral::cie::{self, chromaticity};
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, resample, spectral_psf, xyz_weights};
use windshield_optics::{Field, Grid, Method, Propagation, Propagator, masks};

fn gaussian_mask(n: usize, sigma_px: f64, pitch: f64) -> Field<f64> {
    let c = (n / 2) as f64;
    let amp: Vec<f64> = (0..n * n)
        .map(|i| {
            let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
            (-(x * x + y * y) / (4.0 * sigma_px * sigma_px)).exp()
        })
        .collect();
    Field::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap()
}

/// A wavelength-independent mask conserves energy at 380, 550 and 780 nm
/// (Parseval, 1e-12 in f64), and the total XYZ of the glare equals the
/// mask's energy times the source's XYZ (Y normalised to 1). The common
/// grid interpolates the longer wavelengths bilinearly: measured errors
/// 3.2e-4 … 7.7e-4 over the three sources and channels for this
/// well-sampled Gaussian; bound 1e-3 (docs/PHYSICS.md §6 E32).
#[test]
fn neutral_mask_keeps_the_total_xyz_and_energy() {
    let (n, pitch, d) = (256, 10e-6, 1.0);
    let mask = gaussian_mask(n, 6.0, pitch);
    let mut p = Propagator::<f64>::new(n).unwrap();
    for l in [380e-9, 550e-9, 780e-9] {
        let psf = p.psf(&mask, Propagation::try_new(l, d).unwrap(), Method::Fraunhofer).unwrap();
        assert!((psf.energy() / mask.energy() - 1.0).abs() < 1e-12, "energy at {l}");
    }
    for source in [SourceSpectrum::EqualEnergy, SourceSpectrum::IlluminantA, SourceSpectrum::WhiteLed] {
        let band = Band::try_new(380e-9, 780e-9, 41).unwrap();
        let s = spectral_psf(&mask, d, &band, &source, Method::Fraunhofer, SpectralMethod::PerWavelength).unwrap();
        let total = s.total_xyz();
        let want: [f64; 3] = xyz_weights(&band, &source).iter().fold([0.0; 3], |a, w| {
            [a[0] + w.1[0] * mask.energy(), a[1] + w.1[1] * mask.energy(), a[2] + w.1[2] * mask.energy()]
        });
        for k in 0..3 {
            println!("{source:?} channel {k}: relative error {:.2e}", total[k] / want[k] - 1.0);
            assert!((total[k] / want[k] - 1.0).abs() < 1e-3, "{source:?} channel {k}: {} vs {}", total[k], want[k]);
        }
    }
}

/// The polychromatic PSF is the weighted sum of single-wavelength PSFs
/// (poppy's multiwavelength test), with an expected value built without the
/// code under test: a source whose power lies in two triangular lines 10 nm
/// wide, around 457 nm (in the bin of the band's shortest wavelength, whose
/// grid is the common grid: no resampling) and 600 nm (resampled here by
/// bilinear interpolation written out). Each line's XYZ is integrated here
/// from the CIE 1931 table at 0.01 nm steps; the line's diffraction is that
/// of its band sample (450 and 600 nm).
#[test]
fn polychromatic_is_the_weighted_sum_of_monochromatic() {
    use windshield_optics::spectral::cie::{CIE_1931_2DEG, CMF_START_M, CMF_STEP_M};
    let (n, pitch, d) = (64, 10e-6, 0.5);
    let (amp, _) = masks::default_patch(n);
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap();
    let band = Band::try_new(450e-9, 650e-9, 5).unwrap();
    let nm = 1e-9;
    // (start, peak, end, peak power) of each line, nm.
    let lines = [(452.0, 457.0, 462.0, 1.0), (595.0, 600.0, 605.0, 2.0)];
    let mut rows = Vec::new();
    for (a, m, b, p) in lines {
        rows.extend([(a * nm, 0.0), (m * nm, p), (b * nm, 0.0)]);
    }
    let src = SourceSpectrum::try_table(rows).unwrap();
    let all = spectral_psf(&mask, d, &band, &src, Method::Fresnel, SpectralMethod::PerWavelength).unwrap();
    // ∫ S·x̄ȳz̄ over a line: the table's 5 nm rows linearly interpolated.
    let cmf = |l_nm: f64| -> [f64; 3] {
        let t = (l_nm * nm - CMF_START_M) / CMF_STEP_M;
        let (i, f) = (t.floor() as usize, t - t.floor());
        std::array::from_fn(|k| (1.0 - f) * CIE_1931_2DEG[i][k] + f * CIE_1931_2DEG[i + 1][k])
    };
    let xyz = |(a, m, b, p): (f64, f64, f64, f64)| -> [f64; 3] {
        let steps = ((b - a) / 0.01).round() as usize;
        let mut sum = [0.0; 3];
        for k in 0..steps {
            let l = a + (k as f64 + 0.5) * 0.01;
            let s = if l < m { p * (l - a) / (m - a) } else { p * (b - l) / (b - m) };
            let c = cmf(l);
            (0..3).for_each(|ch| sum[ch] += s * c[ch] * 0.01);
        }
        sum
    };
    let (w450, w600) = (xyz(lines[0]), xyz(lines[1]));
    let y = w450[1] + w600[1];
    let (w450, w600) = (w450.map(|v| v / y), w600.map(|v| v / y));
    let mut p = Propagator::<f64>::new(n).unwrap();
    let mono =
        |p: &mut Propagator<f64>, l: f64| p.psf(&mask, Propagation::try_new(l, d).unwrap(), Method::Fresnel).unwrap();
    let a = mono(&mut p, 450e-9);
    let b = mono(&mut p, 600e-9);
    assert_eq!(all.grid, a.grid, "the common grid is the shortest wavelength's");
    // b on a's grid: sample k of a's grid at (k − c)·Δa is b's index c + (k − c)·Δa/Δb.
    let ratio = a.grid.pitch_m() / b.grid.pitch_m();
    let c = (n / 2) as f64;
    let b_on_a = |ky: usize, kx: usize| -> f64 {
        let (sy, sx) = (c + (ky as f64 - c) * ratio, c + (kx as f64 - c) * ratio);
        let (iy, ix) = (sy.floor() as usize, sx.floor() as usize);
        let (fy, fx) = (sy - iy as f64, sx - ix as f64);
        let at = |y: usize, x: usize| b.intensity[y * n + x];
        (1.0 - fy) * ((1.0 - fx) * at(iy, ix) + fx * at(iy, ix + 1))
            + fy * ((1.0 - fx) * at(iy + 1, ix) + fx * at(iy + 1, ix + 1))
    };
    let (mut num, mut den) = ([0.0f64; 3], [0.0f64; 3]);
    for k in 0..n * n {
        let (ia, ib) = (a.intensity[k], b_on_a(k / n, k % n));
        let want: [f64; 3] = std::array::from_fn(|ch| w450[ch] * ia + w600[ch] * ib);
        for ch in 0..3 {
            num[ch] += (all.xyz[k][ch] - want[ch]).powi(2);
            den[ch] += want[ch] * want[ch];
        }
    }
    // The code integrates each bin by the midpoint rule at ≤ 1 nm steps
    // (25/26 nm in the 450 nm bin, cells not aligned with the line's
    // corners), here at 0.01 nm: a line 10 nm wide differs by its
    // quadrature error, measured 0.23 % in the 450 nm line's Y; 5e-3 bounds
    // it, while a wrong weight, grid or resampling errs by far more.
    for (ch, bound) in [(0, 5e-3), (1, 5e-3), (2, 5e-3)] {
        let rel = (num[ch] / den[ch]).sqrt();
        assert!(rel < bound, "channel {ch}: rel-L2 {rel:e}");
    }
}

/// Resampling onto the same grid is the identity (exactly), and features
/// land where λ puts them: the Airy first zero on the common grid scales
/// as 650/450 within half a sample (docs/PHYSICS.md §6 C20). Red fringes lie
/// outside blue ones.
#[test]
fn resampling_is_exact_on_its_own_grid_and_scales_with_wavelength() {
    let (n, pitch, d) = (512, 10e-6, 1.0);
    let disc = masks::disc(n, 24.0, 8);
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &disc).unwrap();
    let mut p = Propagator::<f64>::new(n).unwrap();
    let blue = p.psf(&mask, Propagation::try_new(450e-9, d).unwrap(), Method::Fraunhofer).unwrap();
    let red = p.psf(&mask, Propagation::try_new(650e-9, d).unwrap(), Method::Fraunhofer).unwrap();
    let mut same = vec![0.0; n * n];
    resample(&blue, blue.grid, 1.0, 1.0, &mut same);
    assert!(same == blue.intensity, "identity resampling must be exact");
    let mut red_on_blue = vec![0.0; n * n];
    resample(&red, blue.grid, 1.0, 1.0, &mut red_on_blue);
    let c = n / 2;
    let first_zero = |row: &[f64]| -> f64 {
        let k = (c + 1..n - 1).find(|&k| row[k] < row[k - 1] && row[k] <= row[k + 1]).unwrap();
        let (a, b, cc) = (row[k - 1], row[k], row[k + 1]);
        (k - c) as f64 + 0.5 * (a - cc) / (a - 2.0 * b + cc)
    };
    let zb = first_zero(&blue.intensity[c * n..(c + 1) * n]);
    let zr = first_zero(&red_on_blue[c * n..(c + 1) * n]);
    assert!(zr > zb, "red fringes lie outside blue ones");
    assert!((zr - zb * 650.0 / 450.0).abs() < 0.5, "zeros at {zb} and {zr} px, ratio {}", zr / zb);
}

/// One narrow-band wavelength gives the chromaticity the CIE table gives
/// for it (1e-9), and an equal-energy band over 380–780 nm is at the
/// equal-energy point (1/3, 1/3) within 2e-3 (docs/PHYSICS.md §6 E32).
#[test]
fn chromaticities_follow_the_cie_table() {
    let (n, pitch, d) = (32, 10e-6, 0.5);
    let mask = gaussian_mask(n, 3.0, pitch);
    for l in [450e-9, 550e-9, 610e-9] {
        let band = Band::try_new(l, l, 1).unwrap();
        let s =
            spectral_psf(&mask, d, &band, &SourceSpectrum::WhiteLed, Method::Fraunhofer, SpectralMethod::PerWavelength)
                .unwrap();
        let got = chromaticity(s.total_xyz());
        let want = chromaticity(cie::cmf(l));
        assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9, "{l}: {got:?} vs {want:?}");
    }
    let w = xyz_weights(&Band::try_new(380e-9, 780e-9, 81).unwrap(), &SourceSpectrum::EqualEnergy);
    let t = w.iter().fold([0.0; 3], |a, x| [a[0] + x.1[0], a[1] + x.1[1], a[2] + x.1[2]]);
    let xy = chromaticity(t);
    assert!((xy[0] - 1.0 / 3.0).abs() < 2e-3 && (xy[1] - 1.0 / 3.0).abs() < 2e-3, "equal energy at {xy:?}");
    // Illuminant A's chromaticity is (0.44757, 0.40745) (CIE 015:2004 Table T.3).
    let a = xyz_weights(&Band::try_new(380e-9, 780e-9, 81).unwrap(), &SourceSpectrum::IlluminantA);
    let t = a.iter().fold([0.0; 3], |s, x| [s[0] + x.1[0], s[1] + x.1[1], s[2] + x.1[2]]);
    let xy = chromaticity(t);
    assert!((xy[0] - 0.44757).abs() < 5e-4 && (xy[1] - 0.40745).abs() < 5e-4, "illuminant A at {xy:?}");
    // Outside the table: exactly zero weight, no extrapolation.
    assert_eq!(cie::cmf(300e-9), [0.0; 3]);
    assert_eq!(cie::cmf(900e-9), [0.0; 3]);
    assert_eq!(cie::cmf(f64::NAN), [0.0; 3]);
}

/// In the far field the rescaled strategy is exact: it samples the same
/// positions as the per-wavelength transforms (measured 3.0e-16 rel-L2;
/// bound 1e-12). With the Fresnel phase near the sampling limit it is only
/// an approximation (measured 1.3e-2 rel-L2 at 1.2× the 450 nm limit).
#[test]
fn rescale_is_exact_in_the_far_field_only() {
    let (n, pitch) = (256, 10e-6);
    let mask = gaussian_mask(n, 8.0, pitch);
    let band = Band::try_new(450e-9, 650e-9, 9).unwrap();
    let src = SourceSpectrum::EqualEnergy;
    let rel = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        let num: f64 = a.iter().zip(b).map(|(x, y)| (x[1] - y[1]).powi(2)).sum();
        let den: f64 = b.iter().map(|y| y[1] * y[1]).sum();
        (num / den).sqrt()
    };
    let far = |m| spectral_psf(&mask, 1.0, &band, &src, Method::Fraunhofer, m).unwrap().xyz;
    let e_far = rel(&far(SpectralMethod::Rescale), &far(SpectralMethod::PerWavelength));
    assert!(e_far < 1e-12, "far-field rescale error {e_far:e}");
    // Just above the sampling limit of the shortest wavelength.
    let zc = 1.2 * n as f64 * pitch * pitch / 450e-9;
    let near = |m| spectral_psf(&mask, zc, &band, &src, Method::Fresnel, m).unwrap().xyz;
    let e_near = rel(&near(SpectralMethod::Rescale), &near(SpectralMethod::PerWavelength));
    println!("rescale vs per-wavelength: far field {e_far:.3e}, Fresnel at z_c {e_near:.3e}");
    assert!(e_near > 1e-3, "the Fresnel phase makes rescaling approximate: {e_near:e}");
}

#[test]
fn bad_bands_and_tables_are_refused() {
    assert!(Band::try_new(780e-9, 380e-9, 5).unwrap_err().to_string().contains("band_end_m"));
    assert!(Band::try_new(380e-9, 780e-9, 0).unwrap_err().to_string().contains("band_count"));
    assert!(Band::try_new(100e-9, 780e-9, 3).unwrap_err().to_string().contains("band_start_m"));
    assert!(SourceSpectrum::try_table(vec![(500e-9, 1.0)]).is_err());
    assert!(
        SourceSpectrum::try_table(vec![(500e-9, 1.0), (400e-9, 1.0)]).unwrap_err().to_string().contains("ascending")
    );
    assert!(SourceSpectrum::try_table(vec![(400e-9, 1.0), (500e-9, f64::NAN)]).is_err());
    let t = SourceSpectrum::try_table(vec![(400e-9, 1.0), (500e-9, 3.0)]).unwrap();
    assert_eq!((t.power(450e-9), t.power(399e-9), t.power(501e-9)), (2.0, 0.0, 0.0));
}

/// The total colour of a spectrum with a narrow peak (the white LED's 12 nm
/// blue pump) does not depend on how few wavelengths carry it: each weight
/// is its bin's integral. Against 401 wavelengths (1 nm): xy within 1e-3
/// for 4…64 wavelengths (measured ≤ 1.3e-5). And the LED model is a cool
/// white: within 0.01 of D65's (0.3127, 0.3290) (CIE 015:2004 Table T.3).
#[test]
fn few_wavelengths_keep_the_colour_of_a_peaked_spectrum() {
    let total = |count: usize| {
        let w = xyz_weights(&Band::try_new(380e-9, 780e-9, count).unwrap(), &SourceSpectrum::WhiteLed);
        chromaticity(w.iter().fold([0.0; 3], |a, x| [a[0] + x.1[0], a[1] + x.1[1], a[2] + x.1[2]]))
    };
    let dense = total(401);
    for count in [4, 8, 16, 41, 64] {
        let xy = total(count);
        let err = (xy[0] - dense[0]).hypot(xy[1] - dense[1]);
        println!("{count} wavelengths: xy {xy:?} vs {dense:?}, error {err:.1e}");
        assert!(err < 1e-3, "{count} wavelengths: {xy:?} vs {dense:?}");
    }
    let d65 = (dense[0] - 0.3127).hypot(dense[1] - 0.3290);
    assert!(d65 < 0.01, "the white LED is white: {dense:?}, {d65:.4} from D65");
}
