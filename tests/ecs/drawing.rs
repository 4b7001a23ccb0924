//! How glare is drawn: which lights and materials are sources, the quads
//! and the glare pass's instances following them, the convolution mode's
//! one kernel, the f16 clamp, and each camera's own glare.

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
