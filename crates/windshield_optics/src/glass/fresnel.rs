//! Snell's law and the Fresnel equations at one surface.
//!
//! Hecht, *Optics*, 5th ed., §4.6 (eq. 4.34 for r_s, 4.40 for r_p);
//! transmittance `T = 1 − R` for a lossless interface, unpolarised light
//! the mean of s and p. Vector Snell: `t = η·d + (η·cosθi − cosθt)·n`,
//! η = n1/n2, with `n` the unit normal against the incoming ray.

use glam::DVec3;

/// What happens at a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interface {
    /// The ray goes through.
    Refracted {
        /// Direction after the surface (unit).
        direction: DVec3,
        /// Angle of incidence, radians.
        incidence_rad: f64,
        /// Angle of refraction, radians.
        refraction_rad: f64,
        /// Unpolarised power transmittance (mean of s and p).
        transmittance: f64,
        /// s-polarised reflectance.
        reflectance_s: f64,
        /// p-polarised reflectance.
        reflectance_p: f64,
    },
    /// Total internal reflection: nothing transmitted.
    TotalInternalReflection {
        /// Angle of incidence, radians.
        incidence_rad: f64,
    },
}

/// Refracts unit direction `d` at a surface of unit normal `normal` (either
/// orientation) from index `n1` into `n2`. Never NaN: grazing and
/// beyond-critical rays are clamped or reported.
pub fn refract(d: DVec3, normal: DVec3, n1: f64, n2: f64) -> Interface {
    // Orient the normal against the ray so cos θi ≥ 0.
    let n = if d.dot(normal) > 0.0 { -normal } else { normal };
    let cos_i = (-d.dot(n)).clamp(0.0, 1.0);
    let sin_i2 = (1.0 - cos_i * cos_i).max(0.0);
    let eta = n1 / n2;
    let sin_t2 = eta * eta * sin_i2;
    let incidence_rad = cos_i.acos();
    if sin_t2 >= 1.0 {
        return Interface::TotalInternalReflection { incidence_rad };
    }
    let cos_t = (1.0 - sin_t2).sqrt();
    let direction = (eta * d + (eta * cos_i - cos_t) * n).normalize();
    let rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
    let rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t);
    let (reflectance_s, reflectance_p) = (rs * rs, rp * rp);
    Interface::Refracted {
        direction,
        incidence_rad,
        refraction_rad: cos_t.acos(),
        transmittance: 1.0 - 0.5 * (reflectance_s + reflectance_p),
        reflectance_s,
        reflectance_p,
    }
}

/// Brewster's angle from `n1` into `n2`, radians: `atan(n2/n1)`.
pub fn brewster_rad(n1: f64, n2: f64) -> f64 {
    (n2 / n1).atan()
}

/// Critical angle from `n1` into `n2 < n1`, radians: `asin(n2/n1)`; `None`
/// when `n2 ≥ n1` (no total internal reflection).
pub fn critical_rad(n1: f64, n2: f64) -> Option<f64> {
    (n2 < n1).then(|| (n2 / n1).asin())
}
