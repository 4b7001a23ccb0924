//! `windshield-optics`: bake PSFs, wiper masks and timings for any engine.
//!
//! Every command prints one JSON object on standard output. Bad input exits
//! with status 2 and one line on standard error naming the parameter and
//! its valid range; no output file is left behind (outputs are written to a
//! temporary file and renamed).

mod accuracy;
mod bake;
mod bench;
mod files;
mod glare_sweep;
mod mask;
mod psf;
mod reuse_sweep;
mod source_cost;
mod straylight;
mod trace;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "windshield-optics",
    version,
    about = "Diffraction glare of a wiper-streaked windshield: PSFs, masks, timings"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Compute the PSF (intensity) of a mask.
    Psf(psf::PsfArgs),
    /// Time one stage (PSF, micro patch) or one source's whole glare, in memory.
    Bench(bench::BenchArgs),
    /// Write a wiper residue mask (windshield-wide) or a micro patch.
    Mask(mask::MaskArgs),
    /// Sweep every quality knob: error against time, table and plots.
    Accuracy(accuracy::AccuracyArgs),
    /// Trace one ray from the eye through the windshield (angles, transmittance, shift).
    Trace(trace::TraceArgs),
    /// Bake a PSF library over glass points, incidences, wavelengths and presets, sharded for a batch engine.
    Bake(bake::BakeArgs),
    /// Straylight report: the glass's and the observer's PSF in sr⁻¹ and s = θ²·PSF per angle.
    Straylight(straylight::StraylightArgs),
}

/// A user-facing failure: one line, exit status 2.
pub struct UserError(pub String);

impl<E: std::fmt::Display> From<E> for UserError {
    fn from(e: E) -> Self {
        Self(e.to_string())
    }
}

/// Runs `f` on a pool of exactly `threads` workers (0 = one per CPU),
/// each on a CPU of its own where there are enough
/// (`windshield_optics::threads::pinned_pool`: an idle pool's second worker
/// otherwise starts milliseconds late on the first one's CPU).
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R, UserError> {
    let pool = windshield_optics::threads::pinned_pool(threads).map_err(|e| match e {
        windshield_optics::threads::PoolError::TooManyThreads { .. } => UserError(format!("--{e}")),
        other => UserError(other.to_string()),
    })?;
    Ok(pool.install(f))
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if matches!(e.kind(), clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion) => {
            e.exit()
        }
        Err(e) => {
            let text = e.to_string();
            let line = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("invalid arguments");
            eprintln!("{}", line.trim_start_matches("error: "));
            std::process::exit(2);
        }
    };
    let result = match cli.command {
        Command::Psf(a) => psf::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Mask(a) => mask::run(a),
        Command::Trace(a) => trace::run(a),
        Command::Accuracy(a) => accuracy::run(a),
        Command::Straylight(a) => straylight::run(a),
        Command::Bake(a) => bake::run(a),
    };
    match result {
        Ok(json) => println!("{json}"),
        Err(UserError(msg)) => {
            eprintln!("{}", msg.lines().next().unwrap_or("error"));
            std::process::exit(2);
        }
    }
}
