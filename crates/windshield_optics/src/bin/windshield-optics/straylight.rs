//! `windshield-optics straylight`: the glass's glare as glare is measured
//! for eyes and lenses (van den Berg's straylight parameter), with the
//! observer's own: per angle, the azimuthally averaged PSF in sr⁻¹ of the
//! glass, of the observer and of both, s = θ²·PSF, and the fraction of the
//! light the glass scatters.

use crate::{UserError, psf::load_mask};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use windshield_optics::straylight::{Eye, PsfGrid, straylight_parameter};
use windshield_optics::{HELIUM_D_M, Method, Propagation, Propagator, masks};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum Observer {
    /// The glass alone.
    None,
    /// A human eye (CIE 146:2002, --age, --pigmentation).
    Eye,
    /// A camera: its lens's own straylight is not modelled (no term).
    Camera,
}

#[derive(Args)]
pub struct StraylightArgs {
    /// Mask: .npy or .png as for `psf`, its own aperture (its PSF then holds all the light); default: the built-in streaked 6 mm patch, whose PSF holds the fraction its pupil passes.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Mask sample pitch in micrometres (required with --mask).
    #[arg(long, allow_negative_numbers = true)]
    pitch_um: Option<f64>,
    /// Samples per side of the built-in mask (2-16384); more reach wider angles (±λN/(2·6 mm)).
    #[arg(long, default_value_t = 1024)]
    n: usize,
    /// Wavelength in nanometres.
    #[arg(long, default_value_t = HELIUM_D_M * 1e9, allow_negative_numbers = true)]
    wavelength_nm: f64,
    #[arg(long, value_enum, default_value_t = Observer::Eye)]
    observer: Observer,
    /// The eye's age, years (1-100).
    #[arg(long, default_value_t = 25.0, allow_negative_numbers = true)]
    age: f64,
    /// The eye's pigmentation (0 very dark, 0.5 brown, 1 blue-green, 1.2 very light).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pigmentation: f64,
    /// Angles from the source, degrees, comma-separated (each 0.1-100).
    #[arg(long, default_value = "0.5,1,2,5,10")]
    angles_deg: String,
    /// The built-in glass's multi-scale far field out to this half-width,
    /// degrees (0.05-20), on an N x N grid (as `psf --reach-deg`, the pupil's
    /// own diffraction kept), instead of one N x N window.
    #[arg(long, allow_negative_numbers = true)]
    reach_deg: Option<f64>,
}

pub fn run(a: StraylightArgs) -> Result<String, UserError> {
    let angles: Vec<f64> = a
        .angles_deg
        .split(',')
        .map(|t| match t.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && (0.1..=100.0).contains(&v) => Ok(v),
            _ => Err(UserError(format!(
                "--angles-deg = {} is invalid: must be comma-separated angles between 0.1 and 100 degrees",
                a.angles_deg
            ))),
        })
        .collect::<Result<_, _>>()?;
    let eye = match a.observer {
        Observer::Eye => {
            Some(Eye::try_new(a.age, a.pigmentation).map_err(|e| UserError(format!("--age / --pigmentation: {e}")))?)
        }
        _ => None,
    };
    if !(a.wavelength_nm.is_finite() && a.wavelength_nm > 0.0) {
        return Err(UserError(format!("--wavelength-nm = {} is invalid: must be finite and > 0", a.wavelength_nm)));
    }
    let (intensity, n, angular_pitch_rad, passed, source, core_rad) = match a.reach_deg {
        Some(reach) => multiscale_grid(&a, reach)?,
        None => single_window_grid(&a)?,
    };
    let grid = PsfGrid { intensity: &intensity, n, angular_pitch_rad, passed_fraction: passed };
    let reach_deg = ((n / 2 - 1) as f64 * grid.angular_pitch_rad).to_degrees();
    let rows: Vec<_> = angles
        .iter()
        .map(|&deg| {
            let theta = deg.to_radians();
            // Annuli ±10 % of the angle wide (at least two samples).
            let half = (0.1 * theta).max(grid.angular_pitch_rad);
            let glass = grid.azimuthal_sr(theta, half)?;
            let observer = eye.map(|e| e.psf_sr(deg)).transpose()?;
            let both = match (glass, observer) {
                (Some(g), Some(o)) => Some(g + o),
                (Some(g), None) => Some(g),
                (None, _) => None, // beyond the glass PSF's reach: unknown
            };
            let s = |v: Option<f64>| v.map(|v| straylight_parameter(deg, v));
            Ok(json!({
                "angle_deg": deg,
                "glass_psf_sr": glass, "observer_psf_sr": observer, "total_psf_sr": both,
                "glass_s": s(glass), "observer_s": s(observer), "total_s": s(both),
                "log_s_total": s(both).map(f64::log10),
            }))
        })
        .collect::<Result<_, windshield_optics::OpticsError>>()?;
    Ok(json!({
        "mask": source,
        "n": n,
        "observer": format!("{:?}", a.observer).to_lowercase(),
        "age_years": eye.map(|e| e.age_years),
        "pigmentation": eye.map(|e| e.pigmentation),
        "normalisation": "PSF in sr^-1, integrating over the sphere to the fraction of the light that passes the glass patch; s = theta_deg^2 * PSF",
        "glass_reach_deg": reach_deg,
        "glass_passed_fraction": passed,
        "glass_scattered_fraction": grid.scattered_fraction(core_rad)?,
        "angles": rows,
    })
    .to_string())
}

/// A far-field grid, its side, pitch, passed fraction, what it is of, and
/// the core's half-width (radians) that the scattered fraction leaves out.
type Grid = (Vec<f64>, usize, f64, f64, String, f64);

/// One N×N far-field window of the mask (or the built-in patch).
fn single_window_grid(a: &StraylightArgs) -> Result<Grid, UserError> {
    let (mask, source) = load_mask(a.mask.as_ref(), a.pitch_um, a.n)?;
    let n = mask.grid().n();
    // The far field: an eye or camera focused at infinity (distance only
    // scales the observation plane; angles are what count).
    let psf = Propagator::<f64>::new(n)?.psf(
        &mask,
        Propagation::try_new(a.wavelength_nm * 1e-9, 1.0)?,
        Method::Fraunhofer,
    )?;
    let pupil = masks::disc(n, n as f64, 4);
    let pupil_energy: f64 = pupil.iter().map(|p| p * p).sum::<f64>() * mask.grid().pitch_m().powi(2);
    let passed = if a.mask.is_some() || pupil_energy <= 0.0 { 1.0 } else { (mask.energy() / pupil_energy).min(1.0) };
    // Scattered: everything beyond the diffraction core of the pupil (2.5 λ/D).
    let core_rad = 2.5 * a.wavelength_nm * 1e-9 / (n as f64 * mask.grid().pitch_m());
    let pitch = psf.angular_pitch_rad();
    Ok((psf.intensity, n, pitch, passed, source, core_rad))
}

/// The built-in glass's multi-scale far field, the pupil's diffraction
/// kept, the core's light put back at the centre sample.
fn multiscale_grid(a: &StraylightArgs, reach_deg: f64) -> Result<Grid, UserError> {
    use windshield_optics::multiscale::{MultiScale, multiscale_psf};
    if a.mask.is_some() {
        return Err(UserError("--reach-deg resamples the glass: it needs the built-in mask, not --mask".into()));
    }
    let ms = MultiScale {
        core_n: (a.n / 2).max(32),
        out_n: a.n,
        reach_rad: reach_deg.to_radians(),
        wavelength_m: a.wavelength_nm * 1e-9,
        pupil_diffraction: true,
        ..MultiScale::DEFAULT
    };
    let glass = windshield_optics::wiper::WiperSystem::night_after_rain(windshield_optics::masks::BUILT_IN_GLASS_SEED);
    let g = multiscale_psf(&glass, glass.default_patch_center_m(), &ms)
        .map_err(|e| UserError(format!("--reach-deg / --n / --wavelength-nm: {e}")))?;
    let mut intensity = g.psf_sr.clone();
    let c = (g.n / 2) * g.n + g.n / 2;
    intensity[c] = g.core_fraction / (g.angular_pitch_rad * g.angular_pitch_rad);
    // The core is the centre sample: the scattered light is all the rest.
    let core_rad = 0.5 * g.angular_pitch_rad;
    Ok((intensity, g.n, g.angular_pitch_rad, g.transmitted_fraction, "built-in (multi-scale)".into(), core_rad))
}
