//! `windshield-optics accuracy`: what accuracy costs in time. Each quality
//! knob is swept on one scene (the built-in streaked 6 mm patch in front of
//! the driver, He-d line, d = 0.7 m); each point is (median time, error
//! against that knob's reference). Writes a Markdown table, an SVG plot
//! per knob with the Pareto front marked, and a JSON summary.
//!
//! Error metrics (all on PSFs normalised to unit sum, on the common
//! angular grid of the pair, summed in f64):
//! - `rel_l2`: ‖a − b‖₂/‖b‖₂, the overall shape error;
//! - `max_over_peak`: max|a − b| / max b, the worst sample against the
//!   core (what a 1e5 headlight turns into visible error, docs/PHYSICS.md §4);
//! - `energy`: |Σa − Σb| over the compared window (light lost or gained);
//! - `log_delta`: mean |Δ| of the log-scaled display mapping (6 decades to
//!   [0, 1], as the PNGs), a perceptual proxy for the tone-mapped glare;
//! - `delta_e`: mean CIE 1976 colour difference ΔE*ab of the tone-mapped
//!   glare as a display shows it, and `delta_e_visible`, the share of
//!   samples where it exceeds 2.3, the just-noticeable difference (Sharma,
//!   "Digital Color Imaging Handbook", 2003, §1.7). The headlight is exposed
//!   so that 1e-4 of the reference's peak has luminance 0.18 (a 1e5 : 1
//!   core saturates, the streaks sit mid-scale), tone-mapped by Reinhard's
//!   global operator Y/(1 + Y) (Reinhard et al., "Photographic tone
//!   reproduction", SIGGRAPH 2002, eq. 3), then L* = 116 f(Y) − 16 (CIE
//!   15:2004, §8.2.1). The PSFs here are luminance only, so ΔE*ab = |ΔL*|.

use super::source_cost::grey_texture;
use crate::UserError;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use windshield_optics::glass::oblique::{ObliqueView, foreshorten};
use windshield_optics::spectral::{Band, SourceSpectrum, SpectralMethod, spectral_psf};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::{Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Real, masks};

#[derive(Args)]
pub struct AccuracyArgs {
    /// A small sweep (seconds, for CI) instead of the full one.
    #[arg(long)]
    quick: bool,
    /// Output folder: accuracy.md, accuracy.json and one SVG per knob.
    #[arg(long)]
    out: PathBuf,
}

const DISTANCE_M: f64 = 0.7;

/// One measured point of a knob.
struct Point {
    label: String,
    seconds: f64,
    /// What one source costs the plugin at this setting on the CPU, timed
    /// end to end in the same run ([`per_source`]); 0 where not measured.
    source_seconds: f64,
    rel_l2: f64,
    max_over_peak: f64,
    energy: f64,
    log_delta: f64,
    delta_e: f64,
    delta_e_visible: f64,
}

/// CIE L* of relative luminance `y` (CIE 15:2004, §8.2.1, Yn = 1).
fn lightness(y: f64) -> f64 {
    let e = 216.0 / 24389.0;
    let f = if y > e { y.cbrt() } else { (24389.0 / 27.0 * y + 16.0) / 116.0 };
    116.0 * f - 16.0
}

/// Mean ΔE*ab and the share above the JND (2.3) of the tone-mapped display
/// of `a` against `b` (see the module docs for the exposure and operator).
pub(crate) fn delta_e(a: &[f64], b: &[f64]) -> (f64, f64) {
    let peak = b.iter().cloned().fold(0.0, f64::max);
    if !(peak > 0.0) {
        return (0.0, 0.0);
    }
    let exposure = 0.18 / (1e-4 * peak);
    let display = |v: f64| {
        let y = (v * exposure).max(0.0);
        lightness(y / (1.0 + y))
    };
    let (mut sum, mut visible) = (0.0, 0usize);
    for (x, y) in a.iter().zip(b) {
        let d = (display(*x) - display(*y)).abs();
        sum += d;
        visible += (d > 2.3) as usize;
    }
    (sum / a.len() as f64, visible as f64 / a.len() as f64)
}

fn patch(n: usize) -> Field<f64> {
    let (amp, pitch) = masks::default_patch(n);
    Field::try_from_amplitude(Grid::try_new(n, pitch).expect("n valid"), &amp).expect("patch in [0, 1]")
}

fn normalised(v: &[f64]) -> Vec<f64> {
    let s: f64 = v.iter().sum();
    if s > 0.0 { v.iter().map(|x| x / s).collect() } else { v.to_vec() }
}

/// Centre `m`×`m` window of an `n`×`n` image.
fn window(v: &[f64], n: usize, m: usize) -> Vec<f64> {
    let o = n / 2 - m / 2;
    (0..m * m).map(|i| v[(o + i / m) * n + o + i % m]).collect()
}

fn metrics(a: &[f64], b: &[f64]) -> (f64, f64, f64, f64) {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    let peak = b.iter().cloned().fold(0.0, f64::max);
    let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let energy = (a.iter().sum::<f64>() - b.iter().sum::<f64>()).abs();
    let map = |v: f64| if peak > 0.0 && v > 0.0 { ((v / peak).log10() / 6.0 + 1.0).clamp(0.0, 1.0) } else { 0.0 };
    let log_delta = a.iter().zip(b).map(|(x, y)| (map(*x) - map(*y)).abs()).sum::<f64>() / a.len() as f64;
    ((num / den.max(1e-300)).sqrt(), worst / peak.max(1e-300), energy, log_delta)
}

fn timed<R>(repeat: usize, mut f: impl FnMut() -> R) -> (R, f64) {
    let mut out = f();
    let mut times = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        out = f();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (out, times[times.len() / 2])
}

/// The scene's distance, or just above the single-FFT sampling limit at
/// 380 nm where a coarse patch needs more (small N: Δx = 6 mm/N).
fn distance_for(mask: &Field<f64>) -> f64 {
    DISTANCE_M.max(1.01 * windshield_optics::fresnel_limit_m(mask, 380e-9))
}

fn mono<T: Real>(mask: &Field<f64>, method: Method) -> Vec<f64> {
    timed_mono::<T>(mask, method, 0).0
}

/// PSF of `mask` with its plan built once outside the timing (a PSF per
/// frame reuses its propagator): (intensity, median seconds of `repeat`).
fn timed_mono<T: Real>(mask: &Field<f64>, method: Method, repeat: usize) -> (Vec<f64>, f64) {
    let m = mask.cast::<T>();
    let prop = Propagation::try_new(HELIUM_D_M, distance_for(mask)).expect("valid");
    let mut p = Propagator::<T>::new(m.grid().n()).expect("valid n");
    let mut out = windshield_optics::Psf::empty(m.grid().n());
    let (_, s) = timed(repeat.max(1), || p.psf_into(&m, prop, method, &mut out).expect("valid psf"));
    (out.intensity.iter().map(|v| v.as_f64()).collect(), if repeat == 0 { 0.0 } else { s })
}

fn point(label: impl Into<String>, seconds: f64, a: &[f64], b: &[f64]) -> Point {
    let (rel_l2, max_over_peak, energy, log_delta) = metrics(a, b);
    let (delta_e, delta_e_visible) = delta_e(a, b);
    Point {
        label: label.into(),
        seconds,
        source_seconds: 0.0,
        rel_l2,
        max_over_peak,
        energy,
        log_delta,
        delta_e,
        delta_e_visible,
    }
}

impl Point {
    fn costing(self, source_seconds: f64) -> Self {
        Point { source_seconds, ..self }
    }
}

/// What one single-window source costs the plugin on the CPU with `psf`
/// as its transform: the `n`² micro patch of the built-in glass made from
/// its wiper state (the system built once, as the plugin keeps it) times
/// the pupil (the mask of `masks::default_patch`), `psf` of it, and its
/// Rgba16Float texture with the mip chain ([`grey_texture`]), timed end to
/// end (median of `repeat`). `psf` keeps its own plan, as the plugin's
/// propagators do.
fn per_source(n: usize, repeat: usize, mut psf: impl FnMut(&Field<f64>) -> Vec<f64>) -> f64 {
    static GLASS: std::sync::OnceLock<WiperSystem> = std::sync::OnceLock::new();
    let glass = GLASS.get_or_init(|| WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED));
    let (pupil_m, center) = (6.0e-3, glass.default_patch_center_m());
    let disc = masks::disc(n, n as f64, 4);
    let grid = Grid::try_new(n, pupil_m / n as f64).expect("n valid");
    let mut source = || {
        let amp = glass.micro_patch_amplitude(center, pupil_m, n);
        let amp: Vec<f64> = amp.iter().zip(&disc).map(|(a, p)| a * p).collect();
        let mask = Field::try_from_amplitude(grid, &amp).expect("patch in [0, 1]");
        grey_texture(&psf(&mask), n)
    };
    timed(repeat.max(1), || std::hint::black_box(source())).1
}

/// A PSF function of one method and precision with its plan made once.
fn planned<T: Real>(n: usize, method: Method) -> impl FnMut(&Field<f64>) -> Vec<f64> {
    let mut p = Propagator::<T>::new(n).expect("valid n");
    let mut out = windshield_optics::Psf::empty(n);
    move |mask: &Field<f64>| {
        let prop = Propagation::try_new(HELIUM_D_M, distance_for(mask)).expect("valid");
        p.psf_into(&mask.cast::<T>(), prop, method, &mut out).expect("valid psf");
        out.intensity.iter().map(|v| v.as_f64()).collect()
    }
}

/// Patch resolution: far field, f32, against the finest N in f64. The
/// angular pitch λ/D is the same for every N; the window λ/Δx grows with
/// N, so each is compared on its own window of the reference.
fn resolution(quick: bool, repeat: usize) -> Vec<Point> {
    let sizes: &[usize] = if quick { &[32, 64, 128] } else { &[64, 128, 256, 512, 1024] };
    let n_ref = 2 * sizes[sizes.len() - 1];
    let reference = normalised(&mono::<f64>(&patch(n_ref), Method::Fraunhofer));
    sizes
        .iter()
        .map(|&n| {
            let (i, s) = timed_mono::<f32>(&patch(n), Method::Fraunhofer, repeat);
            point(format!("N={n}"), s, &normalised(&i), &window(&reference, n_ref, n)).costing(per_source(
                n,
                repeat,
                planned::<f32>(n, Method::Fraunhofer),
            ))
        })
        .collect()
}

/// Method: far field and Fresnel against the direct Huygens integral at a
/// size it can afford.
fn method(quick: bool) -> Vec<Point> {
    let n = if quick { 32 } else { 64 };
    let mask = patch(n);
    let (h, th) = timed_mono::<f64>(&mask, Method::Huygens, 1);
    let h = normalised(&h);
    let mut out =
        vec![point("huygens (reference)", th, &h, &h).costing(per_source(n, 1, planned::<f64>(n, Method::Huygens)))];
    for (name, m) in [("fraunhofer", Method::Fraunhofer), ("fresnel", Method::Fresnel)] {
        let (i, s) = timed_mono::<f64>(&mask, m, 5);
        out.push(point(name, s, &normalised(&i), &h).costing(per_source(n, 5, planned::<f64>(n, m))));
    }
    out
}

/// Precision: f32 against f64, Fresnel.
fn precision(quick: bool, repeat: usize) -> Vec<Point> {
    let n = if quick { 128 } else { 1024 };
    let mask = patch(n);
    let (b, t64) = timed_mono::<f64>(&mask, Method::Fresnel, repeat);
    let (a, t32) = timed_mono::<f32>(&mask, Method::Fresnel, repeat);
    let (a, b) = (normalised(&a), normalised(&b));
    vec![
        point("f32", t32, &a, &b).costing(per_source(n, repeat, planned::<f32>(n, Method::Fresnel))),
        point("f64 (reference)", t64, &b, &b).costing(per_source(n, repeat, planned::<f64>(n, Method::Fresnel))),
    ]
}

/// Wavelength count and spectral strategy: luminance (Y) of the spectral
/// PSF against 81 wavelengths per wavelength (LED source).
fn spectral(quick: bool) -> (Vec<Point>, Vec<Point>) {
    let n = if quick { 64 } else { 256 };
    let d = distance_for(&patch(n));
    let mask = patch(n);
    let y_of = |mask: &Field<f64>, count: usize, m: Method, s: SpectralMethod| -> Vec<f64> {
        let band = Band::try_new(380e-9, 780e-9, count).expect("valid band");
        let p = spectral_psf(&mask.cast::<f32>(), d, &band, &SourceSpectrum::WhiteLed, m, s).expect("valid");
        normalised(&p.xyz.iter().map(|v| v[1]).collect::<Vec<_>>())
    };
    let y = |count: usize, m: Method, s: SpectralMethod| y_of(&mask, count, m, s);
    let reference = y(81, Method::Fraunhofer, SpectralMethod::PerWavelength);
    let counts: &[usize] = if quick { &[1, 4, 16] } else { &[1, 2, 4, 8, 16, 32, 64] };
    let by_count = counts
        .iter()
        .map(|&c| {
            // One wavelength is the He-d line; more sample the band.
            let (i, s, source) = if c == 1 {
                let (i, s) = timed_mono::<f32>(&patch(n), Method::Fraunhofer, 3);
                (normalised(&i), s, per_source(n, 3, planned::<f32>(n, Method::Fraunhofer)))
            } else {
                let (i, s) = timed(3, || y(c, Method::Fraunhofer, SpectralMethod::PerWavelength));
                (i, s, per_source(n, 3, |m| y_of(m, c, Method::Fraunhofer, SpectralMethod::PerWavelength)))
            };
            point(format!("W={c}"), s, &i, &reference).costing(source)
        })
        .collect();
    let mut strategies = vec![];
    for (mname, m) in [("fraunhofer", Method::Fraunhofer), ("fresnel", Method::Fresnel)] {
        let reference = y(16, m, SpectralMethod::PerWavelength);
        for (sname, s) in [("per-wavelength", SpectralMethod::PerWavelength), ("rescale", SpectralMethod::Rescale)] {
            let (i, t) = timed(3, || y(16, m, s));
            let source = per_source(n, 3, |mask| y_of(mask, 16, m, s));
            strategies.push(point(format!("{mname} {sname}"), t, &i, &reference).costing(source));
        }
    }
    (by_count, strategies)
}

/// Glass geometry: ignoring the 60° rake (flat, normal model) against the
/// foreshortened patch of the raked glass.
fn geometry(quick: bool) -> Vec<Point> {
    let n = if quick { 64 } else { 512 };
    let mask = patch(n);
    let view = ObliqueView { incidence_rad: 60f64.to_radians(), azimuth_rad: std::f64::consts::FRAC_PI_2 };
    // Time includes the foreshortening resample, the cost of the knob.
    let (with, t_with) = timed(5, || mono::<f32>(&foreshorten(&mask, view).expect("valid view"), Method::Fraunhofer));
    let (without, t_without) = timed(5, || mono::<f32>(&mask, Method::Fraunhofer));
    let with = normalised(&with);
    let mut far = planned::<f32>(n, Method::Fraunhofer);
    let source_with = per_source(n, 5, |m| far(&foreshorten(m, view).expect("valid view")));
    let source_without = per_source(n, 5, planned::<f32>(n, Method::Fraunhofer));
    vec![
        point("flat model (geometry off)", t_without, &normalised(&without), &with).costing(source_without),
        point("raked 60° (geometry on)", t_with, &with, &with).costing(source_with),
    ]
}

/// Indices of the Pareto front (no other point both faster and more accurate).
fn pareto(points: &[Point]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            !points.iter().enumerate().any(|(j, q)| {
                j != i
                    && q.seconds <= points[i].seconds
                    && q.rel_l2 <= points[i].rel_l2
                    && (q.seconds < points[i].seconds || q.rel_l2 < points[i].rel_l2)
            })
        })
        .collect()
}

fn svg(title: &str, points: &[Point], y_label: &str) -> String {
    let (w, h, m) = (640.0, 400.0, 60.0);
    let lg = |v: f64| v.max(1e-16).log10();
    let xs: Vec<f64> = points.iter().map(|p| lg(p.seconds)).collect();
    let ys: Vec<f64> = points.iter().map(|p| lg(p.rel_l2)).collect();
    let (x0, x1) =
        (xs.iter().cloned().fold(f64::MAX, f64::min) - 0.2, xs.iter().cloned().fold(f64::MIN, f64::max) + 0.2);
    let (y0, y1) =
        (ys.iter().cloned().fold(f64::MAX, f64::min) - 0.5, ys.iter().cloned().fold(f64::MIN, f64::max) + 0.5);
    let px = |x: f64| m + (x - x0) / (x1 - x0) * (w - 2.0 * m);
    let py = |y: f64| h - m - (y - y0) / (y1 - y0) * (h - 2.0 * m);
    let front = pareto(points);
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='11'>\n\
         <rect width='100%' height='100%' fill='white'/>\n<text x='{m}' y='20' font-size='14'>{title}</text>\n\
         <line x1='{m}' y1='{}' x2='{}' y2='{}' stroke='black'/>\n<line x1='{m}' y1='{m}' x2='{m}' y2='{}' stroke='black'/>\n\
         <text x='{}' y='{}'>log10 time (s)</text>\n<text x='5' y='{m}'>log10 {y_label}</text>\n",
        h - m,
        w - m,
        h - m,
        h - m,
        w / 2.0,
        h - 15.0
    );
    for k in (x0.ceil() as i64)..=(x1.floor() as i64) {
        s += &format!("<text x='{}' y='{}'>{k}</text>\n", px(k as f64), h - m + 15.0);
    }
    for k in (y0.ceil() as i64)..=(y1.floor() as i64) {
        s += &format!("<text x='{}' y='{}'>{k}</text>\n", m - 25.0, py(k as f64));
    }
    let mut line: Vec<(f64, f64)> = front.iter().map(|&i| (px(xs[i]), py(ys[i]))).collect();
    line.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pts: Vec<String> = line.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    s += &format!("<polyline points='{}' fill='none' stroke='tomato' stroke-width='2'/>\n", pts.join(" "));
    for (i, p) in points.iter().enumerate() {
        let color = if front.contains(&i) { "tomato" } else { "steelblue" };
        s += &format!(
            "<circle cx='{:.1}' cy='{:.1}' r='4' fill='{color}'/><text x='{:.1}' y='{:.1}'>{}</text>\n",
            px(xs[i]),
            py(ys[i]),
            px(xs[i]) + 6.0,
            py(ys[i]) - 6.0,
            p.label
        );
    }
    s + "</svg>\n"
}

pub fn run(a: AccuracyArgs) -> Result<String, UserError> {
    std::fs::create_dir_all(&a.out).map_err(|e| UserError(format!("--out {}: cannot create: {e}", a.out.display())))?;
    let repeat = if a.quick { 3 } else { 7 };
    let start = Instant::now();
    let mut knobs: Vec<(&str, Vec<Point>)> = Vec::new();
    eprintln!("accuracy: patch resolution…");
    knobs.push(("patch resolution (far field, f32)", resolution(a.quick, repeat)));
    eprintln!("accuracy: method…");
    knobs.push(("method (against Huygens)", method(a.quick)));
    eprintln!("accuracy: precision…");
    knobs.push(("precision (Fresnel)", precision(a.quick, repeat)));
    eprintln!("accuracy: wavelengths and spectral strategy…");
    let (counts, strategies) = spectral(a.quick);
    knobs.push(("wavelength count (Y, far field)", counts));
    knobs.push(("spectral strategy (16 wavelengths)", strategies));
    eprintln!("accuracy: glass geometry…");
    knobs.push(("glass geometry (60° rake)", geometry(a.quick)));
    let mut md = format!(
        "# Accuracy against time ({})\n\nScene: the built-in streaked 6 mm patch, 587.6 nm, d = 0.7 m (or just above the single-FFT sampling limit where a coarse patch needs more). Times are medians of {repeat} runs on this machine ({} cores): `time` is the transform alone (its plan made once), `per source` what one source at that setting costs the plugin on the CPU, timed end to end in the same run (the micro patch made from the wiper state within the pupil, that transform, and its Rgba16Float texture with the mip chain). Errors on unit-sum PSFs against each knob's reference; `log Δ` is the mean difference of the 6-decade log display; `ΔE*` the mean CIE 1976 colour difference of the tone-mapped glare (1e-4 × peak exposed to 0.18, Reinhard, L*), `ΔE* > 2.3` the share of samples above the just-noticeable difference. CPU vs GPU and per-source vs convolution glare are measured by the plugin's tests and benchmarks (docs/ACCURACY.md). Note on the method knob: Huygens and Fresnel give the field on a plane at d without a lens; the far field is the exact model for an eye (or camera) focused at infinity, so its large error there measures how far from the far field the plane at d is, not an error of the glare model.\n\n",
        if a.quick { "quick" } else { "full" },
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
    );
    let mut summary = serde_json::Map::new();
    for (i, (name, points)) in knobs.iter().enumerate() {
        let front = pareto(points);
        md += &format!(
            "## {name}\n\n![{name}](knob{i}.svg)\n\n| setting | time (ms) | per source (ms) | rel-L2 | max/peak | energy | log Δ | ΔE* | ΔE* > 2.3 | Pareto |\n|---|---|---|---|---|---|---|---|---|---|\n"
        );
        for (k, p) in points.iter().enumerate() {
            md += &format!(
                "| {} | {:.3} | {:.3} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.2} | {:.1} % | {} |\n",
                p.label,
                p.seconds * 1e3,
                p.source_seconds * 1e3,
                p.rel_l2,
                p.max_over_peak,
                p.energy,
                p.log_delta,
                p.delta_e,
                100.0 * p.delta_e_visible,
                if front.contains(&k) { "●" } else { "" }
            );
        }
        md += "\n";
        let svg_path = a.out.join(format!("knob{i}.svg"));
        windshield_optics::npy::write_atomic(&svg_path, svg(name, points, "rel-L2").as_bytes())?;
        let rows: Vec<_> = points
            .iter()
            .map(|p| json!({"label": p.label, "seconds": p.seconds, "source_seconds": p.source_seconds, "rel_l2": p.rel_l2, "max_over_peak": p.max_over_peak, "energy": p.energy, "log_delta": p.log_delta, "delta_e": p.delta_e, "delta_e_visible": p.delta_e_visible}))
            .collect();
        summary.insert(name.to_string(), json!(rows));
    }
    eprintln!("accuracy: the glare as drawn…");
    let (glare, glare_md) = crate::with_threads(1, || super::glare_sweep::sweep(a.quick, repeat))?;
    md += &glare_md;
    let as_points: Vec<Point> = glare
        .iter()
        .map(|g| Point {
            label: g.label.split(" (").next().unwrap_or(&g.label).to_string(),
            seconds: g.seconds,
            source_seconds: g.source_seconds.unwrap_or(0.0),
            rel_l2: g.max_bin_error,
            max_over_peak: 0.0,
            energy: g.energy_error.abs(),
            log_delta: 0.0,
            delta_e: g.delta_e,
            delta_e_visible: g.delta_e_visible,
        })
        .collect();
    md += &format!("![the glare as drawn](knob{}.svg)\n", knobs.len());
    windshield_optics::npy::write_atomic(
        &a.out.join(format!("knob{}.svg", knobs.len())),
        svg("the glare as drawn", &as_points, "largest bin error").as_bytes(),
    )?;
    let rows: Vec<_> = glare
        .iter()
        .map(|g| json!({"label": g.label, "seconds": g.seconds, "source_seconds": g.source_seconds, "max_bin_error": g.max_bin_error, "energy_error": g.energy_error, "delta_e": g.delta_e, "delta_e_visible": g.delta_e_visible}))
        .collect();
    summary.insert("the glare as drawn".to_string(), json!(rows));
    eprintln!("accuracy: the reuse tolerances…");
    let (reuse, reuse_md) = crate::with_threads(1, || super::reuse_sweep::sweep(a.quick))?;
    md += &reuse_md;
    summary.insert("reuse tolerances".to_string(), reuse);
    windshield_optics::npy::write_atomic(&a.out.join("accuracy.md"), md.as_bytes())?;
    let report = json!({"quick": a.quick, "seconds": start.elapsed().as_secs_f64(), "knobs": summary});
    windshield_optics::npy::write_atomic(&a.out.join("accuracy.json"), report.to_string().as_bytes())?;
    Ok(json!({"out": a.out.display().to_string(), "seconds": start.elapsed().as_secs_f64(), "knobs": knobs.len()})
        .to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CIE L*: white 100, 18 % grey 49.5 (the photographers' mid-grey), the
    /// linear toe continuous with the cube root at 216/24389.
    #[test]
    fn lightness_matches_cie_values() {
        assert!((lightness(1.0) - 100.0).abs() < 1e-12);
        assert!((lightness(0.18) - 49.496).abs() < 1e-3);
        let e = 216.0 / 24389.0;
        assert!((lightness(e * (1.0 - 1e-12)) - lightness(e * (1.0 + 1e-12))).abs() < 1e-6);
        assert_eq!(lightness(0.0), 0.0);
    }

    /// Identical images differ by nothing; a uniform 1 % change of a
    /// streak at mid-scale is below the JND, a 2× change far above it.
    #[test]
    fn delta_e_sees_what_a_display_shows() {
        let b: Vec<f64> = (0..100).map(|i| if i == 0 { 1.0 } else { 1e-4 }).collect();
        assert_eq!(delta_e(&b, &b), (0.0, 0.0));
        let a: Vec<f64> = b.iter().map(|v| v * 1.01).collect();
        let (mean, visible) = delta_e(&a, &b);
        assert!(mean > 0.0 && mean < 1.0 && visible == 0.0, "{mean} {visible}");
        let a: Vec<f64> = b.iter().enumerate().map(|(i, v)| if i == 0 { *v } else { 2.0 * v }).collect();
        let (mean, visible) = delta_e(&a, &b);
        assert!(mean > 10.0 && visible > 0.95, "{mean} {visible}");
    }
}
