//! `windshield-optics mask`: the residue the wipers leave, as a
//! windshield-wide texture or as a micro patch at any resolution.

use crate::{UserError, files};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use windshield_optics::wiper::texture::ResidueTexture;
use windshield_optics::wiper::{WiperMode, WiperSystem};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum Wipers {
    Driver,
    Both,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum Arrangement {
    Tandem,
    Opposed,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum ModeArg {
    Low,
    High,
    Intermittent,
}

#[derive(Args)]
pub struct MaskArgs {
    #[arg(long, value_enum, default_value_t = Wipers::Both)]
    wipers: Wipers,
    #[arg(long, value_enum, default_value_t = Arrangement::Tandem)]
    arrangement: Arrangement,
    #[arg(long, value_enum, default_value_t = ModeArg::Low)]
    mode: ModeArg,
    /// Pause of the intermittent mode, seconds (1-30).
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pause_s: f64,
    /// Seconds of wiping simulated (0-36000).
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    seconds: f64,
    /// Glass wetness during the run, 0 (dry) to 1 (wet).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    wetness: f64,
    /// Residue seed. The default, 24301, is the built-in glass that `psf`'s
    /// built-in patch comes from (`--patch 350,450,6` is that patch, without
    /// its pupil).
    #[arg(long, default_value_t = windshield_optics::masks::BUILT_IN_GLASS_SEED)]
    seed: u64,
    /// Texture size WxH (each 2-8192).
    #[arg(long, default_value = "1024x512")]
    size: String,
    /// A micro patch instead of the texture: X_MM,Y_MM,SIZE_MM (glass position from the bottom-left corner, and side).
    #[arg(long)]
    patch: Option<String>,
    /// Samples per side of the micro patch (2-16384).
    #[arg(long, default_value_t = 512)]
    samples: usize,
    /// Output: .png (16-bit amplitude) or .npy (float32 amplitude; a patch as complex128 ready for `psf --mask`).
    #[arg(long)]
    out: PathBuf,
}

fn parse_size(s: &str) -> Result<(usize, usize), UserError> {
    let bad =
        || UserError(format!("--size = {s} is invalid: must be WxH with integers between 2 and 8192, e.g. 1024x512"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?))
}

fn parse_patch(s: &str) -> Result<[f64; 3], UserError> {
    let bad = || UserError(format!("--patch = {s} is invalid: must be X_MM,Y_MM,SIZE_MM, three finite numbers"));
    let v: Vec<f64> = s.split(',').map(|t| t.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, size] if v.iter().all(|x| x.is_finite()) => Ok([x, y, size]),
        _ => Err(bad()),
    }
}

pub fn run(a: MaskArgs) -> Result<String, UserError> {
    files::check_out(&a.out, &["png", "npy"])?;
    if !(a.seconds.is_finite() && (0.0..=36000.0).contains(&a.seconds)) {
        return Err(UserError(format!("--seconds = {} is invalid: must be between 0 and 36000", a.seconds)));
    }
    let mut arms = vec![WiperSystem::driver_arm()];
    if a.wipers == Wipers::Both {
        arms.push(match a.arrangement {
            Arrangement::Tandem => WiperSystem::passenger_tandem_arm(),
            Arrangement::Opposed => WiperSystem::passenger_opposed_arm(),
        });
    }
    let mut system = WiperSystem::try_new(&arms, [1.4, 0.75], a.seed)?;
    system.set_wetness(a.wetness).map_err(|e| UserError(format!("--{e}")))?;
    let mode = match a.mode {
        ModeArg::Low => WiperMode::Low,
        ModeArg::High => WiperMode::High,
        ModeArg::Intermittent => WiperMode::Intermittent { pause_s: a.pause_s },
    };
    system.set_mode(mode).map_err(|e| UserError(format!("--{e}")))?;
    // Advance in 1 s steps: the state does not depend on the split.
    let mut left = a.seconds;
    while left > 0.0 {
        let dt = left.min(1.0);
        system.advance(dt);
        left -= dt;
    }
    if let Some(p) = &a.patch {
        let [x_mm, y_mm, size_mm] = parse_patch(p)?;
        let field = system.micro_patch(
            [x_mm * 1e-3, y_mm * 1e-3],
            size_mm * 1e-3,
            a.samples,
            None,
            windshield_optics::HELIUM_D_M,
        )?;
        let n = field.grid().n();
        if files::extension(&a.out) == "npy" {
            files::write_complex_npy(&a.out, n, field.data())?;
        } else {
            let amp: Vec<f64> = field.data().iter().map(|z| z.norm()).collect();
            files::write_scalar_image(&a.out, n, n, &amp, false, false)?;
        }
        let mean = field.data().iter().map(|z| z.norm()).sum::<f64>() / (n * n) as f64;
        return Ok(json!({
            "kind": "patch", "n": n, "pitch_m": field.grid().pitch_m(), "center_m": [x_mm * 1e-3, y_mm * 1e-3],
            "seconds_simulated": a.seconds, "mean_amplitude": mean, "out": a.out.display().to_string(),
            "psf_hint": format!("windshield-optics psf --mask {} --pitch-um {}", a.out.display(), field.grid().pitch_m() * 1e6),
        })
        .to_string());
    }
    let (w, h) = parse_size(&a.size)?;
    let texture = ResidueTexture::try_new(&system, w, h).map_err(|e| UserError(format!("--size: {e}")))?;
    let amp: Vec<f64> = texture.amplitude().iter().map(|&v| v as f64).collect();
    files::write_scalar_image(&a.out, w, h, &amp, false, false)?;
    let mean = amp.iter().sum::<f64>() / amp.len() as f64;
    Ok(json!({
        "kind": "texture", "width": w, "height": h, "glass_m": system.glass_size_m(),
        "seconds_simulated": a.seconds, "mean_amplitude": mean, "out": a.out.display().to_string(),
    })
    .to_string())
}
