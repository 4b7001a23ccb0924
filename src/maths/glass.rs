//! The windshield's geometry for the settings: the optics crate's glass in
//! the eye frame (+z forward), its glass coordinates (metres from the
//! bottom-left corner along the glass), and where a line of sight crosses it.

use crate::settings::Windshield;
use bevy::math::DVec3;
use bevy::math::{Vec2, Vec3};
use windshield_optics::glass::{Air, GlassIndex, Surface, Windshield as Glass};

/// The glass of one [`Windshield`], with what a crossing needs.
#[derive(Debug, Clone)]
pub struct GlassGeometry {
    /// The optics crate's glass, eye frame (+z forward), metres.
    pub glass: Glass,
    /// The air on both sides.
    pub air: Air,
    /// Whether refraction and the surfaces' transmittance are traced.
    pub refraction: bool,
    rake_rad: f64,
    eye_on_glass_m: Vec2,
    glass_size_m: Vec2,
}

/// Where a ray from the eye crosses the glass: glass coordinates, metres;
/// incidence and azimuth of the plane of incidence in the patch frame
/// (x = +u, y = −v), radians; the two surfaces' transmittance; the eye's
/// distance to the outer surface along the ray, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Glass coordinates of the outer hit, metres.
    pub uv: Vec2,
    /// Angle of incidence on the outer surface, radians (0 with refraction off).
    pub incidence_rad: f32,
    /// Azimuth of the plane of incidence in the patch frame, radians.
    pub azimuth_rad: f32,
    /// Transmittance of the two surfaces (1 with refraction off).
    pub transmittance: f32,
    /// Eye to the outer surface along the ray, metres.
    pub outer_hit_distance_m: f64,
}

impl GlassGeometry {
    /// The glass the settings describe.
    pub fn new(s: &Windshield) -> Self {
        let rake = s.rake_rad as f64;
        let center_m = DVec3::new(0.0, 0.0, s.distance_m as f64);
        let normal = DVec3::new(0.0, rake.sin(), rake.cos());
        let inner = if s.radius_m.is_finite() {
            let r = s.radius_m as f64;
            Surface::Sphere { center_m: center_m - r * normal, radius_m: r }
        } else {
            Surface::Plane { point_m: center_m, normal }
        };
        let half_extent_m = 0.5 * (s.glass_size_m.x as f64).hypot(s.glass_size_m.y as f64) * 1.5;
        let glass =
            Glass { inner, thickness_m: s.thickness_m as f64, center_m, half_extent_m, glass: GlassIndex::SodaLime };
        let air = Air {
            temperature_c: s.air_temperature_c as f64,
            pressure_pa: s.air_pressure_pa as f64,
            water_vapour_pa: s.air_water_vapour_pa as f64,
        };
        Self {
            glass,
            air,
            refraction: s.refraction,
            rake_rad: rake,
            eye_on_glass_m: s.eye_on_glass_m,
            glass_size_m: s.glass_size_m,
        }
    }

    /// Right and up-the-glass unit vectors at the straight-ahead point.
    pub fn tangent_axes(&self) -> (DVec3, DVec3) {
        (DVec3::X, DVec3::new(0.0, self.rake_rad.cos(), -self.rake_rad.sin()))
    }

    /// Glass coordinates (metres) of a point of the glass in the eye frame.
    pub fn glass_coords(&self, p: DVec3) -> Vec2 {
        let (e_u, e_v) = self.tangent_axes();
        let offset = p - self.glass.center_m;
        self.eye_on_glass_m + Vec2::new(offset.dot(e_u) as f32, offset.dot(e_v) as f32)
    }

    /// The point of the glass's outer surface at glass coordinates `uv`
    /// (metres), in the camera's view space (Bevy's: −z forward), metres:
    /// the eye's ray through the tangent-plane point, traced to the curved
    /// surface; the tangent-plane point itself where the ray misses the glass.
    pub fn point_in_view(&self, uv: Vec2) -> Vec3 {
        let (e_u, e_v) = self.tangent_axes();
        let d = uv - self.eye_on_glass_m;
        let p = self.glass.center_m + d.x as f64 * e_u + d.y as f64 * e_v;
        let hit = match self.glass.trace(p.normalize(), windshield_optics::HELIUM_D_M, &Air::STANDARD) {
            Ok(Ok(trace)) => trace.outer_hit_m,
            _ => p,
        };
        Vec3::new(hit.x as f32, hit.y as f32, -hit.z as f32)
    }

    /// Where the eye-frame direction `d` (unit) crosses the glass, or None
    /// where it misses it or leaves the glass's extent.
    pub fn crossing(&self, d: DVec3) -> Option<Crossing> {
        let Ok(Ok(trace)) = self.glass.trace(d, windshield_optics::HELIUM_D_M, &self.air) else { return None };
        let uv = self.glass_coords(trace.outer_hit_m);
        if uv.cmplt(Vec2::ZERO).any() || uv.cmpgt(self.glass_size_m).any() {
            return None;
        }
        let (incidence_rad, azimuth_rad, transmittance) = if self.refraction {
            // The plane of incidence in the patch frame (x = +u, y = −v).
            let (e_u, e_v) = self.tangent_axes();
            let t = trace.exit_direction - trace.exit_direction.dot(trace.outer_normal) * trace.outer_normal;
            let azimuth = (-(t.dot(e_v))).atan2(t.dot(e_u));
            (trace.outer_incidence_rad as f32, azimuth as f32, trace.transmittance() as f32)
        } else {
            (0.0, 0.0, 1.0)
        };
        Some(Crossing {
            uv,
            incidence_rad,
            azimuth_rad,
            transmittance,
            outer_hit_distance_m: trace.outer_hit_m.length(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The straight-ahead line of sight crosses the glass at the settings'
    /// eye point, and a point's glass coordinates survive the round trip
    /// through view space.
    #[test]
    fn the_view_axis_crosses_at_the_eye_point_and_coordinates_round_trip() {
        let settings = Windshield::default();
        let g = GlassGeometry::new(&settings);
        let c = g.crossing(DVec3::Z).expect("the view axis crosses the glass");
        assert!((c.uv - settings.eye_on_glass_m).length() < 0.02, "{:?}", c.uv);
        assert!(c.incidence_rad > 0.5 && c.transmittance > 0.5 && c.transmittance < 1.0, "{c:?}");
        // Near the eye point the tangent plane and the curved glass differ
        // by the sagitta, d²/(2R) = 1.3 mm at 0.1 m: coordinates survive the
        // round trip to that order. (Far out they do not: glass coordinates
        // are the tangent plane's, the view point is on the curved glass.)
        for offset in [Vec2::new(0.1, 0.0), Vec2::new(-0.07, 0.07), Vec2::new(0.0, -0.1)] {
            let uv = settings.eye_on_glass_m + offset;
            let v = g.point_in_view(uv);
            let back = g.glass_coords(DVec3::new(v.x as f64, v.y as f64, -v.z as f64));
            assert!((back - uv).length() < 4e-3, "{uv} came back as {back}");
        }
        assert!(g.crossing(DVec3::new(0.0, 0.0, -1.0)).is_none(), "behind the eye");
    }
}
