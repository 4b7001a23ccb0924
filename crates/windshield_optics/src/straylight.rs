//! Glare as it is measured for eyes and lenses: the azimuthally averaged
//! PSF in sr⁻¹ (normalised so that it integrates over the sphere to the
//! fraction of the light that passes), the straylight parameter
//! `s(θ) = θ²·PSF(θ)` with θ in degrees (T. J. T. P. van den Berg,
//! "Importance of pathological intraocular light scatter for visual
//! disability", Doc. Ophthalmol. 61:327, 1986; the quantity his straylight
//! meter reports, as log s), and the observer's own glare: the CIE
//! 146:2002 general disability glare equation (CIE 146:2002, "CIE equations
//! for disability glare"; J. J. Vos, "On the cause of disability glare and
//! its dependence on glare angle, age and ocular pigmentation", Clin. Exp.
//! Optom. 86:363, 2003).
//!
//! Angles of PSF grids are small-angle (a sample of pitch Δθ covers Δθ² sr),
//! as every PSF of this crate is.

use crate::error::OpticsError;

/// An eye as CIE 146 describes it: age and ocular pigmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eye {
    /// Age, years.
    pub age_years: f64,
    /// Ocular pigmentation factor: 0 very dark eyes, 0.5 brown, 1
    /// blue-green, 1.2 very light (CIE 146's p).
    pub pigmentation: f64,
}

impl Eye {
    /// A 25-year-old with blue-green eyes (log s ≈ 0.87 at 5–10°, the
    /// value straylight measurements report for normal young eyes).
    pub const YOUNG: Self = Self { age_years: 25.0, pigmentation: 1.0 };

    /// A validated eye: age 1–100 years, pigmentation 0–1.2.
    pub fn try_new(age_years: f64, pigmentation: f64) -> Result<Self, OpticsError> {
        crate::error::in_range("age_years", age_years, 1.0, 100.0, "between 1 and 100 years")?;
        crate::error::in_range("pigmentation", pigmentation, 0.0, 1.2, "between 0 (very dark) and 1.2 (very light)")?;
        Ok(Self { age_years, pigmentation })
    }

    /// The CIE 146 general disability glare function: veiling luminance over
    /// glare illuminance, sr⁻¹, at `theta_deg` from the glare source (0.1°
    /// to 100°, the equation's range of validity):
    /// `10/θ³ + (5/θ² + 0.1·p/θ)·(1 + (A/62.5)⁴) + 0.0025·p`.
    pub fn psf_sr(&self, theta_deg: f64) -> Result<f64, OpticsError> {
        crate::error::in_range("theta_deg", theta_deg, 0.1, 100.0, "between 0.1 and 100 degrees (CIE 146)")?;
        let (t, a, p) = (theta_deg, self.age_years, self.pigmentation);
        Ok(10.0 / t.powi(3) + (5.0 / (t * t) + 0.1 * p / t) * (1.0 + (a / 62.5).powi(4)) + 0.0025 * p)
    }
}

/// The straylight parameter `s = θ²·PSF(θ)` (θ in degrees, PSF in sr⁻¹).
pub fn straylight_parameter(theta_deg: f64, psf_sr: f64) -> f64 {
    theta_deg * theta_deg * psf_sr
}

/// A PSF grid seen as a scattering function: `n`×`n` samples of any
/// normalisation, centred at index ⌊n/2⌋, `angular_pitch_rad` apart,
/// rescaled so that the whole grid holds `passed_fraction` of the light.
#[derive(Debug, Clone, Copy)]
pub struct PsfGrid<'a> {
    /// Intensity per sample (row-major), any scale.
    pub intensity: &'a [f64],
    /// Samples per side.
    pub n: usize,
    /// Angular pitch, radians.
    pub angular_pitch_rad: f64,
    /// The fraction of the incident light the grid holds (the patch's
    /// transmitted fraction; 1 for a normalised PSF).
    pub passed_fraction: f64,
}

impl PsfGrid<'_> {
    /// Checks the sizes and values; the error names the field.
    pub fn validate(&self) -> Result<(), OpticsError> {
        if self.n < 2 || self.intensity.len() != self.n * self.n {
            return Err(OpticsError::BadSize {
                name: "intensity",
                value: self.intensity.len(),
                valid: "n² samples, n ≥ 2",
            });
        }
        crate::error::positive("angular_pitch_rad", self.angular_pitch_rad)?;
        crate::error::in_range("passed_fraction", self.passed_fraction, 0.0, 1.0, "between 0 and 1")?;
        if let Some(i) = self.intensity.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(OpticsError::OutOfRange {
                name: "intensity",
                value: self.intensity[i],
                valid: "finite and >= 0",
            });
        }
        Ok(())
    }

    fn scale_sr(&self) -> f64 {
        let total: f64 = self.intensity.iter().sum();
        if total > 0.0 { self.passed_fraction / (total * self.angular_pitch_rad.powi(2)) } else { 0.0 }
    }

    /// The azimuthal mean of the PSF in sr⁻¹ over the samples whose angle
    /// from the centre lies within `half_width_rad` of `theta_rad`; None
    /// where that annulus leaves the grid's inscribed circle.
    pub fn azimuthal_sr(&self, theta_rad: f64, half_width_rad: f64) -> Result<Option<f64>, OpticsError> {
        self.validate()?;
        crate::error::positive("half_width_rad", half_width_rad)?;
        let c = (self.n / 2) as f64;
        let reach = (self.n / 2 - 1) as f64 * self.angular_pitch_rad;
        if theta_rad + half_width_rad > reach || !theta_rad.is_finite() {
            return Ok(None);
        }
        let (mut sum, mut count) = (0.0, 0usize);
        for (i, v) in self.intensity.iter().enumerate() {
            let (y, x) = ((i / self.n) as f64 - c, (i % self.n) as f64 - c);
            let r = x.hypot(y) * self.angular_pitch_rad;
            if (r - theta_rad).abs() <= half_width_rad {
                sum += v;
                count += 1;
            }
        }
        Ok((count > 0).then(|| sum / count as f64 * self.scale_sr()))
    }

    /// The fraction of the incident light scattered beyond `core_rad` from
    /// the centre (within the grid).
    pub fn scattered_fraction(&self, core_rad: f64) -> Result<f64, OpticsError> {
        self.validate()?;
        let c = (self.n / 2) as f64;
        let total: f64 = self.intensity.iter().sum();
        if total <= 0.0 {
            return Ok(0.0);
        }
        let outside: f64 = self
            .intensity
            .iter()
            .enumerate()
            .filter(|(i, _)| {
                let (y, x) = ((i / self.n) as f64 - c, (i % self.n) as f64 - c);
                x.hypot(y) * self.angular_pitch_rad > core_rad
            })
            .map(|(_, v)| v)
            .sum();
        Ok(outside / total * self.passed_fraction)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CIE 146 equation at 1, 2, 5, 10 and 20° for two ages and two
    /// pigmentations, against values worked out by hand from the
    /// standard's formula (to 6 digits), within 1e-4 relative.
    #[test]
    fn the_eye_term_is_the_cie_146_equation() {
        let table = [
            (25.0, 1.0, [15.2331, 2.58578, 0.308132, 0.074036, 0.021698]),
            (25.0, 0.5, [15.1805, 2.55889, 0.296626, 0.067658, 0.017884]),
            (70.0, 1.0, [23.1274, 4.59808, 0.648674, 0.166911, 0.0487866]),
            (70.0, 0.5, [22.9975, 4.53249, 0.621689, 0.152794, 0.0411028]),
        ];
        for (age, p, want) in table {
            let eye = Eye::try_new(age, p).unwrap();
            for (theta, w) in [1.0, 2.0, 5.0, 10.0, 20.0].iter().zip(want) {
                let got = eye.psf_sr(*theta).unwrap();
                assert!((got / w - 1.0).abs() < 1e-4, "age {age}, p {p}, {theta}°: {got} vs {w}");
            }
        }
        // A young, blue-green eye: log s 0.887 at 5°, 0.869 at 10° (the
        // straylight meter's normal young eye reads about 0.87).
        for theta in [5.0, 7.0, 10.0] {
            let log_s = straylight_parameter(theta, Eye::YOUNG.psf_sr(theta).unwrap()).log10();
            assert!((0.85..=0.90).contains(&log_s), "{theta}°: log s {log_s}");
        }
        assert!(Eye::try_new(25.0, 2.0).unwrap_err().to_string().contains("pigmentation"));
        assert!(Eye::try_new(0.0, 1.0).unwrap_err().to_string().contains("age_years"));
        assert!(Eye::YOUNG.psf_sr(0.05).unwrap_err().to_string().contains("theta_deg"));
    }

    /// J₁ by its power series (Abramowitz and Stegun 9.1.10), enough terms
    /// for x ≤ 30.
    fn bessel_j1(x: f64) -> f64 {
        let mut term = x / 2.0;
        let mut sum = term;
        for k in 1..60 {
            term *= -(x * x / 4.0) / (k as f64 * (k + 1) as f64);
            sum += term;
        }
        sum
    }

    /// A clear circular pupil in the far field: the azimuthal mean in sr⁻¹
    /// equals the Airy pattern's `(A/λ²)·[2J₁(v)/v]²`, v = πDθ/λ, A the
    /// pupil's area (the peak of a unit-energy aperture's far field; Born
    /// and Wolf §8.5.2), averaged over each annulus, within 1 % (measured
    /// 1e-5 at the peak, 0.5 % on the third ring: the sampled disc's edge);
    /// 83.8 % of the light inside the first zero.
    #[test]
    fn a_clear_pupil_gives_the_airy_pattern_in_inverse_steradians() {
        let (n, m) = (512usize, 64.0); // the disc is 64 samples across
        let lambda = 550e-9;
        let pitch = 6e-3 / m;
        let c = (n / 2) as f64;
        let mut field = vec![rustfft::num_complex::Complex::new(0.0, 0.0); n * n];
        // A binary disc (a grey edge would make the peak over the energy
        // differ from the area's A/λ²); its diameter from its sampled area.
        let mut open = 0usize;
        for (i, f) in field.iter_mut().enumerate() {
            let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
            if x.hypot(y) <= m / 2.0 {
                f.re = 1.0;
                open += 1;
            }
        }
        let mask = crate::Field::try_transmittance(crate::Grid::try_new(n, pitch).unwrap(), field).unwrap();
        let psf = crate::Propagator::<f64>::new(n)
            .unwrap()
            .psf(&mask, crate::Propagation::try_new(lambda, 1.0).unwrap(), crate::Method::Fraunhofer)
            .unwrap();
        let grid =
            PsfGrid { intensity: &psf.intensity, n, angular_pitch_rad: psf.angular_pitch_rad(), passed_fraction: 1.0 };
        let area = open as f64 * pitch * pitch;
        let d = (4.0 * area / std::f64::consts::PI).sqrt();
        let airy = |theta: f64| {
            let v = std::f64::consts::PI * d * theta / lambda;
            let a = if v == 0.0 { 1.0 } else { 2.0 * bessel_j1(v) / v };
            area / (lambda * lambda) * a * a
        };
        let dt = grid.angular_pitch_rad;
        // Near the peak and between the first rings, where the Airy pattern is
        // smooth on the scale of an annulus (half a sample wide).
        for theta in [0.0, 1.0 * dt, 2.0 * dt, 14.0 * dt, 22.0 * dt] {
            let got = grid.azimuthal_sr(theta, 0.5 * dt).unwrap().unwrap();
            // The Airy pattern averaged over the same annulus's samples.
            let (mut want, mut count) = (0.0, 0);
            for i in 0..n * n {
                let r = ((i / n) as f64 - c).hypot((i % n) as f64 - c) * dt;
                if (r - theta).abs() <= 0.5 * dt {
                    want += airy(r);
                    count += 1;
                }
            }
            let want = want / count as f64;
            assert!((got / want - 1.0).abs() < 0.01, "θ = {:.1} samples: {got:e} vs {want:e} sr⁻¹", theta / dt);
        }
        // 83.8 % inside the first zero (1.22 λ/D): 16.2 % scattered beyond it.
        let beyond = grid.scattered_fraction(1.2197 * lambda / d).unwrap();
        assert!((beyond - 0.162).abs() < 0.02, "{beyond}");
        assert_eq!(grid.azimuthal_sr(0.5 * n as f64 * dt, dt).unwrap(), None, "beyond the grid");
        let bad = PsfGrid { passed_fraction: 1.5, ..grid };
        assert!(bad.azimuthal_sr(0.0, dt).unwrap_err().to_string().contains("passed_fraction"));
    }
}
