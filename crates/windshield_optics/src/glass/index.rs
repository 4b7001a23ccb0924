//! Refractive indices: soda-lime windshield glass and air.

use crate::error::{OpticsError, in_range};

/// Soda-lime (float) glass, Rubin's fit: `n = 1.5130 − 0.003169·λ² +
/// 0.003962/λ²`, λ in µm, valid 0.31–4.6 µm (M. Rubin, "Optical properties
/// of soda lime silica glasses", Solar Energy Materials 12:275–288, 1985).
/// n(587.6 nm) = 1.5234.
pub fn soda_lime_glass(wavelength_m: f64) -> f64 {
    let l = wavelength_m * 1e6;
    1.5130 - 0.003169 * l * l + 0.003962 / (l * l)
}

/// The air the light crosses: temperature, pressure and humidity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    /// Temperature, °C (−40 … 60).
    pub temperature_c: f64,
    /// Pressure, Pa (50 000 … 110 000).
    pub pressure_pa: f64,
    /// Partial pressure of water vapour, Pa (0 … 10 000).
    pub water_vapour_pa: f64,
}

impl Air {
    /// Standard air: 15 °C, 101 325 Pa, dry.
    pub const STANDARD: Air = Air { temperature_c: 15.0, pressure_pa: 101_325.0, water_vapour_pa: 0.0 };

    /// Checks each field against its range.
    pub fn validate(&self) -> Result<Self, OpticsError> {
        in_range("temperature_c", self.temperature_c, -40.0, 60.0, "between -40 and 60 °C")?;
        in_range("pressure_pa", self.pressure_pa, 50_000.0, 110_000.0, "between 50000 and 110000 Pa")?;
        in_range("water_vapour_pa", self.water_vapour_pa, 0.0, 10_000.0, "between 0 and 10000 Pa")?;
        Ok(*self)
    }

    /// Phase index of this air at vacuum wavelength `wavelength_m`.
    ///
    /// Dispersion of standard air (15 °C, 101 325 Pa, dry, 450 ppm CO₂):
    /// P. E. Ciddor, "Refractive index of air: new equations for the visible
    /// and near infrared", Appl. Opt. 35(9):1566 (1996), eq. 1,
    /// `(n−1) = 0.05792105/(238.0185 − σ²) + 0.00167917/(57.362 − σ²)`, σ
    /// in µm⁻¹. Density and humidity: the modified Edlén equation of
    /// K. P. Birch & M. J. Downs, Metrologia 30:155 (1993), corrected in
    /// Metrologia 31:315 (1994):
    /// `(n−1)_tp = (n−1)_s·p·[1 + 10⁻⁸(0.601 − 0.00972t)p]/(96095.43·(1 + 0.003661t))`,
    /// then `− f·(3.7345 − 0.0401σ²)·10⁻¹⁰` for water vapour of pressure f.
    pub fn index(&self, wavelength_m: f64) -> f64 {
        let sigma2 = (1e-6 / wavelength_m).powi(2);
        let ns = 0.05792105 / (238.0185 - sigma2) + 0.00167917 / (57.362 - sigma2);
        let (t, p) = (self.temperature_c, self.pressure_pa);
        let ntp = ns * p * (1.0 + 1e-8 * (0.601 - 0.00972 * t) * p) / (96095.43 * (1.0 + 0.003661 * t));
        1.0 + ntp - self.water_vapour_pa * (3.7345 - 0.0401 * sigma2) * 1e-10
    }
}
