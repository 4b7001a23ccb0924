//! How glare is drawn: which lights and materials are sources, the glare
//! pass's instances following them, the convolution mode's one kernel, and
//! each camera's own glare.

use super::*;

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

/// Per-source glare as the glare pass draws it: each visible source with a
/// PSF is one instance on its camera, pointing at the light, its light at
/// the pupil I/(4πr²) (so 4× the intensity is 4× the light); it goes with
/// its source, and no entity, mesh, image or material is made for it.
#[test]
fn glare_instances_follow_their_sources_and_make_no_assets() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::{GlareInstances, glare_luminance_nits};
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    let cam = camera(&mut app, Windshield::default());
    app.update();
    // The mask's image, and nothing else.
    let images_before = app.world().resource::<Assets<Image>>().len();
    let entities_before = app.world().entities().count_spawned();
    let a = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    settle(&mut app, cam);
    app.update();
    let glare = app.world().get::<GlareInstances>(cam).expect("instances on the camera").clone();
    assert!(glare.exposure > 0.0);
    assert_eq!(glare.sources.len(), 1);
    let s = &glare.sources[0];
    assert_eq!(s.source, a);
    assert!((s.direction_view - Vec3::NEG_Z).length() < 1e-5, "{}", s.direction_view);
    let want_lux = 1e5 / (4.0 * std::f32::consts::PI * 900.0);
    assert!((s.illuminance_lux / want_lux - 1.0).abs() < 1e-4, "{} lux vs {want_lux}", s.illuminance_lux);
    let nits = glare_luminance_nits(s.illuminance_lux, s.transmittance, s.psf_scale(), s.psf.angular_pitch_rad as f32);
    assert!(nits.is_finite() && nits > 0.0 && s.psf_scale() > 0.0, "{nits} nits, scale {}", s.psf_scale());
    assert_eq!(app.world().entities().count_spawned(), entities_before + 1, "the light's entity alone");
    assert_eq!(app.world().resource::<Assets<Mesh>>().len(), 0, "no mesh");
    assert_eq!(app.world().resource::<Assets<StandardMaterial>>().len(), 0, "no material");
    assert_eq!(app.world().resource::<Assets<Image>>().len(), images_before, "no image");
    let b = light(&mut app, Vec3::new(0.0, 0.0, -30.0));
    app.world_mut().get_mut::<PointLight>(b).unwrap().intensity = 4e5;
    settle(&mut app, cam);
    app.update();
    let glare = app.world().get::<GlareInstances>(cam).unwrap().clone();
    let lux = |e: Entity| glare.sources.iter().find(|s| s.source == e).unwrap().illuminance_lux;
    assert!((lux(b) / lux(a) - 4.0).abs() < 1e-4, "light scales with intensity");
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

/// Each camera draws its own glare only: two windshield cameras, one
/// facing the light and one turned away, each hold their own instances (the
/// glare pass draws a view's own list); a camera without a windshield gets
/// none; and the plugin leaves every camera's render layers as the app set
/// them.
#[test]
fn each_camera_sees_its_own_glare_only() {
    use bevy::camera::visibility::RenderLayers;
    use bevy_windshield_diffraction::GlareInstances;
    let mut app = app();
    let a = camera(&mut app, Windshield::default());
    let b = camera(&mut app, Windshield::default());
    // b looks back (+z), away from the light ahead.
    let back = GlobalTransform::from(Transform::IDENTITY.looking_to(Vec3::Z, Vec3::Y));
    app.world_mut().entity_mut(b).insert((back, RenderLayers::layer(3)));
    let mirror = app.world_mut().spawn((GlobalTransform::IDENTITY, Projection::default())).id();
    let l = light(&mut app, Vec3::new(0.0, -0.5, -30.0));
    settle(&mut app, a);
    settle(&mut app, b);
    app.update();
    let sources = |app: &App, e: Entity| {
        app.world().get::<GlareInstances>(e).map(|g| g.sources.iter().map(|s| s.source).collect::<Vec<_>>())
    };
    assert_eq!(sources(&app, a), Some(vec![l]), "the camera facing the light draws it");
    assert_eq!(sources(&app, b), Some(vec![]), "the camera turned away draws nothing");
    assert_eq!(sources(&app, mirror), None, "a camera without a windshield has no glare");
    assert_eq!(app.world().get::<RenderLayers>(a), None, "a's layers untouched");
    assert_eq!(app.world().get::<RenderLayers>(b), Some(&RenderLayers::layer(3)), "b's layers as the app set them");
    assert_eq!(app.world().get::<RenderLayers>(mirror), None);
}
