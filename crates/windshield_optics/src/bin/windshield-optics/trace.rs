//! `windshield-optics trace`: one ray from the eye through the windshield.

use crate::UserError;
use clap::{Args, ValueEnum};
use glam::DVec3;
use serde_json::json;
use windshield_optics::glass::{Air, GlassIndex, Surface, Windshield};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum Shape {
    /// Flat glass raked 60° back, 0.7 m ahead.
    Flat,
    /// The same, curved as a sphere (--radius-m).
    Curved,
}

#[derive(Args)]
pub struct TraceArgs {
    #[arg(long, value_enum, default_value_t = Shape::Curved)]
    shape: Shape,
    /// Inner radius of the curved glass, metres (0.3-1000).
    #[arg(long, default_value_t = 4.0)]
    radius_m: f64,
    /// Glass thickness, millimetres (0.5-20).
    #[arg(long, default_value_t = 5.0)]
    thickness_mm: f64,
    /// Constant glass index (1-3) instead of soda-lime dispersion.
    #[arg(long)]
    glass_index: Option<f64>,
    /// Ray direction from the eye, X,Y,Z (x right, y up, z forward).
    #[arg(long, default_value = "0,0,1", allow_hyphen_values = true)]
    direction: String,
    #[arg(long, default_value_t = 587.5618)]
    wavelength_nm: f64,
    #[arg(long, default_value_t = 15.0, allow_negative_numbers = true)]
    temperature_c: f64,
    #[arg(long, default_value_t = 101_325.0)]
    pressure_pa: f64,
    /// Partial pressure of water vapour, Pa (0-10000).
    #[arg(long, default_value_t = 0.0)]
    water_vapour_pa: f64,
}

pub fn run(a: TraceArgs) -> Result<String, UserError> {
    let bad = || {
        UserError(format!(
            "--direction = {} is invalid: must be X,Y,Z, three finite numbers, not all zero",
            a.direction
        ))
    };
    let v: Vec<f64> =
        a.direction.split(',').map(|t| t.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_, _>>()?;
    let [x, y, z] = v[..] else { return Err(bad()) };
    let mut shield = Windshield::flat_raked();
    if a.shape == Shape::Curved {
        shield = Windshield::curved_raked();
        if let Surface::Sphere { center_m, radius_m } = shield.inner {
            let normal = (shield.center_m - center_m) / radius_m;
            shield.inner = Surface::Sphere { center_m: shield.center_m - a.radius_m * normal, radius_m: a.radius_m };
        }
    }
    shield.thickness_m = a.thickness_mm * 1e-3;
    if let Some(n) = a.glass_index {
        shield.glass = GlassIndex::Constant(n);
    }
    let shield = shield.validate()?;
    let air = Air { temperature_c: a.temperature_c, pressure_pa: a.pressure_pa, water_vapour_pa: a.water_vapour_pa };
    if !(a.wavelength_nm.is_finite() && a.wavelength_nm > 0.0) {
        return Err(UserError(format!("--wavelength-nm = {} is invalid: must be finite and > 0", a.wavelength_nm)));
    }
    let result = shield.trace(DVec3::new(x, y, z), a.wavelength_nm * 1e-9, &air)?;
    let deg = f64::to_degrees;
    Ok(match result {
        Err(blocked) => json!({"status": format!("{blocked:?}")}),
        Ok(t) => json!({
            "status": "Transmitted",
            "inner_hit_m": t.inner_hit_m.to_array(), "outer_hit_m": t.outer_hit_m.to_array(),
            "exit_direction": t.exit_direction.to_array(),
            "inner_incidence_deg": deg(t.inner_incidence_rad), "inner_refraction_deg": deg(t.inner_refraction_rad),
            "outer_internal_deg": deg(t.outer_internal_rad), "outer_incidence_deg": deg(t.outer_incidence_rad),
            "inner_transmittance": t.inner_transmittance, "outer_transmittance": t.outer_transmittance,
            "transmittance": t.transmittance(), "lateral_shift_m": t.lateral_shift_m, "glass_path_m": t.glass_path_m,
            "glass_index": t.indices.0, "air_index": t.indices.1,
        }),
    }
    .to_string())
}
