//! `windshield-optics psf`: the PSF of a mask file (or the built-in mask).

use crate::{UserError, files, with_threads};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten};
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, spectral_psf};
use windshield_optics::{
    AmplitudeMask, Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Real, fresnel_limit_m, masks,
};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum MethodArg {
    Fresnel,
    Fraunhofer,
    Huygens,
    AngularSpectrum,
    Auto,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Fresnel => Method::Fresnel,
            MethodArg::Fraunhofer => Method::Fraunhofer,
            MethodArg::Huygens => Method::Huygens,
            MethodArg::AngularSpectrum => Method::AngularSpectrum,
            MethodArg::Auto => Method::Auto,
        }
    }
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// Name used in reports: `"f32"` or `"f64"` (as `Real::NAME`).
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F64 => "f64",
        }
    }
}

#[derive(Args)]
pub struct PsfArgs {
    /// Mask: .npy (2-D float32/float64 amplitude in [0, 1], or complex64/complex128) or .png (8/16-bit grey). Default: a built-in streaked 6 mm patch.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Mask sample pitch in micrometres (required with --mask; the built-in mask is 6 mm / N).
    #[arg(long, allow_negative_numbers = true)]
    pitch_um: Option<f64>,
    /// Samples per side of the built-in mask (2-16384).
    #[arg(long, default_value_t = 512)]
    n: usize,
    /// Wavelength in nanometres.
    #[arg(long, default_value_t = HELIUM_D_M * 1e9, allow_negative_numbers = true)]
    wavelength_nm: f64,
    /// Distance from the mask to the observation plane, metres.
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true)]
    distance_m: f64,
    #[arg(long, value_enum, default_value_t = MethodArg::Fresnel)]
    method: MethodArg,
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    precision: Precision,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Output: .npy (intensity, W/m² for a 1 W/m² plane wave; H×W×3 linear Rec.709 with --spectrum), .exr (float) or .png (log-scaled, 6 decades).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Spectral PSF over START_NM:END_NM:COUNT (e.g. 380:780:41), weighted by --illuminant, output RGB.
    #[arg(long)]
    spectrum: Option<String>,
    /// Source spectrum: a (CIE illuminant A, halogen), led (phosphor white), equal, or a CSV file of nm,power rows.
    #[arg(long, default_value = "a")]
    illuminant: String,
    #[arg(long, value_enum, default_value_t = SpectralArg::PerWavelength)]
    spectral_method: SpectralArg,
    /// Angle between the line of sight and the glass normal, degrees (0-89): foreshortens the patch.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    incidence_deg: f64,
    /// Direction of the plane of incidence in the patch, degrees from +x.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    tilt_axis_deg: f64,
    /// Multi-scale far field out to this half-width, degrees (0.05-20): the
    /// built-in glass's glare (the residue's light, core left out) in sr^-1
    /// on an N x N grid, from a whole-pupil level at N/2 and rows along the
    /// streaks. Needs the built-in mask and --method fraunhofer.
    #[arg(long, allow_negative_numbers = true)]
    reach_deg: Option<f64>,
    /// With --reach-deg: take each band of angles from the glass its light
    /// leaves, this far in front of the pupil (the focused observer), metres;
    /// 0 takes every angle from the pupil's footprint.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    observer_distance_m: f64,
    /// With --reach-deg: keep the clean pupil's own diffraction (its Airy
    /// pattern) in the glare.
    #[arg(long)]
    pupil_diffraction: bool,
}

/// `--reach-deg`: the multi-scale glare of the built-in glass.
fn run_multiscale(a: &PsfArgs, reach_deg: f64, wavelength_m: f64) -> Result<String, UserError> {
    use windshield_optics::multiscale::{MultiScale, multiscale_psf};
    if a.mask.is_some() {
        return Err(UserError(
            "--reach-deg resamples the glass at several pitches: it needs the built-in mask, not --mask".into(),
        ));
    }
    if a.method != MethodArg::Fraunhofer {
        return Err(UserError("--reach-deg is a far-field PSF: use --method fraunhofer".into()));
    }
    let n = a.n;
    let ms = MultiScale {
        core_n: (n / 2).max(32),
        out_n: n,
        reach_rad: reach_deg.to_radians(),
        wavelength_m,
        observer_distance_m: a.observer_distance_m,
        pupil_diffraction: a.pupil_diffraction,
        ..MultiScale::DEFAULT
    };
    let glass = windshield_optics::wiper::WiperSystem::night_after_rain(windshield_optics::masks::BUILT_IN_GLASS_SEED);
    let start = Instant::now();
    let grid = with_threads(a.threads, || multiscale_psf(&glass, glass.default_patch_center_m(), &ms))?
        .map_err(|e| UserError(format!("--reach-deg / --n / --observer-distance-m: {e}")))?;
    let seconds = start.elapsed().as_secs_f64();
    if let Some(out) = &a.out {
        files::write_scalar_image(out, n, n, &grid.psf_sr, a.precision == Precision::F64, true)?;
    }
    Ok(json!({
        "n": n, "mask": "built-in", "method": "multi-scale far field", "reach_deg": reach_deg,
        "angular_pitch_rad": grid.angular_pitch_rad, "wavelength_m": wavelength_m,
        "observer_distance_m": a.observer_distance_m, "pupil_diffraction": a.pupil_diffraction,
        "core_n": ms.core_n, "line_rows": ms.line_rows, "samples": grid.samples, "ffts": grid.ffts,
        "transmitted_fraction": grid.transmitted_fraction, "core_fraction": grid.core_fraction,
        "glare_fraction": grid.glare_fraction(), "units": "sr^-1 of the incident light, core excluded",
        "seconds": seconds, "out": a.out.as_ref().map(|p| p.display().to_string()),
    })
    .to_string())
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum SpectralArg {
    PerWavelength,
    Rescale,
}

fn parse_band(s: &str) -> Result<Band, UserError> {
    let bad = || UserError(format!("--spectrum = {s} is invalid: must be START_NM:END_NM:COUNT, e.g. 380:780:41"));
    let parts: Vec<&str> = s.split(':').collect();
    let [a, b, c] = parts[..] else { return Err(bad()) };
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    let c: usize = c.trim().parse().map_err(|_| bad())?;
    Band::try_new(a * 1e-9, b * 1e-9, c).map_err(|e| UserError(format!("--spectrum: {e}")))
}

fn parse_illuminant(s: &str) -> Result<SourceSpectrum, UserError> {
    match s {
        "a" | "A" => Ok(SourceSpectrum::IlluminantA),
        "led" => Ok(SourceSpectrum::WhiteLed),
        "equal" => Ok(SourceSpectrum::EqualEnergy),
        path => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| UserError(format!("--illuminant {path}: cannot read ({e}); or use a, led, equal")))?;
            windshield_optics::io::parse_spectrum_csv(&text, path).map_err(|e| UserError(format!("--illuminant {e}")))
        }
    }
}

/// The mask as a validated complex transmittance in f64, and its source.
pub fn load_mask(path: Option<&PathBuf>, pitch_um: Option<f64>, n: usize) -> Result<(Field<f64>, String), UserError> {
    match path {
        Some(p) => {
            let pitch_um = pitch_um.ok_or_else(|| {
                UserError(
                    "--pitch-um is required with --mask: the mask's sample pitch in micrometres, finite and > 0".into(),
                )
            })?;
            let pitch_m = positive_flag("--pitch-um", pitch_um)? * 1e-6;
            let (side, data) = files::read_mask(p)?;
            let grid = Grid::try_new(side, pitch_m).map_err(|e| UserError(format!("--mask {}: {e}", p.display())))?;
            let field =
                Field::try_transmittance(grid, data).map_err(|e| UserError(format!("--mask {}: {e}", p.display())))?;
            Ok((field, p.display().to_string()))
        }
        None => {
            let grid = Grid::try_new(n, 1.0).map_err(|e| UserError(format!("--n: {e}")))?;
            let (amp, default_pitch) = masks::default_patch(grid.n());
            let pitch_m = match pitch_um {
                Some(p) => positive_flag("--pitch-um", p)? * 1e-6,
                None => default_pitch,
            };
            let grid = Grid::try_new(n, pitch_m)?;
            Ok((Field::try_from_amplitude(grid, &amp)?, "built-in".into()))
        }
    }
}

/// Checks a flag is finite and > 0, naming it as the user typed it.
pub fn positive_flag(name: &str, v: f64) -> Result<f64, UserError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(UserError(format!("{name} = {v} is invalid: must be finite and > 0")))
    }
}

/// Intensity in f64 (whatever precision computed it) and compute seconds.
pub fn compute<T: Real>(
    mask: &Field<f64>,
    prop: Propagation,
    method: Method,
) -> Result<(windshield_optics::Psf<f64>, f64), UserError> {
    let mask_t = mask.cast::<T>();
    let mut propagator = Propagator::<T>::new(mask.grid().n())?;
    // A mask with no phase (the built-in one, a grey image) is read as real
    // samples, half the bytes; the PSF is the same.
    let amplitude = AmplitudeMask::from_real_field(&mask_t);
    let start = Instant::now();
    let psf = match &amplitude {
        Some(real) => {
            let mut out = windshield_optics::Psf::empty(mask.grid().n());
            propagator.amplitude_psf_into(real, prop, method, &mut out)?;
            out
        }
        None => propagator.psf(&mask_t, prop, method)?,
    };
    let seconds = start.elapsed().as_secs_f64();
    let intensity = psf.intensity.iter().map(|v| v.as_f64()).collect();
    Ok((
        windshield_optics::Psf {
            grid: psf.grid,
            wavelength_m: psf.wavelength_m,
            distance_m: psf.distance_m,
            method: psf.method,
            intensity,
        },
        seconds,
    ))
}

pub fn run(a: PsfArgs) -> Result<String, UserError> {
    if let Some(out) = &a.out {
        files::check_out(out, &["npy", "exr", "png"])?;
    }
    let wavelength_m = positive_flag("--wavelength-nm", a.wavelength_nm)? * 1e-9;
    if let Some(reach) = a.reach_deg {
        return run_multiscale(&a, reach, wavelength_m);
    }
    let distance_m = positive_flag("--distance-m", a.distance_m)?;
    let prop = Propagation::try_new(wavelength_m, distance_m)?;
    let (mask, source) = load_mask(a.mask.as_ref(), a.pitch_um, a.n)?;
    let view = ObliqueView { incidence_rad: a.incidence_deg.to_radians(), azimuth_rad: a.tilt_axis_deg.to_radians() };
    let view = view.validate().map_err(|_| {
        UserError(format!("--incidence-deg = {} / --tilt-axis-deg = {} are invalid: incidence must be between 0 and 89 degrees, the axis finite", a.incidence_deg, a.tilt_axis_deg))
    })?;
    let mask = foreshorten(&mask, view)?;
    let method: Method = a.method.into();
    let n = mask.grid().n();
    if method == Method::Huygens && n > 256 {
        return Err(UserError(format!(
            "--method huygens is O(N^4): N = {n} is too large, use N <= 256 (or --method fresnel)"
        )));
    }
    let precision = a.precision.name();
    if let Some(spec) = &a.spectrum {
        let band = parse_band(spec)?;
        let illuminant = parse_illuminant(&a.illuminant)?;
        let strategy = match a.spectral_method {
            SpectralArg::PerWavelength => SpectralMethod::PerWavelength,
            SpectralArg::Rescale => SpectralMethod::Rescale,
        };
        if !matches!(method, Method::Fresnel | Method::Fraunhofer) {
            return Err(UserError("--spectrum needs --method fresnel or fraunhofer".into()));
        }
        let start = Instant::now();
        let s = with_threads(a.threads, || match a.precision {
            Precision::F32 => spectral_psf(&mask.cast::<f32>(), distance_m, &band, &illuminant, method, strategy),
            Precision::F64 => spectral_psf(&mask, distance_m, &band, &illuminant, method, strategy),
        })??;
        let seconds = start.elapsed().as_secs_f64();
        if let Some(out) = &a.out {
            files::write_rgb_image(out, n, &s.rgb(), a.precision == Precision::F64)?;
        }
        return Ok(json!({
            "n": n, "mask": source, "method": method.name(), "precision": precision, "threads": a.threads,
            "spectrum": {"start_m": band.samples()[0].0, "count": band.samples().len(), "illuminant": a.illuminant,
                         "spectral_method": match strategy { SpectralMethod::PerWavelength => "per-wavelength", SpectralMethod::Rescale => "rescale" }},
            "pitch_in_m": mask.grid().pitch_m(), "pitch_out_m": s.grid.pitch_m(), "distance_m": distance_m,
            "angular_pitch_rad": s.grid.pitch_m() / distance_m,
            "units": "linear Rec.709 RGB from CIE 1931 XYZ, the source normalised to Y = 1: sum of Y x pitch_out_m^2 is the fraction of the light the mask passes",
            "incidence_deg": a.incidence_deg, "energy_in": mask.energy(), "total_xyz": s.total_xyz(),
            "seconds": seconds, "out": a.out.as_ref().map(|p| p.display().to_string()),
        })
        .to_string());
    }
    let (psf, seconds) = with_threads(a.threads, || match a.precision {
        Precision::F32 => compute::<f32>(&mask, prop, method),
        Precision::F64 => compute::<f64>(&mask, prop, method),
    })??;
    if let Some(out) = &a.out {
        files::write_scalar_image(out, n, n, &psf.intensity, a.precision == Precision::F64, true)?;
    }
    Ok(json!({
        "n": n,
        "mask": source,
        "method": psf.method.name(),
        "precision": precision,
        "threads": a.threads,
        "pitch_in_m": mask.grid().pitch_m(),
        "pitch_out_m": psf.grid.pitch_m(),
        "angular_pitch_rad": psf.angular_pitch_rad(),
        "wavelength_m": wavelength_m,
        "distance_m": distance_m,
        "incidence_deg": a.incidence_deg,
        "fresnel_limit_m": fresnel_limit_m(&mask, wavelength_m),
        "energy_in": mask.energy(),
        "energy_out": psf.energy(),
        "peak": psf.peak(),
        "seconds": seconds,
        "out": a.out.as_ref().map(|p| p.display().to_string()),
    })
    .to_string())
}
