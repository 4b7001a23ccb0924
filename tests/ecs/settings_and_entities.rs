//! Settings and what an app does to its own entities: presets that
//! validate, bad settings that disable one windshield by name, a removed
//! windshield, every mesh despawned mid-drive.

use super::*;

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

/// An app that clears its scene (a level change: every `Mesh3d` entity
/// despawned) keeps running: the plugin owns no entity the app could
/// despawn (its glare is each camera's instance list), nothing panics, and
/// the lights still in view keep their glare.
#[test]
fn despawning_every_mesh_mid_drive_neither_panics_nor_loses_the_glare() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::GlareInstances;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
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
    let drawn = |app: &App| app.world().get::<GlareInstances>(cam).map_or(0, |g| g.sources.len());
    assert_eq!(drawn(&app), 3, "one instance per light before the level change");
    // The level change: every mesh goes.
    let meshes: Vec<Entity> = app.world_mut().query_filtered::<Entity, With<Mesh3d>>().iter(app.world()).collect();
    assert_eq!(meshes.len(), 3, "the bulbs are the only meshes: the plugin spawns none");
    for e in meshes {
        app.world_mut().despawn(e);
    }
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(drawn(&app), 3, "the lights still in view keep their glare");
}
