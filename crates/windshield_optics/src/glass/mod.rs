//! The windshield's geometry: a spherical shell (or a flat tilted plate),
//! the two refractions of the light of a source on its way to the eye, and
//! how the glass's tilt reshapes the PSF (docs/PHYSICS.md §2, §3).
//!
//! Frame: the eye (or camera pupil) at the origin, metres; +z forward,
//! +y up, +x to the right. Rays are traced from the eye towards the source
//! (light runs the same path backwards, Helmholtz reciprocity): through the
//! inner surface (air → glass) and the outer surface (glass → air), where
//! the wiper residue sits.

pub mod fresnel;
pub mod index;
pub mod oblique;

use crate::error::{OpticsError, in_range, positive};
use fresnel::{Interface, refract};
use glam::DVec3;
pub use index::Air;

/// A surface of the glass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// A sphere of centre `center_m` and radius `radius_m`.
    Sphere {
        /// Centre, metres.
        center_m: DVec3,
        /// Radius, metres.
        radius_m: f64,
    },
    /// A plane through `point_m` with unit normal `normal`.
    Plane {
        /// A point on it, metres.
        point_m: DVec3,
        /// Unit normal.
        normal: DVec3,
    },
}

impl Surface {
    /// Nearest intersection with `t > 1e-12` m along `o + t·d`, with the
    /// surface's outward normal there (sphere: away from the centre).
    pub fn intersect(&self, o: DVec3, d: DVec3) -> Option<(f64, DVec3)> {
        match *self {
            Surface::Sphere { center_m, radius_m } => {
                let oc = o - center_m;
                let b = oc.dot(d);
                let c = oc.length_squared() - radius_m * radius_m;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                // Stable roots: q = −b ∓ √disc, t = c/q avoids cancellation.
                let (t1, t2) = (-b - s, -b + s);
                let t = [t1, t2].into_iter().filter(|t| *t > 1e-12).fold(f64::INFINITY, f64::min);
                t.is_finite().then(|| {
                    let p = o + t * d;
                    (t, (p - center_m) / radius_m)
                })
            }
            Surface::Plane { point_m, normal } => {
                let den = d.dot(normal);
                if den.abs() < 1e-15 {
                    return None;
                }
                let t = (point_m - o).dot(normal) / den;
                (t > 1e-12).then_some((t, normal))
            }
        }
    }
}

/// The glass's refractive index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GlassIndex {
    /// Soda-lime float glass with Rubin's dispersion ([`index::soda_lime_glass`]).
    SodaLime,
    /// A constant index (1–3), e.g. 1.52 for checks against textbook values.
    Constant(f64),
}

impl GlassIndex {
    /// Index at `wavelength_m`.
    pub fn at(&self, wavelength_m: f64) -> f64 {
        match *self {
            GlassIndex::SodaLime => index::soda_lime_glass(wavelength_m),
            GlassIndex::Constant(n) => n,
        }
    }
}

/// The windshield: its inner surface, thickness, extent and glass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Windshield {
    /// Inner surface (towards the eye).
    pub inner: Surface,
    /// Glass thickness, metres (0.5–20 mm).
    pub thickness_m: f64,
    /// Where the glass is: the point of the inner surface straight ahead of
    /// the eye, metres, and how far the glass extends from it (m, along
    /// the surface); rays beyond miss the glass.
    pub center_m: DVec3,
    /// Half extent of the glass from `center_m`, metres.
    pub half_extent_m: f64,
    /// Glass index.
    pub glass: GlassIndex,
}

/// Why a ray did not get through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blocked {
    /// The ray misses the glass (or leaves its extent).
    Missed,
    /// The ray meets the glass from behind (leaving the car backwards).
    BackFacing,
    /// Total internal reflection at the outer surface (curved or wedged
    /// glass at steep incidence).
    TotalInternalReflection,
}

/// A ray through the glass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trace {
    /// Where the ray enters the inner surface, metres.
    pub inner_hit_m: DVec3,
    /// Where it leaves through the outer surface, metres.
    pub outer_hit_m: DVec3,
    /// Outward unit normal at the outer hit (the residue's plane).
    pub outer_normal: DVec3,
    /// Direction inside the glass.
    pub inside_direction: DVec3,
    /// Direction after the glass, towards the source.
    pub exit_direction: DVec3,
    /// Angle of incidence at the inner surface, radians.
    pub inner_incidence_rad: f64,
    /// Angle of refraction into the glass at the inner surface, radians.
    pub inner_refraction_rad: f64,
    /// Angle inside the glass at the outer surface, radians.
    pub outer_internal_rad: f64,
    /// Angle of the outside ray to the outer normal (what foreshortens
    /// the residue patch), radians.
    pub outer_incidence_rad: f64,
    /// Unpolarised transmittance of the inner surface.
    pub inner_transmittance: f64,
    /// Unpolarised transmittance of the outer surface.
    pub outer_transmittance: f64,
    /// Distance between the incoming and outgoing ray lines, metres.
    pub lateral_shift_m: f64,
    /// Geometric path in glass, metres.
    pub glass_path_m: f64,
    /// Index of the glass and of the air used.
    pub indices: (f64, f64),
}

impl Trace {
    /// Both surfaces, no multiple reflections.
    pub fn transmittance(&self) -> f64 {
        self.inner_transmittance * self.outer_transmittance
    }
}

impl Windshield {
    /// A raked flat windshield 0.7 m ahead, tilted back 60° from vertical,
    /// 5 mm soda-lime: a straight-ahead ray meets it at 60°.
    pub fn flat_raked() -> Self {
        let rake = 60f64.to_radians();
        let center_m = DVec3::new(0.0, 0.0, 0.7);
        let normal = DVec3::new(0.0, rake.sin(), rake.cos());
        Self {
            inner: Surface::Plane { point_m: center_m, normal },
            thickness_m: 5e-3,
            center_m,
            half_extent_m: 0.8,
            glass: GlassIndex::SodaLime,
        }
    }

    /// The same glass curved as a sphere of 4 m inner radius (the paper's
    /// spherical windshield), touching the flat one straight ahead.
    pub fn curved_raked() -> Self {
        let flat = Self::flat_raked();
        let Surface::Plane { normal, .. } = flat.inner else { unreachable!() };
        let radius_m = 4.0;
        Self { inner: Surface::Sphere { center_m: flat.center_m - radius_m * normal, radius_m }, ..flat }
    }

    /// Checks the fields.
    pub fn validate(&self) -> Result<Self, OpticsError> {
        in_range("thickness_m", self.thickness_m, 0.5e-3, 20e-3, "between 0.5 and 20 mm")?;
        positive("half_extent_m", self.half_extent_m)?;
        match self.inner {
            Surface::Sphere { radius_m, center_m } => {
                in_range("radius_m", radius_m, 0.3, 1000.0, "between 0.3 and 1000 m")?;
                if center_m.length() >= radius_m {
                    return Err(OpticsError::OutOfRange {
                        name: "sphere_center_m",
                        value: center_m.length(),
                        valid: "closer to the eye than the radius (eye inside the sphere)",
                    });
                }
            }
            Surface::Plane { normal, .. } => {
                in_range("normal_length", normal.length(), 1.0 - 1e-9, 1.0 + 1e-9, "a unit vector")?;
            }
        }
        if let GlassIndex::Constant(n) = self.glass {
            in_range("glass_index", n, 1.0, 3.0, "between 1 and 3")?;
        }
        Ok(*self)
    }

    fn outer(&self) -> Surface {
        match self.inner {
            Surface::Sphere { center_m, radius_m } => {
                Surface::Sphere { center_m, radius_m: radius_m + self.thickness_m }
            }
            Surface::Plane { point_m, normal } => {
                Surface::Plane { point_m: point_m + self.thickness_m * normal, normal }
            }
        }
    }

    /// Traces the ray from the eye along `direction` (need not be unit) at
    /// vacuum wavelength `wavelength_m` through `air`. Never NaN: misses,
    /// back-facing rays and total internal reflection are reported.
    pub fn trace(&self, direction: DVec3, wavelength_m: f64, air: &Air) -> Result<Result<Trace, Blocked>, OpticsError> {
        positive("wavelength_m", wavelength_m)?;
        air.validate()?;
        if !direction.is_finite() || direction.length_squared() == 0.0 {
            return Err(OpticsError::OutOfRange {
                name: "direction",
                value: direction.length(),
                valid: "finite and non-zero",
            });
        }
        let d = direction.normalize();
        let (n_air, n_glass) = (air.index(wavelength_m), self.glass.at(wavelength_m));
        Ok(self.trace_unit(d, n_air, n_glass))
    }

    fn trace_unit(&self, d: DVec3, n_air: f64, n_glass: f64) -> Result<Trace, Blocked> {
        let o = DVec3::ZERO;
        let Some((t1, normal1)) = self.inner.intersect(o, d) else { return Err(Blocked::Missed) };
        if d.dot(normal1) <= 0.0 {
            return Err(Blocked::BackFacing);
        }
        let p1 = o + t1 * d;
        if (p1 - self.center_m).length() > self.half_extent_m {
            return Err(Blocked::Missed);
        }
        let Interface::Refracted { direction: d1, incidence_rad: i1, refraction_rad: r1, transmittance: tr1, .. } =
            refract(d, normal1, n_air, n_glass)
        else {
            return Err(Blocked::TotalInternalReflection);
        };
        let Some((t2, normal2)) = self.outer().intersect(p1, d1) else { return Err(Blocked::Missed) };
        let p2 = p1 + t2 * d1;
        let (i2, tr2, d2) = match refract(d1, normal2, n_glass, n_air) {
            Interface::Refracted { direction, incidence_rad, transmittance, .. } => {
                (incidence_rad, transmittance, direction)
            }
            Interface::TotalInternalReflection { .. } => return Err(Blocked::TotalInternalReflection),
        };
        let rel = p2 - o;
        let lateral = (rel - rel.dot(d) * d).length();
        Ok(Trace {
            inner_hit_m: p1,
            outer_hit_m: p2,
            outer_normal: normal2,
            inside_direction: d1,
            exit_direction: d2,
            inner_incidence_rad: i1,
            inner_refraction_rad: r1,
            outer_internal_rad: i2,
            outer_incidence_rad: d2.dot(normal2).clamp(-1.0, 1.0).acos(),
            inner_transmittance: tr1,
            outer_transmittance: tr2,
            lateral_shift_m: lateral,
            glass_path_m: t2,
            indices: (n_glass, n_air),
        })
    }
}
