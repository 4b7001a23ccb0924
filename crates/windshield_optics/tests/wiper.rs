//! The wiper model: determinism, frame-rate independence, the residue
//! bounds, incremental = full, orientation of streaks and of their PSF.

use windshield_optics::wiper::texture::ResidueTexture;
use windshield_optics::wiper::{WiperMode, WiperSystem};
use windshield_optics::{Complex, Field, Grid, Method, Propagation, Propagator, masks};

fn both_wipers(seed: u64) -> WiperSystem {
    WiperSystem::try_new(&[WiperSystem::driver_arm(), WiperSystem::passenger_tandem_arm()], [1.4, 0.75], seed).unwrap()
}

fn fnv1a(words: impl Iterator<Item = u64>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for w in words {
        for b in w.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    h
}

/// The golden state: 3 s of high-speed wiping in 1/60 s frames, texture
/// (incremental) and a micro patch. If a change to the model is intended,
/// replace GOLDEN with the value this test prints and say why in the commit.
#[test]
fn golden_hash_of_texture_and_patch() {
    const GOLDEN: u64 = 0xa214_0a6a_870a_86f5;
    let mut s = both_wipers(7);
    s.set_mode(WiperMode::High).unwrap();
    let mut tex = ResidueTexture::try_new(&s, 256, 128).unwrap();
    for _ in 0..180 {
        let seg = s.advance(1.0 / 60.0);
        tex.apply(&s, &seg);
    }
    let patch = s.micro_patch_amplitude([0.45, 0.40], 2e-3, 64);
    let h = fnv1a(tex.amplitude().iter().map(|v| v.to_bits() as u64).chain(patch.iter().map(|v| v.to_bits())));
    assert_eq!(h, GOLDEN, "golden hash changed to {h:#x}: if the model change is intended, set GOLDEN = {h:#x}");
}

#[test]
fn equal_steps_are_bit_identical_and_other_splits_agree() {
    let run = |steps: usize| {
        let mut s = both_wipers(3);
        s.set_mode(WiperMode::Low).unwrap();
        let mut tex = ResidueTexture::try_new(&s, 256, 128).unwrap();
        for _ in 0..steps {
            let seg = s.advance(1.0 / steps as f64 * 2.5);
            tex.apply(&s, &seg);
        }
        (s.micro_patch_amplitude([0.45, 0.40], 3e-3, 128), tex.amplitude().to_vec())
    };
    let (a, ta) = run(60);
    let (b, tb) = run(60);
    assert!(a == b && ta == tb, "same seed and steps must give bit-identical masks");
    let (c, tc) = run(150);
    // Patch: a pure function of the stroke history; the time sums of 60 and
    // 150 steps differ by ~1e-16 s, which moves the blade edge by ~1e-16
    // of the sweep: agreement to 1e-9 except samples on that edge.
    let differ = a.iter().zip(&c).filter(|(x, y)| (*x - *y).abs() > 1e-9).count();
    assert!(differ <= 2, "{differ} patch samples differ between 60 and 150 steps");
    // Texture: f32 blends in a different grouping of passes: ≤ 1e-6.
    let worst = ta.iter().zip(&tc).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 1e-6, "texture differs by {worst:e} between 60 and 150 steps");
}

/// The incremental per-frame texture equals a full evaluation of the state
/// (to f32 rounding of ~100 blends and the 1e-7 history cut: ≤ 1e-5).
#[test]
fn incremental_update_equals_full_recomputation() {
    let mut s = both_wipers(11);
    s.set_mode(WiperMode::High).unwrap();
    let mut tex = ResidueTexture::try_new(&s, 320, 160).unwrap();
    let mut touched = 0usize;
    for frame in 0..400 {
        if frame == 200 {
            s.set_wetness(0.2).unwrap();
        }
        let seg = s.advance(1.0 / 60.0);
        touched += tex.apply(&s, &seg).iter().map(|r| r.area()).sum::<usize>();
    }
    let mut full = tex.clone();
    full.recompute_full(&s);
    let worst = tex.amplitude().iter().zip(full.amplitude()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "incremental vs full: {worst:e}");
    // Per-frame work is the swept wedges, well below a full texture a frame.
    assert!(touched < 400 * 320 * 160 / 4, "touched {touched} texels in 400 frames");
}

/// The full evaluation reads `A(s)` from the chatter cells: it is the
/// strokes' own sum (`WiperSystem::accumulation`, stroke by stroke) times
/// the filtered profile, texel by texel, mid-stroke and parked.
#[test]
fn the_full_texture_is_the_stroke_sum_texel_by_texel() {
    for seconds in [0.0, 0.4] {
        let mut s = both_wipers(9);
        s.set_mode(WiperMode::Low).unwrap();
        s.advance(3.0);
        if seconds == 0.0 {
            s.set_mode(WiperMode::Off).unwrap();
            s.advance(3.0);
        } else {
            s.advance(seconds);
        }
        let (w, h) = (160usize, 80usize);
        let tex = ResidueTexture::try_new(&s, w, h).unwrap();
        let size = s.glass_size_m();
        let footprint = (size[0] / w as f64).max(size[1] / h as f64);
        let profiles: Vec<_> = s.wipers().iter().map(|wp| wp.blade.filtered(footprint)).collect();
        let (mut worst, mut streaked) = (0.0f64, 0);
        for row in 0..h {
            for col in 0..w {
                let p = [(col as f64 + 0.5) * size[0] / w as f64, size[1] - (row as f64 + 0.5) * size[1] / h as f64];
                let want: f64 = s
                    .wipers()
                    .iter()
                    .enumerate()
                    .map(|(k, wp)| {
                        let (r, frac) = wp.arm.polar(p);
                        1.0 - (profiles[k].at(r) * s.accumulation(k, frac)) as f32 as f64
                    })
                    .product();
                let got = tex.amplitude()[row * w + col] as f64;
                worst = worst.max((got - want).abs());
                streaked += (got < 0.999) as usize;
            }
        }
        assert!(streaked > 1000, "{streaked} streaked texels");
        assert!(worst < 1e-6, "{seconds} s into the stroke: {worst:e}");
    }
}

/// The rectangles a sweep changes, without evaluating a texel, are those
/// the incremental update reports, frame by frame (an evaluator that keeps
/// the texture elsewhere relies on them).
#[test]
fn swept_rectangles_are_the_updates_own() {
    let mut s = both_wipers(4);
    s.set_mode(WiperMode::Low).unwrap();
    let mut tex = ResidueTexture::try_new(&s, 256, 128).unwrap();
    let mut frames_with_rects = 0;
    for _ in 0..90 {
        let seg = s.advance(1.0 / 30.0);
        let predicted = tex.swept_rects(&s, &seg);
        assert_eq!(tex.apply(&s, &seg), predicted);
        frames_with_rects += usize::from(!predicted.is_empty());
    }
    assert!(frames_with_rects > 60, "the blades swept on {frames_with_rects} of 90 frames");
}

#[test]
fn a_parked_wiper_changes_nothing_and_residue_stays_where_blades_passed() {
    let mut s = WiperSystem::night_after_rain(5);
    let before = s.micro_patch_amplitude([0.45, 0.40], 2e-3, 64);
    let tex = ResidueTexture::try_new(&s, 256, 128).unwrap();
    let seg = s.advance(10.0);
    assert!(seg.is_empty(), "an Off system sweeps nothing");
    let mut after = tex.clone();
    assert!(after.apply(&s, &seg).is_empty());
    assert_eq!(after, tex);
    assert_eq!(before, s.micro_patch_amplitude([0.45, 0.40], 2e-3, 64));
    // Outside every blade's annular sector the glass is clean: amplitude 1.
    for row in 0..128 {
        for col in 0..256 {
            let p = tex.texel_center_m(row, col);
            let reached = s.wipers().iter().any(|w| {
                let (r, frac) = w.arm.polar(p);
                let h = (1.4f64 / 256.0).max(0.75 / 128.0);
                r >= w.blade.inner_m() - h
                    && r <= w.blade.inner_m() + w.blade.length_m() + h
                    && (-0.01..=1.01).contains(&frac)
            });
            if !reached {
                assert_eq!(tex.amplitude()[row * 256 + col], 1.0, "residue at unreached texel ({row}, {col})");
            }
        }
    }
}

/// ρ ∈ [0, 1] after every step and each pass moves ρ by at most max(g, e)
/// (the paper's per-step bound in its continuous form); also after two
/// simulated hours on high (no drift).
#[test]
fn residue_bounds_hold_at_every_step_and_after_hours() {
    let mut s = both_wipers(9);
    s.set_mode(WiperMode::High).unwrap();
    let mut tex = ResidueTexture::try_new(&s, 128, 64).unwrap();
    for frame in 0..240 {
        s.set_wetness(if frame % 100 < 50 { 1.0 } else { 0.0 }).unwrap();
        let before: Vec<Vec<f32>> = (0..2).map(|w| tex.layer(w).to_vec()).collect();
        let seg = s.advance(1.0 / 30.0);
        tex.apply(&s, &seg);
        let bound = seg.iter().map(|g| g.stroke.deposit.max(g.stroke.removal)).fold(0.0, f64::max);
        let passes = seg.len().max(1) as f64;
        for (w, old) in before.iter().enumerate() {
            for (a, b) in old.iter().zip(tex.layer(w)) {
                assert!((0.0..=1.0).contains(b), "rho {b} out of [0, 1]");
                assert!(
                    ((b - a).abs() as f64) <= bound * passes + 1e-6,
                    "step of {} > {bound} x {passes}",
                    (b - a).abs()
                );
            }
        }
    }
    for _ in 0..7200 {
        s.advance(1.0);
    }
    let p = s.micro_patch_amplitude([0.45, 0.40], 2e-3, 128);
    assert!(p.iter().all(|a| (0.0..=1.0).contains(a)), "amplitude left [0, 1] after 2 h");
    assert!(p.iter().any(|a| *a < 0.99), "the glass still carries residue after 2 h");
}

/// Direction of the dominant gradient of an image (structure tensor), in
/// image coordinates (x right, y down), radians modulo π.
fn dominant_gradient_angle(img: &[f64], n: usize) -> f64 {
    let (mut jxx, mut jxy, mut jyy) = (0.0, 0.0, 0.0);
    for y in 1..n - 1 {
        for x in 1..n - 1 {
            let gx = 0.5 * (img[y * n + x + 1] - img[y * n + x - 1]);
            let gy = 0.5 * (img[(y + 1) * n + x] - img[(y - 1) * n + x]);
            jxx += gx * gx;
            jxy += gx * gy;
            jyy += gy * gy;
        }
    }
    0.5 * (2.0 * jxy).atan2(jxx - jyy)
}

fn angle_between_mod_pi(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

/// Streaks follow the arc, so their gradients point along the radius from
/// the pivot; the PSF's long axis (second moments) is along that radius.
#[test]
fn streaks_follow_the_arc_and_the_psf_is_elongated_along_the_radius() {
    let s = WiperSystem::night_after_rain(1);
    // Reached by the driver's blade only (the passenger's reaches 0.60 m).
    let center = s.default_patch_center_m();
    let passenger = s.wipers()[1].arm.pivot_m;
    assert!(((center[0] - passenger[0]).hypot(center[1] - passenger[1])) > 0.62);
    let pivot = s.wipers()[0].arm.pivot_m;
    // Radius direction in image coordinates (v up → y down).
    let radial = (-(center[1] - pivot[1])).atan2(center[0] - pivot[0]);
    // Central differences are anisotropic for streaks only a few samples
    // wide (they pull the angle towards the grid axes: 3.6° at 11.7 µm
    // pitch), so the spatial structure tensor is taken at 2 µm pitch, where
    // that bias is 0.9° (measured); bound 2°.
    let (n, size) = (512, 1e-3);
    let grad = dominant_gradient_angle(&s.micro_patch_amplitude(center, size, n), n);
    let off = angle_between_mod_pi(grad, radial).to_degrees();
    assert!(off < 2.0, "streak gradients {off:.2}° off the radius");

    // The PSF's second moments are the exact (spectral) structure tensor.
    let (n, size) = (256, 3e-3);
    let amp = s.micro_patch_amplitude(center, size, n);

    let pupil = masks::disc(n, n as f64, 4);
    let masked: Vec<f64> = amp.iter().zip(&pupil).map(|(a, p)| a * p).collect();
    let field = Field::try_from_amplitude(Grid::try_new(n, size / n as f64).unwrap(), &masked).unwrap();
    let psf = Propagator::<f64>::new(n)
        .unwrap()
        .psf(&field, Propagation::try_new(550e-9, 1.0).unwrap(), Method::Fraunhofer)
        .unwrap();
    let c = (n / 2) as f64;
    let (mut mxx, mut mxy, mut myy) = (0.0, 0.0, 0.0);
    for (i, v) in psf.intensity.iter().enumerate() {
        let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
        mxx += v * x * x;
        mxy += v * x * y;
        myy += v * y * y;
    }
    let long_axis = 0.5 * (2.0 * mxy).atan2(mxx - myy);
    let off = angle_between_mod_pi(long_axis, radial).to_degrees();
    assert!(off < 2.0, "PSF long axis {off:.2}° off the radius");
    let (l1, l2) = {
        let t = 0.5 * (mxx + myy);
        let d = (0.25 * (mxx - myy).powi(2) + mxy * mxy).sqrt();
        (t + d, t - d)
    };
    assert!(l1 > 1.5 * l2, "PSF must be elongated: moments {l1:e} vs {l2:e}");
}

#[test]
fn bad_wiper_values_are_refused_with_their_names() {
    let mut arm = WiperSystem::driver_arm();
    arm.blade_length_m = 3.0;
    let e = WiperSystem::try_new(&[arm], [1.4, 0.75], 1).unwrap_err().to_string();
    assert!(e.contains("blade_length_m") && e.contains("0.1 and 1.2"), "{e}");
    let mut arm = WiperSystem::driver_arm();
    arm.sweep_rad = f64::NAN;
    assert!(WiperSystem::try_new(&[arm], [1.4, 0.75], 1).unwrap_err().to_string().contains("sweep_rad"));
    let mut s = both_wipers(1);
    assert!(s.set_mode(WiperMode::Intermittent { pause_s: 0.0 }).unwrap_err().to_string().contains("pause_s"));
    assert_eq!(s.mode(), WiperMode::Off, "a refused mode keeps the old one");
    assert!(s.set_wetness(-0.1).unwrap_err().to_string().contains("wetness"));
    let mut out = vec![];
    assert!(s.try_advance(f64::INFINITY, &mut out).unwrap_err().to_string().contains("dt_s"));
    assert!(s.micro_patch([0.45, 0.40], 6e-3, 1, None, 550e-9).is_err());
    assert!(s.micro_patch([5.0, 0.40], 6e-3, 64, None, 550e-9).unwrap_err().to_string().contains("patch_u_m"));
}

#[test]
fn intermittent_mode_pauses_and_film_adds_phase() {
    let mut s = both_wipers(2);
    s.set_mode(WiperMode::Intermittent { pause_s: 3.0 }).unwrap();
    s.advance(1.5); // one low cycle is 1.5 s
    s.advance(0.01);
    assert!(s.current_stroke().is_none(), "paused after one cycle");
    s.advance(3.0);
    assert!(s.current_stroke().is_some(), "wiping again after the pause");
    let film =
        s.micro_patch([0.45, 0.40], 1e-3, 32, Some(windshield_optics::wiper::patch::Film::WATER), 550e-9).unwrap();
    let plain = s.micro_patch([0.45, 0.40], 1e-3, 32, None, 550e-9).unwrap();
    for (a, b) in film.data().iter().zip(plain.data()) {
        assert!((a.norm() - b.norm()).abs() < 1e-12, "the film changes phase, not amplitude");
    }
    assert!(film.data().iter().any(|z| z.im.abs() > 1e-3), "the film delays the phase");
}

/// The micro patch's fast path (tabulated accumulation, series angle,
/// skipped wipers) against the exact point-by-point evaluation, both in the
/// overlap of the two sweeps and mid-stroke with the blade edge inside the
/// patch: ≤ 1e-6 everywhere.
#[test]
fn micro_patch_matches_pointwise_evaluation() {
    let mut s = both_wipers(4);
    s.set_mode(WiperMode::Low).unwrap();
    // 6.3 s: 0.3 s into an outward stroke, the blade mid-glass.
    s.advance(6.3);
    for (center, size, n) in [([0.45, 0.40], 2e-3, 64), ([0.30, 0.45], 6e-3, 96)] {
        let fast = s.micro_patch_amplitude(center, size, n);
        let pitch = size / n as f64;
        let c = (n / 2) as f64;
        let mut bad = 0;
        for i in 0..n {
            for j in 0..n {
                let p = [center[0] + (j as f64 - c) * pitch, center[1] - (i as f64 - c) * pitch];
                if (fast[i * n + j] - s.amplitude(p, pitch)).abs() > 1e-6 {
                    bad += 1;
                }
            }
        }
        assert_eq!(bad, 0, "samples of the {n}² patch at {center:?} differ by > 1e-6");
    }
}

/// The texture's tabulated footprint filter (1/16 texel steps) against the
/// exact one: measured max 2.3e-4 in ρ here (the display view; micro
/// patches use the exact filter); bound 5e-4.
#[test]
fn texture_filter_table_matches_the_exact_filter() {
    let s = WiperSystem::night_after_rain(3);
    let tex = ResidueTexture::try_new(&s, 256, 128).unwrap();
    let h = (1.4f64 / 256.0).max(0.75 / 128.0);
    let mut worst = 0.0f64;
    for row in 0..128 {
        for col in 0..256 {
            let p = tex.texel_center_m(row, col);
            for w in 0..2 {
                worst = worst.max((tex.layer(w)[row * 256 + col] as f64 - s.residue(w, p, h)).abs());
            }
        }
    }
    println!("texture filter table vs exact: max {worst:.3e}");
    assert!(worst < 5e-4, "{worst:e}");
}

/// `micro_patch_into` gives `micro_patch`'s values bit for bit, with and
/// without a film, into a buffer of any earlier size; a refused patch leaves
/// zeros on the buffer's old grid.
#[test]
fn micro_patch_into_reuses_the_buffer_and_gives_the_same_values() {
    use windshield_optics::wiper::patch::{Film, PatchSampling};
    let s = both_wipers(7);
    let mut out = Field::zeros(Grid::try_new(16, 1e-4).unwrap());
    for (n, film) in [(64, None), (128, Some(Film::WATER)), (32, None)] {
        let want = s.micro_patch([0.45, 0.40], 2e-3, n, film, 550e-9).unwrap();
        s.micro_patch_into([0.45, 0.40], 2e-3, n, film, 550e-9, PatchSampling::Tent, &mut out).unwrap();
        assert_eq!(out, want, "{n}² patch, film {film:?}");
    }
    let old = out.grid();
    let e = s.micro_patch_into([9.0, 0.40], 2e-3, 64, None, 550e-9, PatchSampling::Tent, &mut out).unwrap_err();
    assert!(e.to_string().contains("patch_u_m"), "{e}");
    assert_eq!(out.grid(), old);
    assert!(out.data().iter().all(|z| z.norm() == 0.0), "zeros after a refusal");
}

/// An `f32` patch is the `f64` patch rounded once per component, with and
/// without a film, mid-stroke and parked; a refused `f32` patch leaves zeros
/// on the buffer's old grid.
#[test]
fn an_f32_micro_patch_is_the_f64_patch_rounded() {
    use windshield_optics::wiper::patch::{Film, PatchSampling};
    // The built-in glass: residue left by the last strokes, parked.
    let mut s = WiperSystem::night_after_rain(5);
    let center = s.default_patch_center_m();
    let mut out = Field::<f32>::zeros(Grid::try_new(8, 1e-4).unwrap());
    for advance_s in [0.0, 7.3] {
        if advance_s > 0.0 {
            s.set_mode(WiperMode::Low).unwrap();
            s.advance(advance_s);
            assert!(s.current_stroke().is_some(), "a stroke is in progress");
        }
        for (n, film, sampling) in [
            (64, None, PatchSampling::Tent),
            (96, Some(Film::WATER), PatchSampling::Tent),
            (64, None, PatchSampling::Point),
        ] {
            let want = s.micro_patch_sampled(center, 3e-3, n, film, 550e-9, sampling).unwrap();
            s.micro_patch_into(center, 3e-3, n, film, 550e-9, sampling, &mut out).unwrap();
            assert_eq!(out.grid(), want.grid());
            let rounded = |z: &Complex<f64>| (z.re as f32, z.im as f32);
            let differ = out.data().iter().zip(want.data()).filter(|(a, b)| (a.re, a.im) != rounded(b)).count();
            assert_eq!(differ, 0, "{n}² patch, film {film:?}, {sampling:?}, after {advance_s} s");
            // Not a patch of zeros: the residue is in it.
            assert!(want.data().iter().any(|z| z.norm() < 0.99), "residue in the patch");
        }
    }
    let old = out.grid();
    let e = s.micro_patch_into([center[0], -1.0], 3e-3, 64, None, 550e-9, PatchSampling::Tent, &mut out).unwrap_err();
    assert!(e.to_string().contains("patch_v_m"), "{e}");
    assert_eq!(out.grid(), old);
    assert!(out.data().iter().all(|z| z.norm() == 0.0), "zeros after a refusal");
}

/// The model `wiper::patch_layout` states for evaluators outside the crate
/// (the plugin's GPU kernel), evaluated here from its words alone in f64,
/// straight (no tables, the profile's sums from the blade's inner end,
/// `A(s)` summed over the chatter terms at every sample), matches
/// `micro_patch`: a second implementation of the residue that the GPU's
/// parity tests can lean on. Mid-stroke, so the stroke in progress is in it.
#[test]
fn the_patch_layout_model_reproduces_the_micro_patch() {
    use windshield_optics::rng::hash_unit;
    use windshield_optics::wiper::blade::value_noise;
    let mut wipers = both_wipers(3);
    wipers.set_mode(WiperMode::Low).unwrap();
    wipers.advance(7.3);
    assert!(wipers.current_stroke().is_some(), "a stroke is in progress");
    let n = 64;
    // A point both blades swept, off the default centre.
    let center = [0.86, 0.30];
    let size_m = 2e-3;
    let layout = wipers.micro_patch_layout(center, size_m, n).unwrap();
    let want = wipers.micro_patch(center, size_m, n, None, 550e-9).unwrap();
    let h_cells = layout.filter_half_width_m / 1e-6;
    let profiles: Vec<(Vec<f64>, Vec<f64>)> = wipers
        .wipers()
        .iter()
        .map(|w| {
            // I₁ and I₂ in cell units from 0 at the inner end.
            let c: Vec<f64> = w.blade.cell_means().collect();
            let mut i1 = vec![0.0; c.len() + 1];
            for k in 0..c.len() {
                i1[k + 1] = i1[k] + c[k];
            }
            let mut i2 = vec![0.0; c.len() + 1];
            for k in 0..c.len() {
                i2[k + 1] = i2[k] + 0.5 * (i1[k] + i1[k + 1]);
            }
            (i1, i2)
        })
        .collect();
    let filtered = |(i1, i2): &(Vec<f64>, Vec<f64>), x: f64| {
        let cells = (i2.len() - 1) as f64;
        if !(x > -h_cells && x < cells + h_cells) {
            return 0.0;
        }
        // Ĩ₂, 0 below the blade and continued linearly beyond it.
        let at = |y: f64| {
            if y <= 0.0 {
                return 0.0;
            }
            if y >= cells {
                return i2[i2.len() - 1] + i1[i1.len() - 1] * (y - cells);
            }
            let k = y.floor() as usize;
            i2[k] + (y - k as f64) * (i2[k + 1] - i2[k])
        };
        ((at(x + h_cells) - 2.0 * at(x) + at(x - h_cells)) / (h_cells * h_cells)).clamp(0.0, 1.0)
    };
    let pitch = size_m / n as f64;
    let mut worst = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            let o = [(j as f64 - (n / 2) as f64) * pitch, ((n / 2) as f64 - i as f64) * pitch];
            let mut amp = 1.0;
            for (w, pw) in layout.wipers.iter().enumerate() {
                if pw.misses {
                    continue;
                }
                let e = pw.toward_center;
                let along = pw.center_radius_m + o[0] * e[0] + o[1] * e[1];
                let across = e[0] * o[1] - e[1] * o[0];
                let r = along.hypot(across);
                let s = pw.center_fraction + (across / along).atan() * pw.inv_sweep_per_rad;
                if !(0.0..=1.0).contains(&s) {
                    continue;
                }
                let chatter = |seed: u64| 0.7 + 0.3 * value_noise(seed, s * pw.chatter_cells_per_fraction);
                let mut a: f64 = wipers.chatter_terms(w).iter().map(|t| t.weight * chatter(t.seed)).sum();
                if let Some(c) = pw.current {
                    let passed = if c.outward { s <= c.reached } else { s >= c.reached };
                    if passed {
                        a = c.deposit * chatter(c.seed) + (1.0 - c.removal) * a;
                    }
                }
                amp *= 1.0 - filtered(&profiles[w], (r - pw.blade_inner_m) / 1e-6) * a;
            }
            worst = worst.max((amp - want.data()[i * n + j].re).abs());
        }
    }
    // The CPU's tables: A(s) interpolated between 257 points (~1e-9) and
    // the tent filter's second difference, rounded at a few ε·I₂/h².
    assert!(worst < 1e-6, "the stated model differs from micro_patch by {worst:e}");
    // hash_unit is the chatter's hash: the stated model names it.
    assert_eq!(value_noise(9, 2.0), hash_unit(9, 2));
}

/// Equal history revisions mean equal histories: a clone keeps its
/// system's revision until either completes a stroke; every completed
/// stroke and every new system takes a new one, while motion within a
/// stroke keeps it.
#[test]
fn the_history_revision_changes_with_each_completed_stroke_only() {
    let mut glass = WiperSystem::night_after_rain(3);
    let other = WiperSystem::night_after_rain(3);
    assert_ne!(glass.history_revision(), other.history_revision(), "two systems, two revisions");
    let copy = glass.clone();
    assert_eq!(copy.history_revision(), glass.history_revision());
    glass.set_mode(WiperMode::High).unwrap();
    let (mut changes, mut strokes) = (0, 0);
    let mut last =
        (glass.history_revision(), (0..glass.wipers().len()).map(|w| glass.chatter_terms(w)).collect::<Vec<_>>());
    for _ in 0..600 {
        glass.advance(1.0 / 60.0);
        let now =
            (glass.history_revision(), (0..glass.wipers().len()).map(|w| glass.chatter_terms(w)).collect::<Vec<_>>());
        if now.0 == last.0 {
            assert_eq!(now.1, last.1, "the same revision, the same chatter terms");
        } else {
            changes += 1;
        }
        strokes += (now.1 != last.1) as usize;
        last = now;
    }
    assert!(strokes > 0, "ten seconds of wiping complete strokes");
    assert_eq!(changes, strokes, "a new revision for each change of the history, and only then");
    assert_ne!(copy.history_revision(), glass.history_revision(), "the clone kept the old one");
}

#[test]
fn residue_is_present_exactly_where_the_accumulation_is_positive() {
    // A clean system, mid-stroke (the stroke in progress across the sweep),
    // parked after hours, and each wiper: the early-out test against the sum.
    let mut wipers = both_wipers(11);
    let mut checked = [0usize; 2];
    let mut check = |w: &WiperSystem, label: &str| {
        for k in 0..=400 {
            let frac = -0.05 + 1.1 * k as f64 / 400.0;
            for i in 0..w.wipers().len() {
                let want = w.accumulation(i, frac) > 0.0;
                assert_eq!(w.has_residue_at(i, frac), want, "{label}, wiper {i}, fraction {frac}");
                checked[want as usize] += 1;
            }
        }
    };
    check(&wipers, "before any stroke");
    wipers.set_mode(WiperMode::Low).expect("valid");
    for step in 0..12 {
        wipers.advance(0.37);
        check(&wipers, &format!("step {step}"));
    }
    wipers.set_mode(WiperMode::Off).expect("valid");
    wipers.advance(3600.0);
    check(&wipers, "parked an hour");
    assert!(checked[0] > 100 && checked[1] > 1000, "both answers were checked: {checked:?}");
}
