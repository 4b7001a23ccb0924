//! Source spectra: what the headlight emits, as relative spectral power.

use crate::error::OpticsError;

/// Relative spectral power of a light source.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpectrum {
    /// CIE standard illuminant A (tungsten-halogen, 2856 K).
    IlluminantA,
    /// A phosphor-converted white LED (model; see [`white_led`]).
    WhiteLed,
    /// Equal energy at every wavelength (CIE illuminant E).
    EqualEnergy,
    /// A user table: (wavelength in metres, relative power), ascending,
    /// interpolated linearly, zero outside its range.
    Table(Vec<(f64, f64)>),
}

impl SourceSpectrum {
    /// A validated user table: ≥ 2 rows, wavelengths finite, strictly
    /// ascending, within 200–2000 nm; powers finite and ≥ 0, not all 0.
    pub fn try_table(rows: Vec<(f64, f64)>) -> Result<Self, OpticsError> {
        if rows.len() < 2 {
            return Err(OpticsError::BadSize { name: "spectrum_rows", value: rows.len(), valid: "at least 2" });
        }
        for (i, &(l, p)) in rows.iter().enumerate() {
            if !(l.is_finite() && (200e-9..=2000e-9).contains(&l)) {
                return Err(OpticsError::OutOfRange {
                    name: "spectrum_wavelength_m",
                    value: l,
                    valid: "between 200 and 2000 nm",
                });
            }
            if i > 0 && l <= rows[i - 1].0 {
                return Err(OpticsError::OutOfRange {
                    name: "spectrum_wavelength_m",
                    value: l,
                    valid: "strictly ascending",
                });
            }
            if !(p.is_finite() && p >= 0.0) {
                return Err(OpticsError::OutOfRange { name: "spectrum_power", value: p, valid: "finite and >= 0" });
            }
        }
        if rows.iter().all(|r| r.1 == 0.0) {
            return Err(OpticsError::OutOfRange { name: "spectrum_power", value: 0.0, valid: "not all zero" });
        }
        Ok(Self::Table(rows))
    }

    /// Relative power at `wavelength_m` (0 for non-finite or ≤ 0).
    pub fn power(&self, wavelength_m: f64) -> f64 {
        if !(wavelength_m.is_finite() && wavelength_m > 0.0) {
            return 0.0;
        }
        match self {
            Self::IlluminantA => illuminant_a(wavelength_m),
            Self::WhiteLed => white_led(wavelength_m),
            Self::EqualEnergy => 1.0,
            Self::Table(rows) => {
                let i = rows.partition_point(|r| r.0 <= wavelength_m);
                if i == 0 || (i == rows.len() && wavelength_m > rows[rows.len() - 1].0) {
                    return 0.0;
                }
                if i == rows.len() {
                    return rows[i - 1].1;
                }
                let (a, b) = (rows[i - 1], rows[i]);
                a.1 + (wavelength_m - a.0) / (b.0 - a.0) * (b.1 - a.1)
            }
        }
    }
}

/// CIE illuminant A, relative to 100 at 560 nm: Planck's law at 2848 K with
/// c₂ = 1.435e7 nm·K, i.e. `100·(560/λ)⁵·(e^{c₂/(2848·560)} − 1)/(e^{c₂/(2848·λ)} − 1)`
/// (CIE 015:2004 §3.1, eq. 3.1; ISO 11664-2:2007).
pub fn illuminant_a(wavelength_m: f64) -> f64 {
    let l = wavelength_m * 1e9;
    let c2: f64 = 1.435e7;
    100.0 * (560.0 / l).powi(5) * ((c2 / (2848.0 * 560.0)).exp() - 1.0) / ((c2 / (2848.0 * l)).exp() - 1.0)
}

/// A phosphor-converted white LED, modelled as in Y. Ohno, "Spectral design
/// considerations for white LED color rendering", Opt. Eng. 44(11):111302
/// (2005): each band `[g + 2g⁵]/3` with `g = exp(−((λ − λ₀)/Δ)²)`. Here a
/// blue InGaN pump at 450 nm (Δ = 12 nm) and a YAG:Ce phosphor at 565 nm
/// (Δ = 80 nm) at 1 : 0.38: a cool white at xy (0.316, 0.336), integrated
/// against the CIE table at 0.1 nm (0.008 from D65, near the Planckian
/// locus at ~6200 K; tests/spectral.rs). A model, not a CIE table: use
/// `SourceSpectrum::Table` for a measured lamp.
pub fn white_led(wavelength_m: f64) -> f64 {
    let l = wavelength_m * 1e9;
    let band = |l0: f64, width: f64| {
        let g = (-((l - l0) / width).powi(2)).exp();
        (g + 2.0 * g.powi(5)) / 3.0
    };
    band(450.0, 12.0) + 0.38 * band(565.0, 80.0)
}
