//! The multi-scale PSF against references independent of its code: the
//! whole 6 mm patch sampled finely enough to hold the reach (4096², ±11.5°,
//! point-sampled so that no filter of ours damps it, one plain FFT), drawn
//! onto the same grid; and the focused observer's geometry on glass whose
//! residue lies only off the pupil's footprint.

use windshield_optics::fft2::Fft2;
use windshield_optics::multiscale::{MultiScale, PatchSampler, multiscale_psf};
use windshield_optics::wiper::WiperSystem;
use windshield_optics::wiper::patch::{PatchSampling, SampleGrid};
use windshield_optics::{Complex, HELIUM_D_M, OpticsError, masks};

/// Half-octave bins from 0.2° to `reach_deg`, degrees.
fn bin_edges(reach_deg: f64) -> Vec<f64> {
    let mut v = vec![0.2];
    while *v.last().unwrap() * 2f64.sqrt() < reach_deg {
        v.push(v.last().unwrap() * 2f64.sqrt());
    }
    v.push(reach_deg);
    v
}

/// Mean of `grid` (n², `pitch_rad`, centre ⌊n/2⌋) over the samples whose
/// centres fall in each bin.
fn binned(grid: &[f64], n: usize, pitch_rad: f64, edges: &[f64]) -> Vec<f64> {
    let (mut sum, mut count) = (vec![0.0; edges.len() - 1], vec![0usize; edges.len() - 1]);
    let c = (n / 2) as f64;
    for (k, v) in grid.iter().enumerate() {
        let theta = ((k / n) as f64 - c).hypot((k % n) as f64 - c) * pitch_rad.to_degrees();
        if let Some(b) = (0..edges.len() - 1).find(|&b| theta >= edges[b] && theta < edges[b + 1]) {
            sum[b] += v;
            count[b] += 1;
        }
    }
    sum.iter().zip(&count).map(|(s, c)| s / *c as f64).collect()
}

/// The reference: the far field of the whole pupil, |FFT|² of the
/// point-sampled patch × disc at 4096² (1.46 µm), in sr⁻¹ per incident
/// light, its core (±2.5 λ/D) left out, splatted bilinearly onto the
/// drawn grid (energy kept): the glare as the multi-scale PSF draws it.
///
/// Its own sampling filters are undone: the disc's area-weighted edge is a
/// box of one pitch, which damps the pupil's diffraction by
/// sinc²(f_xΔx)·sinc²(f_yΔx) (measured on a clean disc against the Airy
/// tail: 0.92 at 4°), and the residue's 1 µm table is seen through a tent
/// of about the same transfer there.
fn reference_on(
    glass: &WiperSystem,
    center: [f64; 2],
    out_n: usize,
    out_pitch: f64,
    pupil_diffraction: bool,
) -> Vec<f64> {
    let (n, pupil_m) = (4096usize, 6e-3);
    let t = glass.micro_patch_sampled(center, pupil_m, n, None, HELIUM_D_M, PatchSampling::Point).unwrap();
    let pupil = masks::disc(n, n as f64, 2);
    let area: f64 = pupil.iter().map(|p| p * p).sum();
    // Without the pupil's own diffraction: the residue's light, the
    // pupil-weighted mean field removed.
    let mean = if pupil_diffraction {
        Complex::new(0.0, 0.0)
    } else {
        t.data().iter().zip(&pupil).map(|(t, p)| t * *p * *p).sum::<Complex<f64>>() / area
    };
    let mut buf: Vec<Complex<f64>> = t.data().iter().zip(&pupil).map(|(t, p)| (t - mean) * *p).collect();
    Fft2::<f64>::new(n).forward(&mut buf);
    let pitch = HELIUM_D_M / pupil_m;
    // |X|²/(N²·Σp²) is the fraction of the incident light per sample.
    let norm = 1.0 / ((n * n) as f64 * area);
    let signed = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 };
    let oc = (out_n / 2) as f64;
    let mut out = vec![0.0; out_n * out_n];
    let sinc = |x: f64| if x == 0.0 { 1.0 } else { (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x) };
    for (k, z) in buf.iter().enumerate() {
        let (my, mx) = (signed(k / n), signed(k % n));
        if my.abs() <= 2.0 && mx.abs() <= 2.0 {
            continue;
        }
        let unfilter = 1.0 / (sinc(my / n as f64) * sinc(mx / n as f64)).powi(2);
        let (fy, fx) = (my * pitch / out_pitch + oc, mx * pitch / out_pitch + oc);
        let (y0, x0) = (fy.floor(), fx.floor());
        for (dy, wy) in [(0.0, 1.0 - (fy - y0)), (1.0, fy - y0)] {
            for (dx, wx) in [(0.0, 1.0 - (fx - x0)), (1.0, fx - x0)] {
                let (y, x) = (y0 + dy, x0 + dx);
                if y >= 0.0 && x >= 0.0 && y < out_n as f64 && x < out_n as f64 {
                    out[y as usize * out_n + x as usize] +=
                        z.norm_sqr() * norm * unfilter * wy * wx / (out_pitch * out_pitch);
                }
            }
        }
    }
    out
}

/// The multi-scale PSF of the built-in patch (a 6 mm pupil at 128², 6.4° of
/// reach, every angle from the footprint) holds the reference's
/// azimuthally averaged glare within 10 % in every half-octave bin from
/// 0.2° to the reach, and its glare energy there within 2 %: the residue's
/// light alone (the default, the pupil's mean field removed from both), and
/// with the clean pupil's diffraction. Measured errors are in
/// docs/ACCURACY.md. The single 256² window it replaces misses the light
/// beyond 0.72° altogether.
#[test]
fn multiscale_psf_matches_a_4096_sampling_of_the_whole_pupil() {
    let glass = WiperSystem::night_after_rain(0x5EED);
    let center = glass.default_patch_center_m();
    for pupil_diffraction in [false, true] {
        let ms = MultiScale { observer_distance_m: 0.0, pupil_diffraction, ..MultiScale::DEFAULT };
        let got = multiscale_psf(&glass, center, &ms).unwrap();
        let (n, pitch) = (got.n, got.angular_pitch_rad);
        let reference = reference_on(&glass, center, n, pitch, pupil_diffraction);
        let edges = bin_edges(ms.reach_rad.to_degrees());
        let (a, b) = (binned(&got.psf_sr, n, pitch, &edges), binned(&reference, n, pitch, &edges));
        let errors: Vec<f64> = a.iter().zip(&b).map(|(g, r)| (1000.0 * (g / r - 1.0)).round() / 10.0).collect();
        eprintln!("pupil diffraction {pupil_diffraction}: bin errors % {errors:?}");
        for (i, (g, r)) in a.iter().zip(&b).enumerate() {
            assert!(
                *r > 0.0 && (g / r - 1.0).abs() <= 0.10,
                "pupil diffraction {pupil_diffraction}, bin {:.2}–{:.2}°: {g:.4e} vs {r:.4e} sr⁻¹",
                edges[i],
                edges[i + 1]
            );
        }
        let energy = |v: &[f64]| {
            let c = (n / 2) as f64;
            v.iter()
                .enumerate()
                .filter(|(k, _)| {
                    let t = ((k / n) as f64 - c).hypot((k % n) as f64 - c) * pitch.to_degrees();
                    t >= 0.2 && t <= ms.reach_rad.to_degrees()
                })
                .map(|(_, v)| v)
                .sum::<f64>()
        };
        let (eg, er) = (energy(&got.psf_sr), energy(&reference));
        eprintln!("energy 0.2°–reach {:+.2} %", 100.0 * (eg / er - 1.0));
        assert!((eg / er - 1.0).abs() <= 0.02, "glare energy 0.2°–reach: {eg:.4e} vs {er:.4e}");
        // What the sampling takes: the whole pupil at 128² and 16 rows of
        // the pupil's width at the reach's pitch (1.32 µm, 4608 samples).
        assert_eq!(got.samples, 128 * 128 + 16 * 4608);
    }
}

/// Glass clean over the pupil's footprint and streaked (a grating of 40 µm
/// period across u, which diffracts to ±0.84°) only from 8 to 20 mm to its
/// right. For the focused observer 0.7 m behind the glass the light seen
/// at θ left the glass 0.7·θ away: the band holding 0.84° takes its light
/// from the streaked glass on the +u side and from clean glass on the −u
/// side, so the glare lies on the +u side alone. Taken from the footprint
/// (d = 0) there is no glare at all.
#[test]
fn the_focused_observer_sees_each_angle_through_the_glass_it_looks_through() {
    struct OffsetGrating;
    impl OffsetGrating {
        fn t(p: [f64; 2]) -> f64 {
            let u = p[0] - 0.5;
            if (8e-3..20e-3).contains(&u) && (u / 40e-6).rem_euclid(1.0) < 0.5 { 0.5 } else { 1.0 }
        }
    }
    impl PatchSampler for OffsetGrating {
        fn sample(
            &self,
            c: [f64; 2],
            size_m: f64,
            n: usize,
            _: PatchSampling,
        ) -> Result<Vec<Complex<f64>>, OpticsError> {
            let pitch = size_m / n as f64;
            Ok((0..n * n)
                .map(|k| {
                    let (i, j) = ((k / n) as f64 - (n / 2) as f64, (k % n) as f64 - (n / 2) as f64);
                    Complex::new(Self::t([c[0] + j * pitch, c[1] - i * pitch]), 0.0)
                })
                .collect())
        }
        fn streak_directions(&self, _: [f64; 2]) -> Vec<[f64; 2]> {
            vec![[1.0, 0.0]]
        }
        fn sample_rows(&self, g: &SampleGrid) -> Result<Vec<Complex<f64>>, OpticsError> {
            Ok((0..g.rows * g.n_along)
                .map(|k| {
                    let x = ((k % g.n_along) as f64 - (g.n_along / 2) as f64) * g.pitch_along_m;
                    let y = ((g.rows / 2) as f64 - (k / g.n_along) as f64) * g.pitch_across_m;
                    let p =
                        [g.center[0] + x * g.along[0] - y * g.along[1], g.center[1] + x * g.along[1] + y * g.along[0]];
                    Complex::new(Self::t(p), 0.0)
                })
                .collect())
        }
    }
    let center = [0.5, 0.4];
    let ms = MultiScale { observer_distance_m: 0.7, reach_rad: 2f64.to_radians(), ..MultiScale::DEFAULT };
    let got = multiscale_psf(&OffsetGrating, center, &ms).unwrap();
    let (n, c) = (got.n, got.n / 2);
    // The light in a strip ±3 samples about the streak's line on one side.
    let side = |psf: &[f64], sign: f64| -> f64 {
        (0..n * n)
            .filter(|k| ((k % n) as f64 - c as f64) * sign > 0.0 && (k / n).abs_diff(c) <= 3)
            .map(|k| psf[k])
            .sum::<f64>()
            * got.angular_pitch_rad.powi(2)
    };
    // The pupil's Airy tail is the same on both sides: the difference is
    // the grating's. One first order of a 0.5/1 square grating carries
    // (0.25·2/π)² = 2.5 % of the light where it covers the glass.
    let excess = side(&got.psf_sr, 1.0) - side(&got.psf_sr, -1.0);
    let first_order = (0.5 / std::f64::consts::PI).powi(2);
    assert!(excess > 0.1 * first_order, "the +u side holds the grating's order: {excess:.3e}");
    let footprint = multiscale_psf(&OffsetGrating, center, &MultiScale { observer_distance_m: 0.0, ..ms }).unwrap();
    let asymmetry = side(&footprint.psf_sr, 1.0) - side(&footprint.psf_sr, -1.0);
    assert!(asymmetry.abs() < 0.02 * excess, "from the clean footprint, no grating: {asymmetry:.3e}");
}

/// Every knob is checked and named.
#[test]
fn bad_multiscale_settings_name_their_field() {
    let glass = WiperSystem::night_after_rain(1);
    for (bad, name) in [
        (MultiScale { pupil_m: 0.0, ..MultiScale::DEFAULT }, "pupil_m"),
        (MultiScale { core_n: 100, ..MultiScale::DEFAULT }, "core_n"),
        (MultiScale { reach_rad: f64::NAN, ..MultiScale::DEFAULT }, "reach_rad"),
        (MultiScale { reach_rad: 1.0, ..MultiScale::DEFAULT }, "reach_rad"),
        (MultiScale { out_n: 0, ..MultiScale::DEFAULT }, "out_n"),
        (MultiScale { sub_n: 8, ..MultiScale::DEFAULT }, "sub_n"),
        (MultiScale { sub_patches: 0, ..MultiScale::DEFAULT }, "sub_patches"),
        (MultiScale { line_rows: 1, ..MultiScale::DEFAULT }, "line_rows"),
        (MultiScale { level_ratio: 1.0, ..MultiScale::DEFAULT }, "level_ratio"),
        (MultiScale { observer_distance_m: -1.0, ..MultiScale::DEFAULT }, "observer_distance_m"),
        (MultiScale { wavelength_m: 0.0, ..MultiScale::DEFAULT }, "wavelength_m"),
    ] {
        let e = multiscale_psf(&glass, glass.default_patch_center_m(), &bad).unwrap_err().to_string();
        assert!(e.contains(name), "{name}: {e}");
    }
}

/// The brightest glare in the outer tenth of the reach, sr⁻¹ (what the
/// plugin's widening judges, with the core at 0).
fn edge_sr(g: &windshield_optics::multiscale::GlareGrid) -> f64 {
    let (n, c) = (g.n, (g.n / 2) as f64);
    let mut edge = 0.0f64;
    for (k, v) in g.psf_sr.iter().enumerate() {
        let (dy, dx) = ((k / n) as f64 - c, (k % n) as f64 - c);
        if (0.9..=1.0).contains(&((dy * dy + dx * dx).sqrt() / c)) {
            edge = edge.max(*v);
        }
    }
    edge
}

/// At a glass point a sweep changes the residue `δ(r)·A(s)` by its
/// deposit `A` alone, and under one blade the transmittance is `1 − δ·A`,
/// so the glare (the mean field removed) and the streaks' brightness at the
/// reach's edge scale as `A²` (what lets the
/// plugin judge a reach after a sweep without measuring it again): on the
/// built-in glass with the blades running, over the sweeps of 4 s at three
/// points, within 3 % wherever the deposit changed (1.5 % when measured
/// over five points and 13 sweeps).
#[test]
fn a_sweep_scales_the_glare_at_the_reach_as_the_deposit_squared() {
    let mut glass = WiperSystem::night_after_rain(masks::BUILT_IN_GLASS_SEED);
    let c = glass.default_patch_center_m();
    let points = [c, [c[0] - 0.2, c[1]], [c[0] + 0.25, c[1] + 0.05]];
    // The deposit of the one wiper whose blade reaches p (each point here
    // lies under one blade).
    let deposit = |glass: &WiperSystem, p: [f64; 2]| -> f64 {
        let under: Vec<f64> = glass
            .wipers()
            .iter()
            .enumerate()
            .filter_map(|(w, wiper)| {
                let (r, frac) = wiper.arm.polar(p);
                let inner = wiper.arm.blade_inner_m;
                let reaches = (inner..=inner + wiper.arm.blade_length_m).contains(&r) && (0.0..=1.0).contains(&frac);
                reaches.then(|| glass.accumulation(w, frac))
            })
            .collect();
        assert_eq!(under.len(), 1, "one blade reaches {p:?}");
        under[0]
    };
    glass.set_mode(windshield_optics::wiper::WiperMode::Low).unwrap();
    let ms = MultiScale::DEFAULT;
    let mut before: Vec<(f64, f64)> =
        points.iter().map(|&p| (edge_sr(&multiscale_psf(&glass, p, &ms).unwrap()), deposit(&glass, p))).collect();
    let mut changed = 0;
    for _ in 0..8 {
        glass.advance(0.5);
        for (p, b) in points.iter().zip(&mut before) {
            let now = (edge_sr(&multiscale_psf(&glass, *p, &ms).unwrap()), deposit(&glass, *p));
            let predicted = (now.1 / b.1).powi(2);
            let actual = now.0 / b.0;
            // Where no blade passed the centre, the glare moves only where
            // one passed the patch's edge (tiny changes; the same bound).
            changed += ((predicted - 1.0).abs() > 1e-6) as usize;
            assert!(
                (actual / predicted - 1.0).abs() < 0.03,
                "at {p:?}: the edge ×{actual:.3}, the deposit² ×{predicted:.3}"
            );
            *b = now;
        }
    }
    assert!(changed >= 6, "the blades changed the deposit at the points {changed} times");
}
