//! `windshield-optics bench`: times mask → intensity in memory.

use crate::psf::{MethodArg, Precision};
use crate::{UserError, with_threads};
use clap::Args;
use serde_json::json;
use std::time::Instant;
use windshield_optics::{Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Psf, Real, fresnel_limit_m, masks};

#[derive(Args)]
pub struct BenchArgs {
    /// Samples per side (2-16384; huygens: at most 256).
    #[arg(long, default_value_t = 1024)]
    n: usize,
    #[arg(long, value_enum, default_value_t = MethodArg::Fresnel)]
    method: MethodArg,
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    precision: Precision,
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

fn time<T: Real>(mask: &Field<f64>, method: Method, repeat: usize) -> Result<Vec<f64>, UserError> {
    let prop = Propagation::try_new(HELIUM_D_M, distance_m(mask))?;
    let mask = mask.cast::<T>();
    let mut propagator = Propagator::<T>::new(mask.grid().n())?;
    let mut out = Psf::empty(mask.grid().n());
    propagator.psf_into(&mask, prop, method, &mut out)?;
    let mut times = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        propagator.psf_into(&mask, prop, method, &mut out)?;
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(times)
}

pub fn run(a: BenchArgs) -> Result<String, UserError> {
    if !(1..=10000).contains(&a.repeat) {
        return Err(UserError(format!("--repeat = {} is invalid: must be between 1 and 10000", a.repeat)));
    }
    let method: Method = a.method.into();
    if method == Method::Huygens && a.n > 256 {
        return Err(UserError(format!("--n = {} is invalid for --method huygens: must be <= 256", a.n)));
    }
    let grid = Grid::try_new(a.n, 1.0).map_err(|e| UserError(format!("--n: {e}")))?;
    let (amp, pitch) = masks::default_patch(grid.n());
    let mask = Field::try_from_amplitude(Grid::try_new(a.n, pitch)?, &amp)?;
    let mut times = with_threads(a.threads, || match a.precision {
        Precision::F32 => time::<f32>(&mask, method, a.repeat),
        Precision::F64 => time::<f64>(&mask, method, a.repeat),
    })??;
    times.sort_by(f64::total_cmp);
    let median = if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    Ok(json!({
        "n": a.n,
        "method": method.name(),
        "precision": match a.precision { Precision::F32 => "f32", Precision::F64 => "f64" },
        "threads": if a.threads == 0 { rayon::current_num_threads() } else { a.threads },
        "repeat": a.repeat,
        "distance_m": distance_m(&mask),
        "median_seconds": median,
        "min_seconds": times[0],
    })
    .to_string())
}
