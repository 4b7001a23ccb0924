//! Occlusion of glare sources by the scene's meshes (ECS tier: no window,
//! no GPU, manual time). Every case has a control without the occluder, so
//! that a test that hides nothing cannot pass.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{OcclusionHistory, VisibleSource};
use std::time::Duration;

const FRAME_S: f32 = 1.0 / 60.0;

fn app() -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()));
    app.init_asset::<Image>().init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(FRAME_S)));
    app.add_plugins(WindshieldDiffractionPlugin);
    app
}

fn camera(app: &mut App, settings: Windshield) -> Entity {
    let projection = Projection::Perspective(PerspectiveProjection { aspect_ratio: 16.0 / 9.0, ..default() });
    app.world_mut().spawn((settings, GlobalTransform::IDENTITY, projection)).id()
}

fn light(app: &mut App, at: Vec3, radius_m: f32) -> Entity {
    let light = PointLight { intensity: 1e5, radius: radius_m, ..default() };
    app.world_mut().spawn((light, GlobalTransform::from_translation(at))).id()
}

/// A box of `size` metres centred at `at`, with `material` if given.
fn block(app: &mut App, at: Vec3, size: Vec3, material: Option<StandardMaterial>) -> Entity {
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(Cuboid::from_size(size));
    let mut e = app.world_mut().spawn((Mesh3d(mesh), GlobalTransform::from_translation(at)));
    if let Some(m) = material {
        let m = e.world_scope(|w| w.resource_mut::<Assets<StandardMaterial>>().add(m));
        e.insert(MeshMaterial3d(m));
    }
    e.id()
}

fn source(app: &App, camera: Entity, light: Entity) -> Option<VisibleSource> {
    app.world().get::<VisibleGlare>(camera).unwrap().sources.iter().find(|s| s.entity == light).cloned()
}

fn stats(app: &App, camera: Entity) -> WindshieldStats {
    *app.world().get::<WindshieldStats>(camera).unwrap()
}

fn shown(app: &App, camera: Entity, light: Entity) -> f32 {
    app.world().get::<OcclusionHistory>(camera).unwrap().visible_fraction(light).expect("the light is tracked")
}

#[test]
fn an_opaque_box_between_the_eye_and_a_light_hides_its_glare_and_costs_no_psf() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.0);
    app.update();
    let control = source(&app, cam, lamp).expect("the light is seen without the box");
    assert_eq!(control.intensity, 1e5);

    let mut app = self::app();
    let cam = camera(&mut app, Windshield::default());
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.0);
    block(&mut app, Vec3::new(0.0, 0.0, -10.0), Vec3::new(2.0, 2.0, 0.2), None);
    let mut started = 0;
    for _ in 0..10 {
        app.update();
        started += stats(&app, cam).psfs_started;
        assert!(source(&app, cam, lamp).is_none(), "a hidden light makes no glare");
        assert_eq!(stats(&app, cam).sources_occluded, 1);
        assert_eq!(stats(&app, cam).occlusion_rays, 8, "the default eight rays");
    }
    assert_eq!(started, 0, "no PSF is made for a hidden light");
    assert_eq!(shown(&app, cam, lamp), 0.0);
}

#[test]
fn a_box_over_half_of_a_lights_disc_lets_about_half_of_it_through() {
    let settings = Windshield { occlusion_samples: 64, occlusion_fade_s: 0.0, ..Windshield::default() };
    let mut app = app();
    let cam = camera(&mut app, settings.clone());
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.5);
    // Its right edge on the line of sight: it covers the disc's x < 0 half.
    block(&mut app, Vec3::new(-2.5, 0.0, -20.0), Vec3::new(5.0, 5.0, 0.2), None);
    app.update();
    let f = shown(&app, cam, lamp);
    assert!((0.35..=0.65).contains(&f), "visible share {f}");
    let s = source(&app, cam, lamp).unwrap();
    assert!((s.intensity - 1e5 * f).abs() < 1.0, "the glare is dimmed by the hidden share: {}", s.intensity);
}

#[test]
fn the_glare_fades_over_a_few_frames_as_a_pillar_passes_without_jumps() {
    let settings = Windshield::default();
    let mut app = app();
    let cam = camera(&mut app, settings.clone());
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.1);
    // A 0.3 m pillar 2 m ahead, crossing the line of sight at 1.5 m/s.
    let pillar = block(&mut app, Vec3::new(-1.0, 0.0, -2.0), Vec3::new(0.3, 3.0, 0.3), None);
    let mut history = Vec::new();
    for _ in 0..90 {
        app.update();
        history.push(shown(&app, cam, lamp));
        let mut t = app.world_mut().get_mut::<GlobalTransform>(pillar).unwrap();
        *t = GlobalTransform::from_translation(t.translation() + Vec3::X * 1.5 * FRAME_S);
    }
    let lowest = history.iter().cloned().fold(1.0, f32::min);
    assert!(lowest < 0.05, "the pillar hides the light: lowest share {lowest}");
    assert!(history[0] == 1.0 && *history.last().unwrap() > 0.99, "seen before and after: {history:?}");
    let step = 1.0 - (-FRAME_S / settings.occlusion_fade_s).exp();
    let jump = history.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f32::max);
    assert!(jump <= step + 1e-6, "largest change in one frame {jump}, bound {step}");
    let fading = history.iter().filter(|v| **v > 0.05 && **v < 0.95).count();
    assert!(fading >= 4, "the fade takes a few frames, not one: {fading} frames in between");
}

#[test]
fn lamps_see_through_surfaces_marked_meshes_and_a_lights_own_housing_hide_nothing() {
    let cases: [(&str, Option<StandardMaterial>, bool); 4] = [
        (
            "an emissive lamp",
            Some(StandardMaterial { emissive: LinearRgba::rgb(50.0, 50.0, 50.0), ..default() }),
            false,
        ),
        ("blended glass", Some(StandardMaterial { alpha_mode: AlphaMode::Blend, ..default() }), false),
        ("a marked mesh", None, true),
        ("an opaque material (control)", Some(StandardMaterial::default()), false),
    ];
    for (name, material, marked) in cases {
        let mut app = app();
        let cam = camera(&mut app, Windshield::default());
        let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.0);
        let b = block(&mut app, Vec3::new(0.0, 0.0, -10.0), Vec3::new(2.0, 2.0, 0.2), material);
        if marked {
            app.world_mut().entity_mut(b).insert(NoGlareOcclusion);
        }
        app.update();
        let hidden = name.contains("control");
        assert_eq!(source(&app, cam, lamp).is_none(), hidden, "{name}");
    }
    // A light 1 cm inside the front of its opaque housing still shines.
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.0);
    block(&mut app, Vec3::new(0.0, 0.0, -30.49), Vec3::new(1.0, 1.0, 1.0), None);
    app.update();
    assert!(source(&app, cam, lamp).is_some(), "the housing's face 1 cm in front of the light");
}

#[test]
fn no_occlusion_samples_turn_the_test_off() {
    let mut app = app();
    let cam = camera(&mut app, Windshield { occlusion_samples: 0, ..Windshield::default() });
    let lamp = light(&mut app, Vec3::new(0.0, 0.0, -30.0), 0.0);
    block(&mut app, Vec3::new(0.0, 0.0, -10.0), Vec3::new(2.0, 2.0, 0.2), None);
    app.update();
    assert!(source(&app, cam, lamp).is_some());
    assert_eq!(stats(&app, cam).occlusion_rays, 0);
    let bad = Windshield { occlusion_samples: 65, ..Windshield::default() }.validate().unwrap_err();
    assert!(bad.contains("occlusion_samples") && bad.contains("0 and 64"), "{bad}");
    let bad = Windshield { occlusion_fade_s: -1.0, ..Windshield::default() }.validate().unwrap_err();
    assert!(bad.contains("occlusion_fade_s") && bad.contains("0 and 2"), "{bad}");
}
