//! The CPU path's three ratios, call by call in one process (see
//! Cargo.toml): each round runs every contender once, in turn, and each
//! ratio is the median over rounds of that round's quotient.
//!
//! - Fresnel PSF (f32, mask → intensity, 1024²) / FFTW's complex 2-D FFT of
//!   the same size in place (fftwf, FFTW_MEASURE), one thread each, the
//!   built-in mask held as the amplitude mask it is, and held as a complex
//!   field (what a mask with a phase film costs);
//! - the PSF on one thread / the PSF on two, and FFTW's own one thread /
//!   two (its threads library), what this machine gives a well-tuned
//!   transform for a second thread;
//! - the 512² micro patch (stored in f32, as the f32 PSF reads it; and in
//!   f64) / the 512² far-field and Fresnel PSFs of a complex field (what the
//!   patch is), one thread.
//!
//! Arguments: rounds (default 60); `reversed` makes the contenders in the
//! reverse order. Where each one's buffers land depends on the order they
//! are made in, and on this project's shared 2-core machine that alone
//! moved a one-process ratio of two identical PSFs to 0.91–0.96 or
//! 1.06–1.07 by which was made first: run both orders and take both.
//! Prints one JSON line per ratio.

use serde_json::json;
use std::time::Instant;
use windshield_optics::threads::pinned_pool;
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::PatchSampling;
use windshield_optics::{AmplitudeMask, Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Psf, Real, fresnel_limit_m, masks};

#[repr(C)]
struct FftwPlan {
    _private: [u8; 0],
}

const FFTW_FORWARD: i32 = -1;
const FFTW_MEASURE: u32 = 0;

unsafe extern "C" {
    fn fftwf_malloc(bytes: usize) -> *mut f32;
    fn fftwf_plan_dft_2d(n0: i32, n1: i32, input: *mut f32, output: *mut f32, sign: i32, flags: u32) -> *mut FftwPlan;
    fn fftwf_execute(plan: *mut FftwPlan);
    fn fftwf_init_threads() -> i32;
    fn fftwf_plan_with_nthreads(threads: i32);
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A contender: a name and one call of its work.
type Run<'a> = (&'static str, Box<dyn FnMut() + 'a>);

/// The PSF of the built-in mask, held as an amplitude mask (`real`: what a
/// mask with no phase is) or as a complex field (what a phase film needs).
fn psf_run(n: usize, method: Method, real: bool, pool: &rayon::ThreadPool) -> Box<dyn FnMut() + '_> {
    let (amp, pitch) = masks::default_patch(n);
    let amp: Vec<f32> = amp.iter().map(|&a| a as f32).collect();
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch).expect("grid"), &amp).expect("mask");
    // As `windshield-optics bench --what psf`: 0.7 m or the Fresnel limit.
    let prop = Propagation::try_new(HELIUM_D_M, 0.7f64.max(fresnel_limit_m(&mask, HELIUM_D_M))).expect("propagation");
    let mut propagator = Propagator::<f32>::new(n).expect("propagator");
    let mut out = Psf::empty(n);
    let amplitude = AmplitudeMask::from_real_field(&mask).expect("no phase");
    Box::new(move || {
        pool.install(|| {
            if real {
                propagator.amplitude_psf_into(&amplitude, prop, method, &mut out).expect("psf");
            } else {
                propagator.psf_into(&mask, prop, method, &mut out).expect("psf");
            }
        })
    })
}

/// The 512² micro patch of `glass`'s built-in centre, stored as `T`, into one
/// reused buffer (as `windshield-optics bench --what patch`).
fn patch_run<'a, T: Real>(glass: &'a WiperSystem, pool: &'a rayon::ThreadPool) -> Box<dyn FnMut() + 'a> {
    let center = glass.default_patch_center_m();
    let mut patch = Field::<T>::zeros(Grid::try_new(512, 6e-3 / 512.0).expect("grid"));
    Box::new(move || {
        pool.install(|| {
            glass.micro_patch_into(center, 6e-3, 512, None, HELIUM_D_M, PatchSampling::Tent, &mut patch).expect("patch")
        })
    })
}

fn fftw_run(n: usize, threads: i32) -> Box<dyn FnMut()> {
    // SAFETY: the buffer holds n² complex f32 and lives as long as the plan
    // (never freed: the process ends with the bench); the threads library
    // was initialised in main, and each plan takes the count set before it.
    unsafe {
        fftwf_plan_with_nthreads(threads);
        let buf = fftwf_malloc(8 * n * n);
        let plan = fftwf_plan_dft_2d(n as i32, n as i32, buf, buf, FFTW_FORWARD, FFTW_MEASURE);
        for i in 0..2 * n * n {
            *buf.add(i) = if i % 2 == 0 { ((i / 2 * 7919) % 1000) as f32 / 1000.0 } else { 0.0 };
        }
        Box::new(move || fftwf_execute(plan))
    }
}

fn main() {
    let rounds: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(60);
    let reversed = std::env::args().nth(2).is_some_and(|s| s == "reversed");
    // The command line's pools (each worker on a CPU of its own).
    let one = pinned_pool(1).expect("pool");
    let two = pinned_pool(2).expect("pool");
    let glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    // SAFETY: called once, before any plan is made.
    assert!(unsafe { fftwf_init_threads() } != 0, "FFTW's threads library initialises");
    type Make<'a> = Box<dyn Fn() -> Box<dyn FnMut() + 'a> + 'a>;
    let makers: Vec<(&'static str, Make)> = vec![
        ("fftw_1024_1t", Box::new(|| fftw_run(1024, 1))),
        ("fftw_1024_2t", Box::new(|| fftw_run(1024, 2))),
        ("psf_1024_1t", Box::new(|| psf_run(1024, Method::Fresnel, true, &one))),
        ("psf_complex_1024_1t", Box::new(|| psf_run(1024, Method::Fresnel, false, &one))),
        ("psf_1024_2t", Box::new(|| psf_run(1024, Method::Fresnel, true, &two))),
        // The patch's own PSFs: the patch is a complex field (its film's
        // phase), so they are the complex field's.
        ("far_512_1t", Box::new(|| psf_run(512, Method::Fraunhofer, false, &one))),
        ("psf_512_1t", Box::new(|| psf_run(512, Method::Fresnel, false, &one))),
        // The patch stored in f32, as the f32 transforms read it, and in f64.
        ("patch_512_1t", Box::new(|| patch_run::<f32>(&glass, &one))),
        ("patch_f64_512_1t", Box::new(|| patch_run::<f64>(&glass, &one))),
    ];
    // Made in the order asked for; run and reported in the listed order.
    let mut made: Vec<Option<Run>> = makers.iter().map(|_| None).collect();
    let order: Vec<usize> = if reversed { (0..makers.len()).rev().collect() } else { (0..makers.len()).collect() };
    for k in order {
        made[k] = Some((makers[k].0, makers[k].1()));
    }
    let mut runs: Vec<Run> = made.into_iter().map(|r| r.expect("every contender made")).collect();
    let mut times = vec![Vec::with_capacity(rounds); runs.len()];
    for round in 0..rounds + 2 {
        for (k, (_, run)) in runs.iter_mut().enumerate() {
            let t0 = Instant::now();
            run();
            // Two warm-up rounds are not kept.
            if round >= 2 {
                times[k].push(t0.elapsed().as_secs_f64());
            }
        }
    }
    let at = |name: &str| runs.iter().position(|(n, _)| *n == name).expect("contender");
    println!("# {} rounds, call by call, contenders made in {} order", rounds, if reversed { "reverse" } else { "listed" });
    for (k, (name, _)) in runs.iter().enumerate() {
        println!("{}", json!({ "what": name, "median_seconds": median(times[k].clone()) }));
    }
    for (a, b, goal) in [
        ("psf_1024_1t", "fftw_1024_1t", "<= 1.0"),
        ("psf_complex_1024_1t", "fftw_1024_1t", ""),
        ("psf_1024_1t", "psf_1024_2t", ">= 1.7"),
        ("fftw_1024_1t", "fftw_1024_2t", ""),
        ("patch_512_1t", "far_512_1t", "<= 1.0"),
        ("patch_512_1t", "psf_512_1t", ""),
        ("patch_f64_512_1t", "far_512_1t", ""),
    ] {
        let q: Vec<f64> = times[at(a)].iter().zip(&times[at(b)]).map(|(x, y)| x / y).collect();
        println!("{}", json!({ "ratio": format!("{a} / {b}"), "goal": goal, "median": median(q), "reversed": reversed }));
    }
}
