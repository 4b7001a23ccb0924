//! `windshield-optics bench`: times one stage, or a whole source, in memory.
//!
//! `--what psf`: mask → intensity of the built-in mask (the transform
//! alone), held as an amplitude mask or, with `--mask complex`, as a
//! complex field. `--what patch`: the micro patch of the built-in glass, the
//! residue's transmittance evaluated from the wiper state. `--what
//! pipeline`: what one source's glare costs the plugin on the CPU at a
//! preset: the multi-scale far field (its patch and streak rows sampled,
//! transformed and merged), in colour rescaled per wavelength, seen along
//! an oblique ray, and baked into its Rgba16Float texture with the mip chain.

use crate::bake::Preset;
use crate::psf::{MethodArg, Precision};
use crate::source_cost::drawn_source;
use crate::{UserError, with_threads};
use clap::{Args, ValueEnum};
use serde_json::{Value, json};
use std::time::Instant;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::spectral::{Band, SourceSpectrum};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::PatchSampling;
use windshield_optics::{
    AmplitudeMask, Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Psf, Real, fresnel_limit_m, masks,
};

/// Pupil (patch side) of the `patch` stage, metres: the eye's 6 mm.
const PATCH_SIZE_M: f64 = 6e-3;

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum What {
    /// Mask → intensity (chirp, FFT, |·|²) of the built-in mask.
    Psf,
    /// The micro patch (6 mm, n² samples) of the built-in glass.
    Patch,
    /// One source as the plugin pays it: multi-scale PSF, oblique view, texture.
    Pipeline,
}

/// How the `psf` stage holds the built-in mask, which has no phase.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MaskKind {
    /// One real sample a point (`AmplitudeMask`): the row pass reads half the bytes.
    Amplitude,
    /// One complex sample a point (`Field`), as a mask with a phase film is held.
    Complex,
}

impl MaskKind {
    fn name(self) -> &'static str {
        match self {
            MaskKind::Amplitude => "amplitude",
            MaskKind::Complex => "complex",
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum PipelinePreset {
    /// `Windshield::INTERACTIVE` (monochrome).
    Interactive,
    /// `Windshield::REFERENCE`'s optics (512², focused observer), monochrome.
    Reference,
    /// `Windshield::ADAS_CAMERA`'s optics (3 mm aperture at 5 cm).
    AdasCamera,
}

#[derive(Args)]
pub struct BenchArgs {
    /// What to time.
    #[arg(long, value_enum, default_value_t = What::Psf)]
    what: What,
    /// Samples per side (psf: 2-16384, default 1024, huygens at most 256; patch: 2-8192, default 512;
    /// pipeline: the preset's grid unless given, a power of two 64-2048).
    #[arg(long)]
    n: Option<usize>,
    /// psf only.
    #[arg(long, value_enum, default_value_t = MethodArg::Fresnel)]
    method: MethodArg,
    /// psf only: how the mask is held (the same PSF either way).
    #[arg(long, value_enum, default_value_t = MaskKind::Amplitude)]
    mask: MaskKind,
    /// psf: the transform's precision; patch: the samples' storage (computed in f64 either way;
    /// f32 is what an f32 transform reads).
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    precision: Precision,
    /// pipeline only: the plugin's preset.
    #[arg(long, value_enum, default_value_t = PipelinePreset::Interactive)]
    preset: PipelinePreset,
    /// pipeline only: the source ray's incidence on the glass, degrees (0-85; 60 is straight ahead
    /// through the default windshield's 60° rake).
    #[arg(long, default_value_t = 60.0)]
    incidence_deg: f64,
    /// pipeline only: wavelengths over 380-780 nm (1-64; 1: monochrome at the helium d-line, 8: the
    /// balanced preset's colour), a halogen headlight's spectrum.
    #[arg(long, default_value_t = 1)]
    spectral_samples: usize,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed repetitions (1-10000), after one untimed warm-up.
    #[arg(long, default_value_t = 20)]
    repeat: usize,
}

/// Distance used: 0.7 m (windshield to eye), or the sampling limit of the
/// built-in mask where that is farther (small N has a coarse pitch).
fn distance_m(mask: &Field<f64>) -> f64 {
    0.7f64.max(fresnel_limit_m(mask, HELIUM_D_M))
}

/// Times `f` `repeat` times after one untimed call.
fn time(repeat: usize, mut f: impl FnMut() -> Result<(), UserError>) -> Result<Vec<f64>, UserError> {
    f()?;
    let mut times = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(times)
}

fn time_psf<T: Real>(mask: &Field<f64>, kind: MaskKind, method: Method, repeat: usize) -> Result<Vec<f64>, UserError> {
    let prop = Propagation::try_new(HELIUM_D_M, distance_m(mask))?;
    let mask = mask.cast::<T>();
    let mut propagator = Propagator::<T>::new(mask.grid().n())?;
    let mut out = Psf::empty(mask.grid().n());
    if kind == MaskKind::Amplitude {
        let real = AmplitudeMask::from_real_field(&mask).expect("the built-in mask has no phase");
        return time(repeat, || {
            propagator.amplitude_psf_into(&real, prop, method, &mut out)?;
            Ok(())
        });
    }
    time(repeat, || {
        propagator.psf_into(&mask, prop, method, &mut out)?;
        Ok(())
    })
}

fn psf(a: &BenchArgs) -> Result<(Vec<f64>, Value), UserError> {
    let n = a.n.unwrap_or(1024);
    let method: Method = a.method.into();
    if method == Method::Huygens && n > 256 {
        return Err(UserError(format!("--n = {n} is invalid for --method huygens: must be <= 256")));
    }
    let grid = Grid::try_new(n, 1.0).map_err(|e| UserError(format!("--n: {e}")))?;
    let (amp, pitch) = masks::default_patch(grid.n());
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch)?, &amp)?;
    let times = with_threads(a.threads, || match a.precision {
        Precision::F32 => time_psf::<f32>(&mask, a.mask, method, a.repeat),
        Precision::F64 => time_psf::<f64>(&mask, a.mask, method, a.repeat),
    })??;
    let info = json!({
        "n": n,
        "method": method.name(),
        "mask": a.mask.name(),
        "precision": a.precision.name(),
        "distance_m": distance_m(&mask),
    });
    Ok((times, info))
}

fn patch(a: &BenchArgs) -> Result<(Vec<f64>, Value), UserError> {
    let n = a.n.unwrap_or(512);
    if !(2..=8192).contains(&n) {
        return Err(UserError(format!("--n = {n} is invalid for --what patch: must be between 2 and 8192")));
    }
    let glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    let times = with_threads(a.threads, || match a.precision {
        Precision::F32 => time_patch::<f32>(&glass, n, a.repeat),
        Precision::F64 => time_patch::<f64>(&glass, n, a.repeat),
    })??;
    let info = json!({
        "n": n,
        "precision": a.precision.name(),
        "patch_size_m": PATCH_SIZE_M,
        "center_m": glass.default_patch_center_m(),
        "seed": masks::BUILT_IN_GLASS_SEED,
    });
    Ok((times, info))
}

/// The built-in glass's micro patch stored as `T`.
fn time_patch<T: Real>(glass: &WiperSystem, n: usize, repeat: usize) -> Result<Vec<f64>, UserError> {
    let center = glass.default_patch_center_m();
    // One buffer for every repetition, as the PSF's own output is reused
    // (what a plugin that keeps a source's patch buffer pays).
    let mut out = Field::<T>::zeros(Grid::try_new(n, PATCH_SIZE_M / n as f64)?);
    time(repeat, || {
        glass.micro_patch_into(center, PATCH_SIZE_M, n, None, HELIUM_D_M, PatchSampling::Tent, &mut out)?;
        Ok(())
    })
}

fn pipeline(a: &BenchArgs) -> Result<(Vec<f64>, Value), UserError> {
    let name = match a.preset {
        PipelinePreset::Interactive => "interactive",
        PipelinePreset::Reference => "reference",
        PipelinePreset::AdasCamera => "adas_camera",
    };
    let preset = Preset::named(name).expect("built-in preset");
    let mut ms = preset.multiscale(HELIUM_D_M);
    if let Some(n) = a.n {
        if !(64..=2048).contains(&n) || !n.is_power_of_two() {
            return Err(UserError(format!(
                "--n = {n} is invalid for --what pipeline: must be a power of two between 64 and 2048"
            )));
        }
        ms.out_n = n;
        ms.core_n = (n / 2).max(32);
    }
    if !(0.0..=85.0).contains(&a.incidence_deg) {
        return Err(UserError(format!(
            "--incidence-deg = {} is invalid: must be between 0 and 85 degrees",
            a.incidence_deg
        )));
    }
    if !(1..=64).contains(&a.spectral_samples) {
        return Err(UserError(format!(
            "--spectral-samples = {} is invalid: must be between 1 and 64",
            a.spectral_samples
        )));
    }
    let band = (a.spectral_samples > 1).then(|| Band::try_new(380e-9, 780e-9, a.spectral_samples)).transpose()?;
    let source = SourceSpectrum::IlluminantA;
    let colour = band.as_ref().map(|b| (b, &source));
    let glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    let center = glass.default_patch_center_m();
    let view = ObliqueView { incidence_rad: a.incidence_deg.to_radians(), azimuth_rad: 0.0 };
    let (mut ffts, mut texture_bytes) = (0, 0);
    let times = with_threads(a.threads, || {
        time(a.repeat, || {
            let source = std::hint::black_box(drawn_source(&glass, center, &ms, view, colour)?);
            (ffts, texture_bytes) = (source.ffts, source.texture.len());
            Ok(())
        })
    })??;
    let info = json!({
        "n": ms.out_n, "preset": name, "core_n": ms.core_n, "reach_rad": ms.reach_rad,
        "incidence_deg": a.incidence_deg, "spectral_samples": a.spectral_samples, "ffts": ffts, "texture_bytes": texture_bytes, "seed": masks::BUILT_IN_GLASS_SEED,
    });
    Ok((times, info))
}

pub fn run(a: BenchArgs) -> Result<String, UserError> {
    if !(1..=10000).contains(&a.repeat) {
        return Err(UserError(format!("--repeat = {} is invalid: must be between 1 and 10000", a.repeat)));
    }
    let (mut times, mut info) = match a.what {
        What::Psf => psf(&a)?,
        What::Patch => patch(&a)?,
        What::Pipeline => pipeline(&a)?,
    };
    times.sort_by(f64::total_cmp);
    let median = if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    let what = match a.what {
        What::Psf => "psf",
        What::Patch => "patch",
        What::Pipeline => "pipeline",
    };
    let fields = info.as_object_mut().expect("an object");
    fields.insert("what".into(), what.into());
    fields.insert("threads".into(), (if a.threads == 0 { rayon::current_num_threads() } else { a.threads }).into());
    fields.insert("repeat".into(), a.repeat.into());
    fields.insert("median_seconds".into(), median.into());
    fields.insert("min_seconds".into(), times[0].into());
    Ok(Value::Object(fields.clone()).to_string())
}
