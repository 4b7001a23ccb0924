//! An app's whole lifecycle, several hundred frames (ECS tier: no window,
//! no GPU, manual time): oncoming cars with lights spawn and despawn, every
//! mesh of the scene goes at once (glare quads included), the wipers go, the
//! camera is replaced, glare is toggled, the glare mode and the PSF device
//! are switched. Nothing panics, the new camera gets its glare, and what the
//! plugin keeps (assets, entities, cache entries, swept rectangles,
//! warnings) stays bounded: each count is asserted every frame.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{GlareSprite, OcclusionHistory, PsfCache, WindshieldResidue};
use std::time::Duration;

/// A small, quick PSF: the test is about bookkeeping, not optics.
fn settings() -> Windshield {
    Windshield { patch_resolution: 64, glare_reach_rad: 0.0, ..Windshield::default() }
}

fn spawn_camera(app: &mut App) -> Entity {
    let projection = Projection::Perspective(PerspectiveProjection { aspect_ratio: 16.0 / 9.0, ..default() });
    let cam = app.world_mut().spawn((settings(), GlobalTransform::IDENTITY, projection)).id();
    for mut wiper in [Wiper::driver(cam), Wiper::passenger(cam)] {
        wiper.mode = WiperMode::High;
        app.world_mut().spawn(wiper);
    }
    cam
}

#[derive(Component)]
struct Car;

#[test]
fn hundreds_of_frames_of_spawning_despawning_and_switching_stay_bounded() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()));
    app.init_asset::<Image>().init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
    app.insert_resource(PsfScheduling::WithinFrame);
    app.add_plugins(WindshieldDiffractionPlugin);
    let mut cam = spawn_camera(&mut app);
    let bulb = app.world_mut().resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
    let road = app.world_mut().resource_mut::<Assets<Mesh>>().add(Cuboid::new(8.0, 0.1, 200.0));
    app.world_mut().spawn((Mesh3d(road), GlobalTransform::from_xyz(0.0, -1.5, -100.0)));
    let mut most_cars = 0;
    // Entities the app itself holds (Bevy's own, the camera, wipers, road).
    let mut base_entities = None;
    for frame in 0..400u32 {
        // An oncoming car every 8 frames: a light and its bulb, 60 m ahead,
        // driving past the camera at 25 m/s; gone once behind it.
        if frame % 8 == 0 {
            let x = -2.0 + (frame % 24) as f32 * 0.1;
            let at = Vec3::new(x, -0.6, -60.0);
            app.world_mut().spawn((
                Car,
                PointLight { intensity: 2e5, ..default() },
                Mesh3d(bulb.clone()),
                GlobalTransform::from_translation(at),
            ));
        }
        let cars: Vec<(Entity, Vec3)> = app
            .world_mut()
            .query_filtered::<(Entity, &GlobalTransform), With<Car>>()
            .iter(app.world())
            .map(|(e, t)| (e, t.translation()))
            .collect();
        for (e, at) in &cars {
            if at.z > 1.0 {
                app.world_mut().despawn(*e);
            } else {
                *app.world_mut().get_mut::<GlobalTransform>(*e).unwrap() =
                    GlobalTransform::from_translation(*at + Vec3::Z * 25.0 / 60.0);
            }
        }
        most_cars = most_cars.max(cars.len());
        match frame {
            // A level change: every mesh goes at once, quads included.
            100 => {
                let meshes: Vec<Entity> =
                    app.world_mut().query_filtered::<Entity, With<Mesh3d>>().iter(app.world()).collect();
                for e in meshes {
                    app.world_mut().despawn(e);
                }
            }
            150 => {
                let wipers: Vec<Entity> =
                    app.world_mut().query_filtered::<Entity, With<Wiper>>().iter(app.world()).collect();
                for e in wipers {
                    app.world_mut().despawn(e);
                }
            }
            // The camera is replaced (a new view, a respawned player).
            180 => {
                app.world_mut().despawn(cam);
                cam = spawn_camera(&mut app);
            }
            // Glare off and on again, eight times (it ends on).
            200..240 if frame % 5 == 0 => {
                let mut w = app.world_mut().get_mut::<Windshield>(cam).unwrap();
                w.glare = !w.glare;
            }
            260 => app.world_mut().get_mut::<Windshield>(cam).unwrap().glare_mode = GlareMode::Convolution,
            290 => app.world_mut().get_mut::<Windshield>(cam).unwrap().glare_mode = GlareMode::PerSource,
            310 => app.world_mut().get_mut::<Windshield>(cam).unwrap().psf_compute = PsfCompute::Gpu,
            340 => app.world_mut().get_mut::<Windshield>(cam).unwrap().psf_compute = PsfCompute::Cpu,
            _ => {}
        }
        app.update();

        // Bounds: what the plugin keeps grows with what is in view, never
        // with the frames gone by.
        let world = app.world_mut();
        let live = world.query_filtered::<(), With<PointLight>>().iter(world).count();
        let quads = world.query::<&GlareSprite>().iter(world).count();
        let images = world.resource::<Assets<Image>>().len();
        let materials = world.resource::<Assets<StandardMaterial>>().len();
        let meshes = world.resource::<Assets<Mesh>>().len();
        let entities = world.entities().count_spawned() as usize;
        assert!(quads <= live, "frame {frame}: {quads} quads for {live} lights");
        // Per source at most the shown and the pending image and material;
        // one mask image per windshield.
        assert!(images <= 2 * live + 1, "frame {frame}: {images} images for {live} lights");
        assert!(materials <= 2 * live, "frame {frame}: {materials} materials for {live} lights");
        assert!(meshes <= 3, "frame {frame}: {meshes} meshes (bulb, road, the quads' one)");
        let base = *base_entities.get_or_insert(entities);
        assert!(
            entities <= base + 2 * live + 4,
            "frame {frame}: {entities} entities for {live} lights ({base} at first)"
        );
        if let Some(cache) = world.get::<PsfCache>(cam) {
            assert!(cache.sources_tracked() <= live, "frame {frame}: {} cache entries", cache.sources_tracked());
            assert!(cache.batches_running() <= 1, "frame {frame}: {} batches", cache.batches_running());
            assert!(cache.warnings_kept() <= 32);
        }
        if let Some(h) = world.get::<OcclusionHistory>(cam) {
            assert!(h.sources_tracked() <= live, "frame {frame}: {} occlusion entries", h.sources_tracked());
        }
        if let Some(r) = world.get::<WindshieldResidue>(cam) {
            // Consumed each frame by the PSF cache: a frame's sweeps at most.
            assert!(r.pending_swept_rects() <= 8, "frame {frame}: {} swept rectangles", r.pending_swept_rects());
        }
    }
    assert!(most_cars >= 6, "traffic: at most {most_cars} cars at once");
    // The replacement camera has its glare: sources in view with PSFs and
    // their quads.
    let world = app.world_mut();
    assert!(world.get::<Windshield>(cam).unwrap().glare);
    let glare = world.get::<VisibleGlare>(cam).expect("the new camera is set up");
    let with_psf = glare.sources.iter().filter(|s| s.psf.is_some()).count();
    assert!(
        with_psf > 0 && with_psf == glare.sources.len(),
        "glare on the new camera: {with_psf} of {}",
        glare.sources.len()
    );
    let own = world.query::<&GlareSprite>().iter(world).filter(|g| g.camera == cam).count();
    assert!(own > 0, "the new camera's glare quads are drawn");
}
