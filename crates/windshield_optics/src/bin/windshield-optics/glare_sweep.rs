//! The glare as drawn, against time: the single tapered window the plugin
//! drew before and the multi-scale PSF's knobs (streak rows, core level,
//! drawn grid), each on the grid it is drawn on, its core left out, against
//! the whole 6 mm patch sampled finely enough to hold the reach (4096²,
//! ±11.5°; 1024² in the quick sweep), point-sampled, its own sampling
//! filters undone, drawn onto the same grid. Errors: the largest error of
//! the azimuthal mean over half-octave bins from 0.2° to the reach, the
//! glare energy there, and ΔE* of the tone-mapped drawn glare
//! ([`super::accuracy`]).

use crate::source_cost::drawn_source;
use std::time::Instant;
use windshield_optics::fft2::Fft2;
use windshield_optics::glass::oblique::ObliqueView;
use windshield_optics::multiscale::{MultiScale, multiscale_psf};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::PatchSampling;
use windshield_optics::{Complex, Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, masks};

/// One measured point.
pub struct GlarePoint {
    pub label: String,
    pub seconds: f64,
    /// The whole per-source cost on the CPU (the PSF, the oblique view and
    /// the texture with its mips), where the plugin draws this setting.
    pub source_seconds: Option<f64>,
    /// Largest |relative error| of a half-octave azimuthal bin, 0.2°–reach.
    pub max_bin_error: f64,
    /// Relative error of the glare energy 0.2°–reach.
    pub energy_error: f64,
    pub delta_e: f64,
    pub delta_e_visible: f64,
}

const PUPIL_M: f64 = 6e-3;

/// A drawn grid: samples per side and angular pitch.
#[derive(Clone, Copy)]
pub(crate) struct Drawn {
    pub n: usize,
    pub pitch: f64,
}

/// Adds `energy` (a fraction of the incident light) at angle (ty, tx) to a
/// drawn density, split bilinearly.
fn splat(out: &mut [f64], d: Drawn, ty: f64, tx: f64, energy: f64) {
    let c = (d.n / 2) as f64;
    let (fy, fx) = (ty / d.pitch + c, tx / d.pitch + c);
    let (y0, x0) = (fy.floor(), fx.floor());
    for (dy, wy) in [(0.0, 1.0 - (fy - y0)), (1.0, fy - y0)] {
        for (dx, wx) in [(0.0, 1.0 - (fx - x0)), (1.0, fx - x0)] {
            let (y, x) = (y0 + dy, x0 + dx);
            if y >= 0.0 && x >= 0.0 && y < d.n as f64 && x < d.n as f64 {
                out[y as usize * d.n + x as usize] += energy * wy * wx / (d.pitch * d.pitch);
            }
        }
    }
}

/// The reference far field of the whole pupil (residue only, or with the
/// clean pupil's diffraction), as (angle y, angle x, energy) samples, core
/// (±2.5 λ/D) left out, the sampling's box and tent undone.
fn reference(glass: &WiperSystem, n: usize, pupil_diffraction: bool) -> Vec<(f64, f64, f64)> {
    let t = glass
        .micro_patch_sampled(glass.default_patch_center_m(), PUPIL_M, n, None, HELIUM_D_M, PatchSampling::Point)
        .expect("the built-in patch");
    let pupil = masks::disc(n, n as f64, 2);
    let area: f64 = pupil.iter().map(|p| p * p).sum();
    let mean = if pupil_diffraction {
        Complex::new(0.0, 0.0)
    } else {
        t.data().iter().zip(&pupil).map(|(t, p)| t * *p * *p).sum::<Complex<f64>>() / area
    };
    let mut buf: Vec<Complex<f64>> = t.data().iter().zip(&pupil).map(|(t, p)| (t - mean) * *p).collect();
    Fft2::<f64>::new(n).forward(&mut buf);
    let pitch = HELIUM_D_M / PUPIL_M;
    let signed = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 };
    let sinc = |x: f64| if x == 0.0 { 1.0 } else { (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x) };
    buf.iter()
        .enumerate()
        .filter_map(|(k, z)| {
            let (my, mx) = (signed(k / n), signed(k % n));
            if my.abs() <= 2.0 && mx.abs() <= 2.0 {
                return None;
            }
            let unfilter = 1.0 / (sinc(my / n as f64) * sinc(mx / n as f64)).powi(2);
            Some((my * pitch, mx * pitch, z.norm_sqr() / ((n * n) as f64 * area) * unfilter))
        })
        .collect()
}

pub(crate) fn drawn_from(samples: &[(f64, f64, f64)], d: Drawn) -> Vec<f64> {
    let mut out = vec![0.0; d.n * d.n];
    for &(ty, tx, e) in samples {
        splat(&mut out, d, ty, tx, e);
    }
    out
}

/// Bin errors, energy error and ΔE* of drawn glare `a` against `b`.
pub(crate) fn compare(a: &[f64], b: &[f64], d: Drawn, reach_deg: f64) -> (f64, f64, f64, f64) {
    let mut edges = vec![0.2f64];
    while edges.last().unwrap() * 2f64.sqrt() < reach_deg {
        edges.push(edges.last().unwrap() * 2f64.sqrt());
    }
    edges.push(reach_deg);
    let bins = edges.len() - 1;
    let (mut sa, mut sb) = (vec![0.0; bins], vec![0.0; bins]);
    let c = (d.n / 2) as f64;
    for k in 0..d.n * d.n {
        let theta = ((k / d.n) as f64 - c).hypot((k % d.n) as f64 - c) * d.pitch.to_degrees();
        if let Some(i) = (0..bins).find(|&i| theta >= edges[i] && theta < edges[i + 1]) {
            sa[i] += a[k];
            sb[i] += b[k];
        }
    }
    let max_bin = sa.iter().zip(&sb).map(|(x, y)| if *y > 0.0 { (x / y - 1.0).abs() } else { 0.0 }).fold(0.0, f64::max);
    let (ea, eb): (f64, f64) = (sa.iter().sum(), sb.iter().sum());
    let (de, vis) = super::accuracy::delta_e(a, b);
    (max_bin, ea / eb - 1.0, de, vis)
}

pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The single tapered window of `n`² (the plugin's drawing before the
/// multi-scale PSF): the built-in glass's patch × pupil, far field in f32,
/// unit sum scaled to the transmitted light, the 5×5 core removed, the cos²
/// taper over the window's outer 40 %. Timed from the sampling to the PSF,
/// as the multi-scale PSF is.
fn single_window(glass: &WiperSystem, n: usize) -> (Vec<(f64, f64, f64)>, f64) {
    let start = Instant::now();
    let pitch_m = PUPIL_M / n as f64;
    let amp = glass.micro_patch_amplitude(glass.default_patch_center_m(), PUPIL_M, n);
    let pupil = masks::disc(n, n as f64, 2);
    let masked: Vec<f64> = amp.iter().zip(&pupil).map(|(a, p)| a * p).collect();
    let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch_m).expect("grid"), &masked).expect("mask");
    let psf = Propagator::<f32>::new(n)
        .expect("plan")
        .psf(&mask.cast::<f32>(), Propagation::try_new(HELIUM_D_M, 0.7).expect("prop"), Method::Fraunhofer)
        .expect("psf");
    let seconds = start.elapsed().as_secs_f64();
    let transmitted = mask.energy() / (pupil.iter().map(|p| p * p).sum::<f64>() * pitch_m * pitch_m);
    let total: f64 = psf.intensity.iter().map(|v| *v as f64).sum();
    let (c, pitch) = (n / 2, psf.angular_pitch_rad());
    let samples = psf
        .intensity
        .iter()
        .enumerate()
        .filter_map(|(k, v)| {
            let (i, j) = (k / n, k % n);
            if i.abs_diff(c) <= 2 && j.abs_diff(c) <= 2 {
                return None;
            }
            let (y, x) = (i as f64 - c as f64, j as f64 - c as f64);
            let r = x.hypot(y) / c as f64;
            let taper = if r <= 0.6 {
                1.0
            } else if r >= 1.0 {
                0.0
            } else {
                (std::f64::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
            };
            Some((y * pitch, x * pitch, *v as f64 / total * transmitted * taper))
        })
        .collect();
    (samples, seconds)
}

/// The sweep: the points and a Markdown section.
pub fn sweep(quick: bool, repeat: usize) -> (Vec<GlarePoint>, String) {
    let glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    let (n_ref, reach_deg) = if quick { (1024, 2.5) } else { (4096, 6.4) };
    let reach = f64::to_radians(reach_deg);
    let with_pupil = reference(&glass, n_ref, true);
    let residue_only = reference(&glass, n_ref, false);
    let drawn = |n: usize| Drawn { n, pitch: 2.0 * reach / n as f64 };
    let mut points = Vec::new();
    let windows: &[usize] = if quick { &[128, 256] } else { &[256, 512, 1024] };
    for &n in windows {
        let times: Vec<f64> = (0..repeat).map(|_| single_window(&glass, n).1).collect();
        let d = drawn(256);
        let (max_bin, energy, de, vis) =
            compare(&drawn_from(&single_window(&glass, n).0, d), &drawn_from(&with_pupil, d), d, reach_deg);
        points.push(GlarePoint {
            label: format!(
                "single window {n}² (tapered, ±{:.2}°; pupil's diffraction drawn)",
                HELIUM_D_M * n as f64 / (2.0 * PUPIL_M) * 57.2958
            ),
            seconds: median(times),
            source_seconds: None,
            max_bin_error: max_bin,
            energy_error: energy,
            delta_e: de,
            delta_e_visible: vis,
        });
    }
    let default = MultiScale { reach_rad: reach, out_n: if quick { 128 } else { 256 }, ..MultiScale::DEFAULT };
    let mut configs: Vec<(String, MultiScale)> = vec![(
        "multi-scale default, pupil's diffraction drawn".into(),
        MultiScale { pupil_diffraction: true, ..default },
    )];
    for rows in [8usize, 16, 32] {
        configs.push((format!("multi-scale, {rows} rows"), MultiScale { line_rows: rows, ..default }));
    }
    for core_n in [64usize, 256] {
        configs.push((format!("multi-scale, core {core_n}²"), MultiScale { core_n, ..default }));
    }
    for out_n in [128usize, 512] {
        configs.push((format!("multi-scale, drawn {out_n}²"), MultiScale { out_n, ..default }));
    }
    for (label, ms) in configs {
        let center = glass.default_patch_center_m();
        let mut times = Vec::new();
        let mut got = None;
        for _ in 0..repeat {
            let start = Instant::now();
            got = Some(multiscale_psf(&glass, center, &ms).expect("a valid sweep point"));
            times.push(start.elapsed().as_secs_f64());
        }
        let got = got.expect("repeat ≥ 1");
        // The same PSF as the plugin pays for it, seen through the default
        // windshield's 60° rake: in the same run, so the two columns compare.
        let view = ObliqueView { incidence_rad: 60f64.to_radians(), azimuth_rad: 0.0 };
        let source: Vec<f64> = (0..repeat)
            .map(|_| {
                let start = Instant::now();
                drawn_source(&glass, center, &ms, view, None).expect("a valid sweep point");
                start.elapsed().as_secs_f64()
            })
            .collect();
        let d = Drawn { n: got.n, pitch: got.angular_pitch_rad };
        let truth = drawn_from(if ms.pupil_diffraction { &with_pupil } else { &residue_only }, d);
        let (max_bin, energy, de, vis) = compare(&got.psf_sr, &truth, d, reach_deg);
        let label = if label.starts_with("multi-scale default") { label } else { format!("{label} (residue only)") };
        points.push(GlarePoint {
            label,
            seconds: median(times),
            source_seconds: Some(median(source)),
            max_bin_error: max_bin,
            energy_error: energy,
            delta_e: de,
            delta_e_visible: vis,
        });
    }
    let mut md = format!(
        "## The glare as drawn (reach {reach_deg}°, against {n_ref}² of the whole pupil)\n\n\
         Each point on the grid it is drawn on, its core left out, against the reference drawn onto the same grid. \
         `bins` is the largest error of the azimuthal mean over half-octave bins from 0.2° to the reach; \
         `energy` the error of the glare there. The multi-scale default: {}² core, {} streak rows, {}² drawn; \
         rows below vary one knob each. Times: one thread's median of {repeat}; `time` is the PSF alone, \
         `per source` what the plugin pays for it on the CPU (the PSF, its oblique view through a 60° rake and \
         its texture with the mip chain; monochrome), in the same run.\n\n\
         | setting | time (ms) | per source (ms) | bins | energy | ΔE* | ΔE* > 2.3 |\n|---|---|---|---|---|---|---|\n",
        default.core_n, default.line_rows, default.out_n
    );
    for p in &points {
        md += &format!(
            "| {} | {:.2} | {} | {:.1} % | {:+.1} % | {:.2} | {:.1} % |\n",
            p.label,
            p.seconds * 1e3,
            p.source_seconds.map_or("–".into(), |s| format!("{:.2}", s * 1e3)),
            100.0 * p.max_bin_error,
            100.0 * p.energy_error,
            p.delta_e,
            100.0 * p.delta_e_visible
        );
    }
    (points, md + "\n")
}
