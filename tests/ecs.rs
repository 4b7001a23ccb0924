//! ECS integration tests of the plugin: no window, no GPU, manual time.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{PsfCache, WindshieldDisabled, WindshieldResidue};
use std::time::Duration;

fn app() -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()));
    app.init_asset::<Image>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
    app.add_plugins(WindshieldDiffractionPlugin);
    app
}

fn camera(app: &mut App, settings: Windshield) -> Entity {
    let projection = Projection::Perspective(PerspectiveProjection { aspect_ratio: 16.0 / 9.0, ..default() });
    app.world_mut().spawn((settings, GlobalTransform::IDENTITY, projection)).id()
}

fn light(app: &mut App, at: Vec3) -> Entity {
    app.world_mut().spawn((PointLight { intensity: 1e5, ..default() }, GlobalTransform::from_translation(at))).id()
}

fn stats(app: &App, camera: Entity) -> WindshieldStats {
    *app.world().get::<WindshieldStats>(camera).expect("an enabled windshield has stats")
}

/// Updates until every visible source has its PSF and nothing runs (the
/// PSFs run on the async compute pool); returns the summed stats. Gives up
/// after two minutes (the tests of this file run side by side on two cores).
fn settle(app: &mut App, camera: Entity) -> WindshieldStats {
    let mut sum = WindshieldStats::default();
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while std::time::Instant::now() < deadline {
        app.update();
        let s = stats(app, camera);
        sum.psfs_started += s.psfs_started;
        sum.psfs_completed += s.psfs_completed;
        sum.mask_texels_written += s.mask_texels_written;
        let glare = app.world().get::<VisibleGlare>(camera).unwrap();
        // Tasks started before this call may finish during it: at least as
        // many finished as started here, and nothing new this frame.
        if sum.psfs_completed >= sum.psfs_started
            && s.psfs_started == 0
            && glare.sources.iter().all(|s| s.psf.is_some())
        {
            return sum;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("PSFs did not finish");
}

fn mask_bytes(app: &App, camera: Entity) -> Vec<u8> {
    let mask = app.world().get::<WindshieldMask>(camera).unwrap();
    app.world().resource::<Assets<Image>>().get(&mask.image).unwrap().data.clone().unwrap()
}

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
fn the_mask_changes_while_wipers_run_and_not_while_parked() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    app.world_mut().spawn(Wiper::driver(cam));
    app.world_mut().spawn(Wiper::passenger(cam));
    app.update(); // adopts the blades: one full write
    let before = mask_bytes(&app, cam);
    for _ in 0..30 {
        app.update();
        assert_eq!(stats(&app, cam).mask_texels_written, 0, "parked wipers write nothing");
    }
    assert_eq!(mask_bytes(&app, cam), before);
    for mut w in app.world_mut().query::<&mut Wiper>().iter_mut(app.world_mut()) {
        w.mode = WiperMode::High;
    }
    let mut written = 0;
    for _ in 0..20 {
        app.update();
        written += stats(&app, cam).mask_texels_written;
    }
    assert!(written > 0, "running wipers write their swept texels");
    let changes = app.world().get::<MaskChanges>(cam).unwrap();
    assert!(!changes.rects.is_empty(), "this frame's written rectangles are published");
    assert!(written < 20 * 1024 * 512 / 4, "only swept regions are written ({written})");
    assert_ne!(mask_bytes(&app, cam), before);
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

/// Change events of the camera's mask image since the last call.
fn mask_events(app: &mut App, cam: Entity, reader: &mut bevy::ecs::message::MessageCursor<AssetEvent<Image>>) -> usize {
    let id = app.world().get::<WindshieldMask>(cam).unwrap().image.id();
    let events = app.world().resource::<Messages<AssetEvent<Image>>>();
    reader.read(events).filter(|e| e.is_modified(id)).count()
}

#[test]
fn wiping_writes_the_mask_without_change_events_and_publishes_every_changed_texel() {
    // A change event makes Bevy re-extract and upload the whole image: the
    // swept rectangles, published in `MaskChanges`, are all the render
    // world needs. Checked here texel by texel: every texel that differs
    // from the frame before lies in one of this frame's rectangles.
    let mut app = app();
    let cam = camera(&mut app, Windshield { mask_size: UVec2::new(256, 128), ..default() });
    app.world_mut().spawn(Wiper { mode: WiperMode::High, ..Wiper::driver(cam) });
    app.update();
    let mut reader = bevy::ecs::message::MessageCursor::<AssetEvent<Image>>::default();
    let _ = mask_events(&mut app, cam, &mut reader);
    let (mut before, mut wiping_frames) = (mask_bytes(&app, cam), 0);
    for _ in 0..90 {
        app.update();
        let after = mask_bytes(&app, cam);
        let rects = app.world().get::<MaskChanges>(cam).unwrap().rects.clone();
        for (i, (a, b)) in before.chunks(4).zip(after.chunks(4)).enumerate() {
            let texel = UVec2::new(i as u32 % 256, i as u32 / 256);
            if a != b {
                assert!(
                    rects.iter().any(|r| r.contains(texel) && texel.x < r.max.x && texel.y < r.max.y),
                    "texel {texel} changed outside {rects:?}"
                );
            }
        }
        wiping_frames += usize::from(!rects.is_empty());
        assert_eq!(mask_events(&mut app, cam, &mut reader), 0, "no change event while wiping");
        before = after;
    }
    assert!(wiping_frames > 30, "the blade swept on {wiping_frames} of 90 frames");
    // Without a render world nothing is uploaded.
    assert_eq!(stats(&app, cam).mask_upload_bytes, 0);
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

#[test]
fn removing_the_windshield_stops_all_work_and_frees_its_mask() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    assert_eq!(app.world().resource::<Assets<Image>>().len(), 1);
    app.world_mut().entity_mut(cam).remove::<Windshield>();
    app.update();
    app.update();
    assert!(app.world().get::<WindshieldResidue>(cam).is_none() && app.world().get::<PsfCache>(cam).is_none());
    assert!(app.world().get::<WindshieldStats>(cam).is_none());
    assert_eq!(app.world().resource::<Assets<Image>>().len(), 0, "the mask image is freed");
}

#[test]
fn bad_settings_disable_one_windshield_without_panicking() {
    let mut app = app();
    let good = camera(&mut app, Windshield::default());
    let bad = camera(&mut app, Windshield { pupil_diameter_m: 0.0, ..Windshield::default() });
    let nan = camera(&mut app, Windshield { radius_m: f32::NAN, ..Windshield::CLEAN });
    light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, good);
    let reason = &app.world().get::<WindshieldDisabled>(bad).unwrap().0;
    assert!(reason.contains("pupil_diameter_m") && reason.contains("between"), "{reason}");
    assert!(app.world().get::<WindshieldDisabled>(nan).unwrap().0.contains("radius_m"));
    assert!(app.world().get::<WindshieldResidue>(bad).is_none() && app.world().get::<PsfCache>(bad).is_none());
    // Fixing it brings it back.
    app.world_mut().get_mut::<Windshield>(bad).unwrap().pupil_diameter_m = 4e-3;
    settle(&mut app, bad);
    assert!(app.world().get::<WindshieldDisabled>(bad).is_none());
    assert_eq!(app.world().get::<VisibleGlare>(bad).unwrap().sources.len(), 1);
    // A blade swept beyond 180° is refused; the previous blades stay.
    let mut wiper = Wiper::driver(good).with_mode(WiperMode::Low);
    wiper.sweep_rad = 4.0;
    app.world_mut().spawn(wiper);
    let mut written = 0;
    for _ in 0..30 {
        app.update();
        written += stats(&app, good).mask_texels_written;
    }
    assert!(app.world().get::<WindshieldResidue>(good).is_some() && app.world().get::<PsfCache>(good).is_some());
    // The previous blades keep wiping at the switch's mode.
    assert!(written > 0, "the glass keeps its previous blades, which run");
}

#[test]
fn presets_validate_and_the_default_is_streaked_glass() {
    for preset in [
        Windshield::NIGHT_AFTER_RAIN,
        Windshield::CLEAN,
        Windshield::INTERACTIVE,
        Windshield::BALANCED,
        Windshield::REFERENCE,
    ] {
        preset.validate().unwrap();
    }
    assert_eq!(Windshield::default(), Windshield::NIGHT_AFTER_RAIN);
    assert_eq!(Windshield::default().residue, Residue::NightAfterRain);
    let e = Windshield { patch_resolution: 300, ..default() }.validate().unwrap_err();
    assert!(e.contains("patch_resolution") && e.contains("power of two"), "{e}");
    // The convolution mode's fields, each named with its range.
    for (bad, field, range) in [
        (Windshield { convolution_max_n: 32, ..default() }, "convolution_max_n", "between 64 and 2048"),
        (Windshield { convolution_max_n: 1000, ..default() }, "convolution_max_n", "power of two"),
        (Windshield { convolution_threshold_nits: -1.0, ..default() }, "convolution_threshold_nits", "between 0"),
        (Windshield { convolution_threshold_nits: f32::NAN, ..default() }, "convolution_threshold_nits", "between 0"),
        (Windshield { glare_reach_rad: -0.01, ..default() }, "glare_reach_rad", "0.1-20 degrees"),
        (Windshield { glare_reach_rad: 1.0, ..default() }, "glare_reach_rad", "0.1-20 degrees"),
        (Windshield { glare_reach_rad: f32::NAN, ..default() }, "glare_reach_rad", "0.1-20 degrees"),
        (Windshield { glass_tolerance_pupils: -0.1, ..default() }, "glass_tolerance_pupils", "between 0 and 4"),
        (
            Windshield { glass_tolerance_pupils: f32::INFINITY, ..default() },
            "glass_tolerance_pupils",
            "between 0 and 4",
        ),
    ] {
        let e = bad.validate().unwrap_err();
        assert!(e.contains(field) && e.contains(range), "{e}");
    }
}

#[test]
fn emissive_materials_above_the_threshold_are_sources() {
    use bevy::pbr::{MeshMaterial3d, StandardMaterial};
    let mut app = app();
    app.init_asset::<StandardMaterial>();
    let cam = camera(&mut app, Windshield { discovery: SourceDiscovery::Emissive, ..default() });
    let mut materials = app.world_mut().resource_mut::<Assets<StandardMaterial>>();
    let bright = materials.add(StandardMaterial { emissive: LinearRgba::rgb(5000.0, 4500.0, 4000.0), ..default() });
    let dim = materials.add(StandardMaterial { emissive: LinearRgba::rgb(10.0, 10.0, 10.0), ..default() });
    let headlight = app
        .world_mut()
        .spawn((MeshMaterial3d(bright), GlobalTransform::from_translation(Vec3::new(0.5, 0.0, -40.0))))
        .id();
    app.world_mut().spawn((MeshMaterial3d(dim), GlobalTransform::from_translation(Vec3::new(-0.5, 0.0, -40.0))));
    light(&mut app, Vec3::new(0.0, 0.0, -30.0)); // a light, but discovery is Emissive only
    app.update();
    let s = stats(&app, cam);
    assert_eq!((s.sources_visible, s.sources_culled), (1, 1), "the bright one is a source, the dim one culled");
    assert_eq!(app.world().get::<VisibleGlare>(cam).unwrap().sources[0].entity, headlight);
}

/// A source that moves every frame (a passing car) still gets PSFs: running
/// computations are not cancelled by newer inputs.
#[test]
fn a_source_moving_every_frame_still_gets_psfs() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let car = light(&mut app, Vec3::new(-3.0, 0.0, -30.0));
    let mut completed = 0;
    for frame in 0..600 {
        let x = -3.0 + 0.02 * frame as f32;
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

/// With meshes and standard materials present, each visible source with a
/// PSF gets one additive glare quad facing the camera, textured with its
/// PSF and bright in proportion to the light; it goes with its source.
#[test]
fn glare_quads_follow_their_sources() {
    use bevy::pbr::{MeshMaterial3d, StandardMaterial};
    use bevy_windshield_diffraction::GlareSprite;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(bevy_windshield_diffraction::PerSourceDrawing::Quads);
    let cam = camera(&mut app, Windshield::default());
    let a = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    app.update();
    let mut q = app.world_mut().query::<(&GlareSprite, &MeshMaterial3d<StandardMaterial>, &GlobalTransform)>();
    let sprites: Vec<_> = q.iter(app.world()).map(|(s, m, g)| (*s, m.0.clone(), *g)).collect();
    assert_eq!(sprites.len(), 1);
    let (sprite, material, gt) = &sprites[0];
    assert_eq!((sprite.camera, sprite.source), (cam, a));
    let m = app.world().resource::<Assets<StandardMaterial>>().get(material).unwrap();
    assert_eq!(m.alpha_mode, AlphaMode::Add);
    assert!(m.emissive_texture.is_some() && m.emissive.red > 0.0 && m.emissive.red.is_finite());
    // In front of the camera (−z), on the line to the light.
    assert!((gt.translation() - Vec3::new(0.0, 0.0, -0.12)).length() < 1e-4, "{}", gt.translation());
    let bright = m.emissive.red;
    // A second light 4× as intense at the same place makes glare 4× as bright.
    let b = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    app.world_mut().get_mut::<PointLight>(b).unwrap().intensity = 4e5;
    settle(&mut app, cam);
    app.update();
    let mut q = app.world_mut().query::<(&GlareSprite, &MeshMaterial3d<StandardMaterial>)>();
    let mb = q.iter(app.world()).find(|(s, _)| s.source == b).map(|(_, m)| m.0.clone()).unwrap();
    let eb = app.world().resource::<Assets<StandardMaterial>>().get(&mb).unwrap().emissive.red;
    assert!((eb / bright - 4.0).abs() < 1e-3, "glare scales with intensity: {eb} vs {bright}");
    // Remove the light: its quad goes.
    app.world_mut().despawn(a);
    app.world_mut().despawn(b);
    app.update();
    app.update();
    assert_eq!(app.world_mut().query::<&GlareSprite>().iter(app.world()).count(), 0);
    // A light inside the car (nearer than the glass) makes no glare.
    light(&mut app, Vec3::new(0.0, -0.1, -0.3));
    app.update();
    let s = stats(&app, cam);
    assert_eq!((s.sources_visible, s.sources_culled), (0, 1));
}

/// Per-source glare as the glare pass draws it (the default): each visible
/// source with a PSF is one instance on its camera, pointing at the light,
/// its light at the pupil I/(4πr²) (so 4× the intensity is 4× the light);
/// it goes with its source, and no quad, image or material is made for it.
/// Switched to quads at run time the source gets one; switched back, the
/// quad and its assets go.
#[test]
fn glare_instances_follow_their_sources_and_make_no_assets() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::{GlareInstances, GlareSprite, PerSourceDrawing, glare_luminance_nits};
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    let cam = camera(&mut app, Windshield::default());
    app.update();
    // The mask's image, and nothing else.
    let images_before = app.world().resource::<Assets<Image>>().len();
    let a = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    app.update();
    let glare = app.world().get::<GlareInstances>(cam).expect("instances on the camera").clone();
    assert!(glare.atlas_pass && glare.exposure > 0.0);
    assert_eq!(glare.sources.len(), 1);
    let s = &glare.sources[0];
    assert_eq!(s.source, a);
    assert!((s.direction_view - Vec3::NEG_Z).length() < 1e-5, "{}", s.direction_view);
    let want_lux = 1e5 / (4.0 * std::f32::consts::PI * 900.0);
    assert!((s.illuminance_lux / want_lux - 1.0).abs() < 1e-4, "{} lux vs {want_lux}", s.illuminance_lux);
    let nits = glare_luminance_nits(s.illuminance_lux, s.transmittance, s.psf_scale(), s.psf.angular_pitch_rad as f32);
    assert!(nits.is_finite() && nits > 0.0 && s.psf_scale() > 0.0, "{nits} nits, scale {}", s.psf_scale());
    assert_eq!(app.world_mut().query::<&GlareSprite>().iter(app.world()).count(), 0, "no quad");
    assert_eq!(app.world().resource::<Assets<StandardMaterial>>().len(), 0, "no material");
    assert_eq!(app.world().resource::<Assets<Image>>().len(), images_before, "no image");
    let b = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    app.world_mut().get_mut::<PointLight>(b).unwrap().intensity = 4e5;
    settle(&mut app, cam);
    app.update();
    let glare = app.world().get::<GlareInstances>(cam).unwrap().clone();
    let lux = |e: Entity| glare.sources.iter().find(|s| s.source == e).unwrap().illuminance_lux;
    assert!((lux(b) / lux(a) - 4.0).abs() < 1e-4, "light scales with intensity");
    // Quads at run time, then back.
    app.insert_resource(PerSourceDrawing::Quads);
    app.update();
    app.update();
    assert_eq!(app.world_mut().query::<&GlareSprite>().iter(app.world()).count(), 2, "a quad each");
    assert!(!app.world().get::<GlareInstances>(cam).unwrap().atlas_pass);
    app.insert_resource(PerSourceDrawing::AtlasPass);
    app.update();
    app.update();
    assert_eq!(app.world_mut().query::<&GlareSprite>().iter(app.world()).count(), 0, "the quads go");
    assert_eq!(app.world().resource::<Assets<StandardMaterial>>().len(), 0, "with their materials");
    app.world_mut().despawn(a);
    app.world_mut().despawn(b);
    app.update();
    assert!(app.world().get::<GlareInstances>(cam).unwrap().sources.is_empty(), "gone with their sources");
}

/// `GlareMode::Convolution`: no source is drawn on its own; one kernel, the
/// glass on the view axis (`eye_on_glass_m`), gets a PSF, once, however
/// many lights are in view; back to per-source, the lights get theirs; the
/// wipers' strokes over the view axis recompute the kernel.
#[test]
fn convolution_mode_computes_one_kernel_for_the_view_centre_only() {
    let mut app = app();
    let settings = Windshield { glare_mode: GlareMode::Convolution, ..Windshield::default() };
    let cam = camera(&mut app, settings.clone());
    for x in [-3.0, 0.0, 3.0] {
        light(&mut app, Vec3::new(x, 0.0, -30.0));
    }
    let mut kernel = None;
    for _ in 0..3000 {
        app.update();
        let glare = app.world().get::<VisibleGlare>(cam).unwrap();
        assert!(glare.sources.is_empty(), "no per-source glare in convolution mode");
        if let Some(k) = glare.kernel.as_ref().filter(|k| k.psf.is_some()) {
            kernel = Some(k.clone());
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let kernel = kernel.expect("the kernel's PSF finishes");
    assert_eq!(kernel.entity, cam, "the kernel is keyed by the camera");
    // On the outer surface, 5 mm beyond the inner one: raked 60°, the view
    // axis meets it 3.5 mm below `eye_on_glass_m` (measured).
    assert!((kernel.glass_uv_m - settings.eye_on_glass_m).length() < 0.01, "view axis at {:?}", kernel.glass_uv_m);
    assert!(kernel.transmittance > 0.5 && kernel.transmittance < 1.0);
    let psf = kernel.psf.unwrap();
    assert!(psf.intensity.iter().all(|v| v.is_finite()) && psf.transmitted_fraction > 0.0);
    let after = settle(&mut app, cam);
    assert_eq!(after.psfs_started, 0, "a static view computes its kernel once");
    app.world_mut().get_mut::<Windshield>(cam).unwrap().glare_mode = GlareMode::PerSource;
    settle(&mut app, cam);
    let glare = app.world().get::<VisibleGlare>(cam).unwrap();
    assert_eq!((glare.sources.len(), glare.kernel.is_none()), (3, true), "per source again");
    // Without a render app no ConvolutionGlare is made (nothing would take it).
    assert!(app.world().get::<bevy_windshield_diffraction::ConvolutionGlare>(cam).is_none());
}

/// A light far beyond any real headlight (1e15 lm at 30 m) gets a quad
/// whose emissive stays below the f16 HDR target's range after the
/// camera's exposure (`MAX_GLARE_HDR_VALUE`), at two exposures: two
/// overlapping quads and the scene's own light still fit below 65 504, so
/// no Inf reaches tonemapping. (With the old bound, half the range, this
/// test failed: two clamped quads summed to 65 536.)
#[test]
fn glare_quads_are_clamped_below_the_f16_hdr_range() {
    use bevy::camera::Exposure;
    use bevy::pbr::{MeshMaterial3d, StandardMaterial};
    use bevy_windshield_diffraction::GlareSprite;
    use bevy_windshield_diffraction::MAX_GLARE_HDR_VALUE;
    for exposure in [Exposure::default(), Exposure { ev100: 0.0 }] {
        let mut app = app();
        app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
        app.insert_resource(bevy_windshield_diffraction::PerSourceDrawing::Quads);
        let cam = camera(&mut app, Windshield::default());
        app.world_mut().entity_mut(cam).insert(exposure);
        let l = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
        app.world_mut().get_mut::<PointLight>(l).unwrap().intensity = 1e15;
        settle(&mut app, cam);
        app.update();
        let mut q = app.world_mut().query::<(&GlareSprite, &MeshMaterial3d<StandardMaterial>)>();
        let material = q.iter(app.world()).map(|(_, m)| m.0.clone()).next().expect("a quad");
        let m = app.world().resource::<Assets<StandardMaterial>>().get(&material).unwrap();
        let hdr = m.emissive.red * exposure.exposure();
        assert!(
            hdr.is_finite() && hdr <= MAX_GLARE_HDR_VALUE * 1.0001,
            "ev100 {}: {hdr} in the HDR target",
            exposure.ev100
        );
        assert!(hdr >= 0.99 * MAX_GLARE_HDR_VALUE, "the clamp, not the light, set it: {hdr}");
        // Two overlapping clamped quads and as much scene light again fit f16.
        assert!(2.0 * hdr + MAX_GLARE_HDR_VALUE <= 65_504.0, "two overlapping quads overflow f16: {hdr}");
    }
}

/// An app that clears its scene (a level change: every `Mesh3d` entity
/// despawned, the plugin's glare quads with them) keeps running: no command
/// of the plugin touches a despawned quad (Bevy's default error handler
/// panics on one), and the lights still in view get new quads.
#[test]
fn despawning_every_mesh_mid_drive_neither_panics_nor_loses_the_glare() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::GlareSprite;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(bevy_windshield_diffraction::PerSourceDrawing::Quads);
    let cam = camera(&mut app, Windshield::default());
    // Traffic: three lights drifting across the view, and the scene's meshes
    // (a bulb beside each light, the road).
    let bulb = app.world_mut().resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
    let lights: Vec<Entity> = (0..3)
        .map(|i| {
            let at = Vec3::new(-2.0 + 2.0 * i as f32, -0.5, -25.0 - 5.0 * i as f32);
            app.world_mut().spawn((Mesh3d(bulb.clone()), GlobalTransform::from_translation(at + Vec3::Y)));
            light(&mut app, at)
        })
        .collect();
    for frame in 0..120 {
        for (i, l) in lights.iter().enumerate() {
            let x = -2.0 + 2.0 * i as f32 + 0.01 * frame as f32;
            *app.world_mut().get_mut::<GlobalTransform>(*l).unwrap() =
                GlobalTransform::from_translation(Vec3::new(x, -0.5, -25.0 - 5.0 * i as f32));
        }
        app.update();
    }
    settle(&mut app, cam);
    app.update();
    let quads = |app: &mut App| app.world_mut().query::<&GlareSprite>().iter(app.world()).count();
    assert_eq!(quads(&mut app), 3, "one quad per light before the level change");
    // The level change: every mesh goes, the glare quads included.
    let meshes: Vec<Entity> = app.world_mut().query_filtered::<Entity, With<Mesh3d>>().iter(app.world()).collect();
    assert!(meshes.len() >= 6, "bulbs and quads are meshes: {}", meshes.len());
    for e in meshes {
        app.world_mut().despawn(e);
    }
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(quads(&mut app), 3, "the lights still in view get their glare back");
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

/// The azimuthal mean of a drawn PSF (the centre sample, the core, left
/// out) at each whole radius in samples.
fn azimuthal_profile(psf: &bevy_windshield_diffraction::GlarePsf) -> Vec<f64> {
    let (n, c) = (psf.n, (psf.n / 2) as f64);
    let (mut sum, mut count) = (vec![0.0f64; n], vec![0usize; n]);
    for (k, v) in psf.intensity.iter().enumerate() {
        let r = ((k / n) as f64 - c).hypot((k % n) as f64 - c).round() as usize;
        if r > 0 && r < n {
            sum[r] += *v as f64;
            count[r] += 1;
        }
    }
    sum.iter().zip(&count).map(|(s, c)| if *c > 0 { s / *c as f64 } else { 0.0 }).collect()
}

/// The default glare is drawn without a window's edge: its PSF reaches 6.4°
/// on the glass (stretched along the plane of incidence on screen), its
/// azimuthal profile falls smoothly to the reach (averaged over 8 radii, as
/// a coherent point source's PSF speckles from sample to sample: no step
/// between neighbouring averages larger than three times their neighbours'
/// change), and at the reach the residue's light has fallen to nothing
/// visible (below 10⁻⁵ of its level at 0.2°), not because a taper cut it;
/// the single-window PSF of before, tapered, ended ±0.72° out.
#[test]
fn the_default_glare_has_no_window_edge() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    app.update();
    let found = bevy_windshield_diffraction::psf_towards(app.world(), cam, Vec3::new(0.0, 0.0, -1.0), default())
        .expect("the view axis crosses the glass")
        .unwrap();
    let psf = &found.psf;
    assert!(!psf.edge_taper && psf.core_half_width == 0, "a multi-scale PSF, drawn as it is");
    let reach_on_glass = psf.n as f64 / 2.0 * psf.angular_pitch_rad * found.incidence_rad.cos() as f64;
    assert!((reach_on_glass.to_degrees() - 6.4).abs() < 0.01, "reach {:.3}°", reach_on_glass.to_degrees());
    let p = azimuthal_profile(psf);
    let last = psf.n / 2;
    let means: Vec<f64> = (0..last / 8).map(|b| p[8 * b..8 * b + 8].iter().sum::<f64>() / 8.0).collect();
    for b in 1..means.len() - 2 {
        let step = (means[b] - means[b + 1]).abs();
        let neighbours = (means[b - 1] - means[b]).abs().max((means[b + 1] - means[b + 2]).abs());
        assert!(step <= 3.0 * neighbours, "a step after radius {}: {step:.3e} vs {neighbours:.3e}", 8 * b + 8);
    }
    let at_02 = (0.2f64.to_radians() / psf.angular_pitch_rad).round() as usize;
    eprintln!("drawn glare at the reach {:.2e} of its level at 0.2°", means[means.len() - 1] / p[at_02]);
    assert!(
        means[means.len() - 1] < 1e-5 * p[at_02],
        "at the reach the light is gone: {:.3e} vs {:.3e}",
        means[means.len() - 1],
        p[at_02]
    );
}

/// The eye's own glare (CIE 146) added on the grid: from 0.1° out the
/// drawn glare gains the CIE function × the light that passes, and the core
/// gives up what it gains.
#[test]
fn the_eye_glare_adds_the_cie_146_function() {
    use bevy_windshield_diffraction::EyeGlare;
    let mut app = app();
    let plain = camera(&mut app, Windshield { refraction: false, ..Windshield::default() });
    let eye =
        camera(&mut app, Windshield { refraction: false, eye_glare: Some(EyeGlare::YOUNG), ..Windshield::default() });
    app.update();
    let get =
        |cam| bevy_windshield_diffraction::psf_towards(app.world(), cam, Vec3::NEG_Z, default()).unwrap().unwrap().psf;
    let (a, b) = (get(plain), get(eye));
    assert_eq!((a.n, a.angular_pitch_rad), (b.n, b.angular_pitch_rad));
    let (n, c) = (a.n, a.n / 2);
    // Back to sr⁻¹ of the incident light: intensity × passed / solid angle.
    let sr = |p: &bevy_windshield_diffraction::GlarePsf, k: usize| {
        p.intensity[k] as f64 * p.transmitted_fraction as f64 / p.angular_pitch_rad.powi(2)
    };
    let young = windshield_optics::straylight::Eye::YOUNG;
    for deg in [0.5f64, 1.0, 2.0, 4.0] {
        let k = c * n + c + (deg.to_radians() / a.angular_pitch_rad).round() as usize;
        let theta = ((k % n) - c) as f64 * a.angular_pitch_rad;
        let added = sr(&b, k) - sr(&a, k);
        let want = young.psf_sr(theta.to_degrees()).unwrap() * a.transmitted_fraction as f64;
        assert!((added / want - 1.0).abs() < 0.01, "{deg}°: added {added:.4e} sr⁻¹, CIE 146 × passed {want:.4e}");
    }
}

/// A coloured source glares in its own colour: red, amber and green lights
/// (and a red emissive bulb, with no light) tint their quads' emissive with
/// their linear RGB, scaled to unit luminance, so the glare's chromaticity
/// is the source's; a white light stays white.
#[test]
fn coloured_sources_glare_in_their_own_colour() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::GlareSprite;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(bevy_windshield_diffraction::PerSourceDrawing::Quads);
    let cam = camera(&mut app, Windshield::default());
    let colours = [Color::srgb(1.0, 0.0, 0.0), Color::srgb(1.0, 0.5, 0.0), Color::srgb(0.0, 1.0, 0.2), Color::WHITE];
    let lights: Vec<(Entity, LinearRgba)> = colours
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let at = Vec3::new(-3.0 + 2.0 * i as f32, -0.5, -30.0);
            let e = app
                .world_mut()
                .spawn((PointLight { intensity: 1e5, color: *c, ..default() }, GlobalTransform::from_translation(at)))
                .id();
            (e, LinearRgba::from(*c))
        })
        .collect();
    let red = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial { emissive: LinearRgba::rgb(5000.0, 0.0, 0.0), ..default() });
    let bulb = app.world_mut().resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
    let tail = app
        .world_mut()
        .spawn((Mesh3d(bulb), MeshMaterial3d(red), GlobalTransform::from_translation(Vec3::new(0.0, -1.0, -20.0))))
        .id();
    settle(&mut app, cam);
    app.update();
    let xy = |c: [f32; 3]| {
        // Linear Rec.709 to CIE XYZ (IEC 61966-2-1), then chromaticity.
        let [r, g, b] = c.map(|v| v as f64);
        let (x, y, z) = (
            0.4124 * r + 0.3576 * g + 0.1805 * b,
            0.2126 * r + 0.7152 * g + 0.0722 * b,
            0.0193 * r + 0.1192 * g + 0.9505 * b,
        );
        (x / (x + y + z), y / (x + y + z))
    };
    let sprites: Vec<(Entity, Handle<StandardMaterial>)> = app
        .world_mut()
        .query::<(&GlareSprite, &MeshMaterial3d<StandardMaterial>)>()
        .iter(app.world())
        .map(|(s, m)| (s.source, m.0.clone()))
        .collect();
    let materials = app.world().resource::<Assets<StandardMaterial>>();
    let emissive_of = |source: Entity| {
        let (_, m) = sprites.iter().find(|(s, _)| *s == source).expect("a quad for every source");
        let e = materials.get(m).unwrap().emissive;
        [e.red, e.green, e.blue]
    };
    for (source, want) in lights.iter().map(|(e, c)| (*e, [c.red, c.green, c.blue])).chain([(tail, [1.0, 0.0, 0.0])]) {
        let (got, want_xy) = (xy(emissive_of(source)), xy(want));
        assert!(
            (got.0 - want_xy.0).abs() < 0.02 && (got.1 - want_xy.1).abs() < 0.02,
            "glare chromaticity {got:?}, the source's {want_xy:?}"
        );
    }
}

/// White sources still glare in their spectrum's colour where the PSFs are
/// spectral: a halogen lamp (CIE illuminant A, 2856 K) warmer than a white
/// LED, both with the same white light colour.
#[test]
fn a_white_led_and_a_halogen_lamp_glare_in_different_whites() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::BALANCED);
    let source = |app: &mut App, x: f32, spectrum: SourceSpectrumKind| {
        let at = GlobalTransform::from_translation(Vec3::new(x, -0.5, -30.0));
        app.world_mut()
            .spawn((PointLight { intensity: 1e5, ..default() }, GlareSource { spectrum, ..default() }, at))
            .id()
    };
    let halogen = source(&mut app, -2.0, SourceSpectrumKind::Halogen);
    let led = source(&mut app, 2.0, SourceSpectrumKind::Led);
    settle(&mut app, cam);
    let glare = app.world().get::<VisibleGlare>(cam).unwrap();
    let x_of = |e: Entity| {
        let psf = glare.sources.iter().find(|s| s.entity == e).and_then(|s| s.psf.clone()).expect("a PSF");
        let rgb = psf.rgb.as_ref().expect("a spectral PSF has colour");
        let sum = rgb.iter().fold([0.0f64; 3], |a, c| [a[0] + c[0] as f64, a[1] + c[1] as f64, a[2] + c[2] as f64]);
        // Linear Rec.709 to CIE x (IEC 61966-2-1).
        let [r, g, b] = sum;
        let (x, y, z) = (
            0.4124 * r + 0.3576 * g + 0.1805 * b,
            0.2126 * r + 0.7152 * g + 0.0722 * b,
            0.0193 * r + 0.1192 * g + 0.9505 * b,
        );
        x / (x + y + z)
    };
    let (x_halogen, x_led) = (x_of(halogen), x_of(led));
    eprintln!("CIE x of the glare: halogen {x_halogen:.4}, LED {x_led:.4}");
    // Illuminant A's x is 0.4476, a phosphor-white LED's about 0.33.
    assert!(x_halogen > x_led + 0.05, "halogen {x_halogen:.4} is not warmer than the LED's {x_led:.4}");
}

/// Each camera sees its own glare only: a windshield camera's quads are on
/// a render layer of their own, which that camera (and no other) is given
/// on top of its own layers; a second windshield camera gets another; a
/// camera without a windshield keeps the default layers, which hold none
/// of the quads; an app that replaces its camera's layers gets the glare
/// layer put back.
#[test]
fn each_camera_sees_its_own_glare_only() {
    use bevy::camera::visibility::RenderLayers;
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::GlareSprite;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(bevy_windshield_diffraction::PerSourceDrawing::Quads);
    let a = camera(&mut app, Windshield::default());
    let b = camera(&mut app, Windshield::default());
    let mirror = app.world_mut().spawn((GlobalTransform::IDENTITY, Projection::default())).id();
    light(&mut app, Vec3::new(0.0, -0.5, -30.0));
    settle(&mut app, a);
    settle(&mut app, b);
    app.update();
    app.update();
    let layers_of = |app: &App, e: Entity| app.world().get::<RenderLayers>(e).cloned().unwrap_or_default();
    let quads: Vec<(Entity, RenderLayers)> = app
        .world_mut()
        .query::<(&GlareSprite, &RenderLayers)>()
        .iter(app.world())
        .map(|(s, l)| (s.camera, l.clone()))
        .collect();
    assert_eq!(quads.len(), 2, "one quad per windshield camera");
    for (owner, quad_layers) in &quads {
        let other = if *owner == a { b } else { a };
        assert!(layers_of(&app, *owner).intersects(quad_layers), "its camera sees the quad");
        assert!(!layers_of(&app, other).intersects(quad_layers), "the other windshield camera does not");
        assert!(!layers_of(&app, mirror).intersects(quad_layers), "a camera without a windshield does not");
        assert!(!RenderLayers::default().intersects(quad_layers), "nor does the scene's default layer");
    }
    // The app replaces camera a's layers: the glare layer comes back.
    app.world_mut().entity_mut(a).insert(RenderLayers::layer(3));
    app.update();
    let (_, quad_a) = quads.iter().find(|(o, _)| *o == a).unwrap();
    assert!(layers_of(&app, a).intersects(quad_a) && layers_of(&app, a).intersects(&RenderLayers::layer(3)));
}

/// The wipers' lifecycle: with every `Wiper` despawned the motor stops (the
/// blades finish their stroke and park, then no texel is written), and with
/// `glare: false` the swept rectangles are not kept (they grew by one per
/// wiping frame before).
#[test]
fn despawned_wipers_stop_and_glare_off_keeps_nothing_swept() {
    use bevy_windshield_diffraction::WindshieldResidue;
    let mut app = app();
    let cam = camera(&mut app, Windshield { glare: false, ..Windshield::default() });
    let wiper = app.world_mut().spawn(Wiper::driver(cam).with_mode(WiperMode::High)).id();
    let mut written = 0;
    for _ in 0..120 {
        app.update();
        written += stats(&app, cam).mask_texels_written;
        let pending = app.world().get::<WindshieldResidue>(cam).unwrap().pending_swept_rects();
        assert_eq!(pending, 0, "glare off: nothing swept is kept");
    }
    assert!(written > 0, "the wiper wipes");
    app.world_mut().despawn(wiper);
    // High speed: a stroke takes well under a second; 3 s to park.
    for _ in 0..180 {
        app.update();
    }
    for _ in 0..60 {
        app.update();
        assert_eq!(stats(&app, cam).mask_texels_written, 0, "parked: the mask is left alone");
    }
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

/// The camera preset works as a preset: a 3 mm pupil 5 cm behind the
/// glass, its aperture's diffraction drawn, each angle from the glass its
/// light leaves; a source ahead gets a multi-scale PSF with more light in
/// its glare than the eye's default (the aperture's Airy pattern is in it).
#[test]
fn the_adas_camera_preset_makes_its_glare() {
    let mut app = app();
    let camera_cam = camera(&mut app, Windshield::ADAS_CAMERA);
    let eye_cam = camera(&mut app, Windshield::default());
    light(&mut app, Vec3::new(0.0, -0.5, -30.0));
    settle(&mut app, camera_cam);
    settle(&mut app, eye_cam);
    let glare_share = |cam: Entity| {
        let glare = app.world().get::<VisibleGlare>(cam).unwrap();
        let psf = glare.sources[0].psf.as_ref().expect("a PSF");
        assert!(!psf.edge_taper && psf.intensity.iter().all(|v| v.is_finite()));
        1.0 - psf.intensity[(psf.n / 2) * psf.n + psf.n / 2] as f64
    };
    let (camera_glare, eye_glare) = (glare_share(camera_cam), glare_share(eye_cam));
    assert!(camera_glare > eye_glare, "aperture diffraction drawn: {camera_glare} vs {eye_glare}");
}
