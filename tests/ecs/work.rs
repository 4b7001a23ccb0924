//! What the plugin recomputes, when, and what it counts of its cost: PSFs
//! only where a source, a setting or the glass calls for one, the reach
//! widened for bright sources, the CPU time and the diagnostics.

use super::*;

#[test]
fn the_plugin_loads_without_a_render_app_and_streaked_glass_makes_glare_at_once() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let _ = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    let glare = app.world().get::<VisibleGlare>(cam).unwrap();
    assert_eq!(glare.sources.len(), 1);
    let psf = glare.sources[0].psf.as_ref().unwrap();
    assert_eq!(psf.n, 256);
    let total: f64 = psf.intensity.iter().map(|v| *v as f64).sum();
    assert!((total - 1.0).abs() < 1e-4, "normalised PSF sums to {total}");
    assert!(psf.intensity.iter().all(|v| v.is_finite()));
    // The default glass is streaked: the PSF is not a clean pupil's, it
    // spreads light away from the core (the centre sample of a multi-scale
    // PSF): 1.6 % of what passes on the built-in patch, 1 % and more here.
    let c = psf.n / 2;
    let glare = 1.0 - psf.intensity[c * psf.n + c] as f64;
    assert!(glare > 0.01 && glare < 0.2, "glare holds {glare} of the light");
    let bytes = mask_bytes(&app, cam);
    assert_eq!(bytes.len(), 1024 * 512 * 4, "R32Float mask of mask_size");
}

#[test]
fn cpu_time_counts_the_psf_jobs_and_the_systems_without_waits() {
    let mut app = app();
    app.insert_resource(PsfScheduling::WithinFrame);
    let cam = camera(&mut app, Windshield { glare_reach_rad: 0.0, ..default() });
    // The first frame builds the residue (20 s of pre-streaking, counted
    // too); the light comes after it.
    app.update();
    let setup = stats(&app, cam).cpu_time_s;
    let _ = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    let mut psf_frame = None;
    for _ in 0..10 {
        app.update();
        let s = stats(&app, cam);
        if s.psfs_completed == 1 {
            let glare = app.world().get::<VisibleGlare>(cam).unwrap();
            psf_frame = Some((s, glare.sources[0].psf.clone().unwrap()));
            break;
        }
    }
    let (s, psf) = psf_frame.expect("a PSF within 10 frames");
    // The job's thread CPU time: positive, not more than its wall time.
    assert!(psf.cpu_s > 0.0 && psf.cpu_s <= psf.compute_s * 1.01 + 1e-3, "{} vs {}", psf.cpu_s, psf.compute_s);
    assert!(s.cpu_time_s >= psf.cpu_s, "the frame's {} s holds the job's {} s", s.cpu_time_s, psf.cpu_s);
    // The PSF counters: its thread CPU time (a share of the frame's) and
    // its wall time apart.
    assert_eq!((s.psf_cpu_time_s, s.psf_wall_time_s), (psf.cpu_s, psf.compute_s));
    assert!(s.psf_cpu_time_s <= s.cpu_time_s, "{} of {} s", s.psf_cpu_time_s, s.cpu_time_s);
    // The main thread waited for the job (`WithinFrame`): the wait is not
    // CPU time, so the frame counts about the job's time, not twice it.
    assert!(s.cpu_time_s < 2.0 * psf.cpu_s + 0.05, "{} s for a {} s job", s.cpu_time_s, psf.cpu_s);
    app.update();
    let still = stats(&app, cam);
    assert_eq!(still.psfs_started, 0);
    assert!(still.cpu_time_s > 0.0 && still.cpu_time_s < psf.cpu_s, "systems alone: {} s", still.cpu_time_s);
    assert!(setup > still.cpu_time_s, "building the residue ({setup} s) is counted");
    assert_eq!((still.gpu_readbacks, still.gpu_dispatches, still.gpu_upload_bytes), (0, 0, 0));
}

#[test]
fn a_static_scene_does_no_psf_work_after_the_first_frames_and_moving_one_light_recomputes_only_it() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let a = light(&mut app, Vec3::new(-1.0, 0.0, -30.0));
    let _b = light(&mut app, Vec3::new(1.0, 0.2, -30.0));
    let first = settle(&mut app, cam);
    assert_eq!(first.psfs_started, 2);
    for _ in 0..20 {
        app.update();
        let s = stats(&app, cam);
        assert_eq!((s.psfs_started, s.sources_visible), (0, 2), "static scene: cached PSFs only");
    }
    // Move light a far enough that its ray crosses the glass elsewhere.
    *app.world_mut().get_mut::<GlobalTransform>(a).unwrap() =
        GlobalTransform::from_translation(Vec3::new(-8.0, 1.0, -30.0));
    app.update();
    assert_eq!(stats(&app, cam).psfs_started, 1, "only the moved light's PSF is recomputed");
    settle(&mut app, cam);
    // Behind the camera: culled, its cache dropped, no work.
    *app.world_mut().get_mut::<GlobalTransform>(a).unwrap() =
        GlobalTransform::from_translation(Vec3::new(0.0, 0.0, 30.0));
    app.update();
    let s = stats(&app, cam);
    assert_eq!((s.sources_visible, s.sources_culled, s.psfs_started), (1, 1, 0));
}

/// The glass tolerance is a setting: a light whose ray moves about 0.8 mm
/// on the glass (3.4 cm sideways at 30 m, seen from 0.7 m) keeps its PSF
/// under the default quarter pupil (1.5 mm) and gets a new one under 0.05
/// pupil (0.3 mm). Its incidence changes by 0.07°, under the 0.5° tolerance.
#[test]
fn the_glass_tolerance_decides_when_a_moving_source_is_recomputed() {
    for (tolerance, recomputed) in [(0.25, 0), (0.05, 1)] {
        let mut app = app();
        let cam = camera(&mut app, Windshield { glass_tolerance_pupils: tolerance, ..default() });
        let a = light(&mut app, Vec3::new(-1.0, 0.0, -30.0));
        settle(&mut app, cam);
        *app.world_mut().get_mut::<GlobalTransform>(a).unwrap() =
            GlobalTransform::from_translation(Vec3::new(-1.034, 0.0, -30.0));
        app.update();
        assert_eq!(stats(&app, cam).psfs_started, recomputed, "tolerance {tolerance} pupils");
    }
}

#[test]
fn toggling_a_setting_recomputes_exactly_what_depends_on_it() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    light(&mut app, Vec3::new(2.0, 0.5, -30.0));
    settle(&mut app, cam);
    app.world_mut().get_mut::<Windshield>(cam).unwrap().method = GlareMethod::Fresnel;
    app.update();
    let s = stats(&app, cam);
    assert_eq!((s.psfs_started, s.mask_texels_written), (2, 0), "method: every PSF, no mask");
    settle(&mut app, cam);
    app.world_mut().get_mut::<Windshield>(cam).unwrap().mask_size = UVec2::new(256, 128);
    app.update();
    let s = stats(&app, cam);
    assert_eq!(s.psfs_started, 0, "mask size: no PSF depends on the texture");
    assert_eq!(mask_bytes(&app, cam).len(), 256 * 128 * 4);
    app.world_mut().get_mut::<Windshield>(cam).unwrap().source_threshold_lm = 1e6;
    app.update();
    let s = stats(&app, cam);
    assert_eq!((s.sources_visible, s.sources_culled, s.psfs_started), (0, 2, 0), "threshold: too faint");
}

/// A source that moves every frame (a passing car) still gets PSFs: running
/// computations are not cancelled by newer inputs.
#[test]
fn a_source_moving_every_frame_still_gets_psfs() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let car = light(&mut app, Vec3::new(-3.0, 0.0, -30.0));
    let mut completed = 0;
    // Frames until three PSFs finished, however long the machine takes
    // (two minutes at most, as `settle`): the other tests of this binary
    // share its two cores, so a count of frames is no bound.
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    let mut frame = 0u32;
    while std::time::Instant::now() < deadline {
        let x = -3.0 + 0.02 * (frame % 600) as f32;
        frame += 1;
        *app.world_mut().get_mut::<GlobalTransform>(car).unwrap() =
            GlobalTransform::from_translation(Vec3::new(x, 0.0, -30.0));
        app.update();
        completed += stats(&app, cam).psfs_completed;
        if completed >= 3 {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(completed >= 3, "only {completed} PSFs finished for a moving source");
    assert!(app.world().get::<VisibleGlare>(cam).unwrap().sources[0].psf.is_some());
}

/// Every diagnostic the plugin publishes is registered (Bevy drops
/// measurements of unregistered paths), the GPU times included.
#[test]
fn every_published_diagnostic_is_registered_and_measured() {
    use bevy::diagnostic::DiagnosticsStore;
    use bevy_windshield_diffraction::stats::{DIAGNOSTICS, PSF_GPU_FFT_TIME, PSF_GPU_TIME};
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    let store = app.world().resource::<DiagnosticsStore>();
    for path in [PSF_GPU_TIME, PSF_GPU_FFT_TIME].iter().chain(DIAGNOSTICS.iter().map(|(p, _)| p)) {
        let d = store.get(path).unwrap_or_else(|| panic!("{path} is not registered"));
        assert!(d.measurement().is_some(), "{path} has no measurement");
    }
}

/// Two settings that differ only in fields a packed key once XOR-ed
/// together (air temperature 15 °C with no water vapour, and 11 °C with
/// 2.9e-42 Pa: the same bits after the XOR) get different PSFs: the cache
/// compares every field.
#[test]
fn settings_that_differ_in_any_field_never_share_a_cached_psf() {
    let mut app = app();
    let a = Windshield { air_temperature_c: 15.0, air_water_vapour_pa: 0.0, ..Windshield::default() };
    let b = Windshield { air_temperature_c: 11.0, air_water_vapour_pa: f32::from_bits(1 << 11), ..a.clone() };
    assert!(b.validate().is_ok());
    // The collision the old key had: temperature bits ^ (vapour bits << 11).
    let packed =
        |w: &Windshield| w.air_temperature_c.to_bits() as u64 ^ ((w.air_water_vapour_pa.to_bits() as u64) << 11);
    assert_eq!(packed(&a), packed(&b), "the two settings collide under the packed key");
    let cam = camera(&mut app, a);
    light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    *app.world_mut().get_mut::<Windshield>(cam).unwrap() = b;
    let redo = settle(&mut app, cam);
    assert_eq!(redo.psfs_started, 1, "the changed air recomputes the light's PSF");
}

/// A source whose streak is still visible where its PSF ends (brighter than
/// one 8-bit step after the camera's exposure) gets its reach doubled (the
/// drawn grid with it, at the same pitch), up to 20°: a lamp of 2·10⁶ lm
/// 30 m ahead (180 lux at the eye) is drawn out to 12.8° on a 512² grid,
/// where its streak has fallen below that step (measured: 4·10⁻⁵ against
/// 1.2·10⁻³ at 6.4°), and stays there; a 500 lm lamp keeps the default.
#[test]
fn a_bright_source_gets_a_wider_reach_and_a_dim_one_does_not() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let spawn = |app: &mut App, lm: f32, x: f32| {
        app.world_mut()
            .spawn((
                PointLight { intensity: lm, ..default() },
                GlobalTransform::from_translation(Vec3::new(x, -0.5, -30.0)),
            ))
            .id()
    };
    let bright = spawn(&mut app, 2e6, -1.5);
    let dim = spawn(&mut app, 500.0, 1.5);
    settle(&mut app, cam);
    // Each widening is a new PSF, computed in the background: wait for the
    // second (two minutes at most, the tests running side by side).
    let n_of = |app: &App, e: Entity| {
        let glare = app.world().get::<VisibleGlare>(cam).unwrap();
        glare.sources.iter().find(|s| s.entity == e).and_then(|s| s.psf.as_ref()).map(|p| p.n)
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while n_of(&app, bright) != Some(512) && std::time::Instant::now() < deadline {
        app.update();
        std::thread::sleep(Duration::from_millis(5));
    }
    for _ in 0..3 {
        settle(&mut app, cam);
        app.update();
    }
    let n_of = |e: Entity| n_of(&app, e);
    assert_eq!(n_of(dim), Some(256), "the dim lamp keeps the default reach");
    assert_eq!(n_of(bright), Some(512), "the bright lamp's reach doubled once, and no more");
}

/// A source's reach is judged by its first PSF at that reach (since its
/// glass point was last swept), on the CPU path as on the GPU's, where a
/// moving source's later PSFs read nothing back: moved along the glass, its
/// next PSF at the same reach keeps the first's edge and peak for the
/// judgement, though its own edge differs.
#[test]
fn a_moved_source_is_judged_by_its_first_psf_at_its_reach() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let lamp = light(&mut app, Vec3::new(-1.0, -0.3, -30.0));
    settle(&mut app, cam);
    let read = |app: &App| {
        let measured = app.world().get::<PsfCache>(cam).unwrap().edge_and_peak_sr(lamp);
        let glare = app.world().get::<VisibleGlare>(cam).unwrap();
        (measured, glare.sources.iter().find(|s| s.entity == lamp).and_then(|s| s.psf.clone()).expect("a PSF"))
    };
    let (first, before) = read(&app);
    let [edge, peak_sr] = first.expect("the first PSF at its reach is measured");
    assert_eq!(edge, before.edge_over_peak);
    assert!(peak_sr > 0.0 && edge > 0.0);
    // 0.3 m sideways at 30 m: its glass point moves by millimetres, past the
    // quarter pupil that keeps a PSF.
    app.world_mut().entity_mut(lamp).insert(GlobalTransform::from_translation(Vec3::new(-0.7, -0.3, -30.0)));
    settle(&mut app, cam);
    let (second, after) = read(&app);
    assert!(!std::sync::Arc::ptr_eq(&before, &after) && after.n == before.n, "a new PSF at the same reach");
    assert_eq!(second, first, "judged by the first PSF at its reach");
    assert_ne!(after.edge_over_peak, edge, "whose edge is not the new PSF's");
}

/// While a blade wipes, a static scene recomputes the PSFs whose footprint
/// on the glass the blade passed, each once a pass, and no other: a light
/// seen through glass the sweep never reaches keeps its PSF for a whole
/// wiping cycle, however close the sweep's bounding box comes.
#[test]
fn a_sweep_recomputes_the_psfs_whose_glass_it_passed_and_only_those() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let mut lights = Vec::new();
    for i in 0..7 {
        for j in 0..4 {
            lights.push(light(&mut app, Vec3::new(-9.0 + 3.0 * i as f32, -9.0 + 3.0 * j as f32, -30.0)));
        }
    }
    // A short blade, so that much of the glass in view lies beyond its reach.
    app.world_mut().spawn(Wiper { mode: WiperMode::Off, blade_length_m: 0.25, ..Wiper::driver(cam) });
    settle(&mut app, cam);
    settle(&mut app, cam);
    // Each light's glass point, and whether the driver's blade (widened by
    // the footprint and a tile) ever comes near it.
    let wipers = app.world().get::<WindshieldResidue>(cam).unwrap().wipers().clone();
    let arm = wipers.wipers()[0].arm;
    let glare = app.world().get::<VisibleGlare>(cam).unwrap();
    let margin_m = 0.03;
    let near = |uv: Vec2| {
        let (r, s) = arm.polar([uv.x as f64, uv.y as f64]);
        let r_ok = r > arm.blade_inner_m - margin_m && r < arm.blade_inner_m + arm.blade_length_m + margin_m;
        let slack = margin_m / r.max(1e-3) / arm.sweep_rad.abs();
        r_ok && s > -slack && s < 1.0 + slack
    };
    let inside = |uv: Vec2| {
        let (r, s) = arm.polar([uv.x as f64, uv.y as f64]);
        r > arm.blade_inner_m + 0.01 && r < arm.blade_inner_m + arm.blade_length_m - 0.01 && s > 0.05 && s < 0.95
    };
    let placed: Vec<(Entity, bool, bool)> =
        glare.sources.iter().map(|s| (s.entity, inside(s.glass_uv_m), near(s.glass_uv_m))).collect();
    let (swept, clear) = (placed.iter().filter(|p| p.1).count(), placed.iter().filter(|p| !p.2).count());
    assert!(swept >= 3 && clear >= 3, "lights under the sweep: {swept}, far from it: {clear} of {}", placed.len());
    let psf = |app: &App, e: Entity| app.world().get::<PsfCache>(cam).unwrap().psf(e).cloned();
    let mut last: Vec<_> = placed.iter().map(|p| psf(&app, p.0)).collect();
    let mut renewed = vec![0usize; placed.len()];
    for mut w in app.world_mut().query::<&mut Wiper>().iter_mut(app.world_mut()) {
        w.mode = WiperMode::Low;
    }
    // A low-speed cycle, out and back (the blade starts from its park).
    for _ in 0..360 {
        app.update();
        std::thread::sleep(Duration::from_millis(2));
        for (k, p) in placed.iter().enumerate() {
            let now = psf(&app, p.0);
            if !match (&now, &last[k]) {
                (Some(a), Some(b)) => std::sync::Arc::ptr_eq(a, b),
                (None, None) => true,
                _ => false,
            } {
                renewed[k] += 1;
                last[k] = now;
            }
        }
    }
    for (k, (_, inside, near)) in placed.iter().enumerate() {
        if *inside {
            assert!(renewed[k] >= 1, "light {k} under the sweep kept its PSF");
        }
        if !*near {
            assert_eq!(renewed[k], 0, "light {k}, far from the sweep, was recomputed {} times", renewed[k]);
        }
    }
}
