//! The lifecycle soak shared by the ECS tier (`tests/lifecycle.rs`) and the
//! headless tier (`tests/headless_render/lifecycle.rs`): several hundred
//! frames of an app that spawns and despawns oncoming cars with lights,
//! despawns every mesh at once, then the wipers,
//! replaces the camera, toggles glare, and switches the glare mode and the
//! PSF device. Each count the plugin keeps is asserted every frame.

use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{GlareInstances, GpuPsfContext, OcclusionHistory, PsfCache, WindshieldResidue};

/// A small, quick PSF: the soak is about bookkeeping, not optics.
pub fn soak_settings() -> Windshield {
    Windshield { patch_resolution: 64, glare_reach_rad: 0.0, ..Windshield::default() }
}

/// An app the soak can drive: the ECS tier's `App`, or a headless renderer.
pub trait SoakApp {
    fn world_mut(&mut self) -> &mut World;
    /// One frame (and, rendering, the GPU's work for it).
    fn frame(&mut self);
    /// A camera with `soak_settings()` (and, rendering, a render target).
    fn spawn_camera(&mut self) -> Entity;
    /// The assets the app holds of its own before the soak (a render
    /// target, the renderer's built-in textures and meshes).
    fn own_assets(&self) -> OwnAssets;
    /// The glare pass's last frame (rendering tier only).
    fn glare_pass_stats(&self) -> Option<bevy_windshield_diffraction::GlarePassStats> {
        None
    }
}

/// Counts of assets an app holds before the soak.
#[derive(Clone, Copy, Debug, Default)]
pub struct OwnAssets {
    pub images: usize,
    pub meshes: usize,
    pub materials: usize,
}

impl OwnAssets {
    /// The counts in `world` now.
    // Used by the rendering tier only; the ECS tier's binary compiles this
    // shared module too.
    #[allow(dead_code)]
    pub fn of(world: &World) -> Self {
        Self {
            images: allocated_images(world),
            meshes: world.resource::<Assets<Mesh>>().len(),
            materials: world.resource::<Assets<StandardMaterial>>().len(),
        }
    }
}

/// The images the app and the plugin made: Bevy's built-in ones (fixed
/// UUIDs, such as its 1×1 defaults, which a renderer inserts on its first
/// frames) are not counted.
pub fn allocated_images(world: &World) -> usize {
    world.resource::<Assets<Image>>().ids().filter(|id| matches!(id, AssetId::Index { .. })).count()
}

/// The camera's two wipers, running fast.
pub fn spawn_wipers(world: &mut World, cam: Entity) {
    for mut wiper in [Wiper::driver(cam), Wiper::passenger(cam)] {
        wiper.mode = WiperMode::High;
        world.spawn(wiper);
    }
}

/// Moves an entity both ways an app may place it (the ECS tier has no
/// transform propagation; the rendering tier propagates `Transform`).
fn place(world: &mut World, e: Entity, at: Vec3) {
    if let Some(mut t) = world.get_mut::<Transform>(e) {
        t.translation = at;
    }
    if let Some(mut g) = world.get_mut::<GlobalTransform>(e) {
        *g = GlobalTransform::from_translation(at);
    }
}

#[derive(Component)]
struct Car;

/// Runs the soak for `frames` frames (400 in both tiers); returns the
/// camera at the end.
pub fn soak(app: &mut impl SoakApp, frames: u32) -> Entity {
    let own = app.own_assets();
    let mut cam = app.spawn_camera();
    let world = app.world_mut();
    let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
    let road = world.resource_mut::<Assets<Mesh>>().add(Cuboid::new(8.0, 0.1, 200.0));
    let road_at = Vec3::new(0.0, -1.5, -100.0);
    world.spawn((Mesh3d(road), Transform::from_translation(road_at), GlobalTransform::from_translation(road_at)));
    let mut most_cars = 0;
    // Entities the app itself holds (Bevy's own, the camera, wipers, road).
    let mut base_entities = None;
    let mut most_plans = 0;
    let (mut most_slots, mut most_live, mut last_live) = (0, 0, 0);
    for frame in 0..frames {
        let world = app.world_mut();
        // An oncoming car every 8 frames: a light and its bulb, 60 m ahead,
        // driving past the camera at 25 m/s; gone once behind it.
        if frame % 8 == 0 {
            let x = -2.0 + (frame % 24) as f32 * 0.1;
            let at = Vec3::new(x, -0.6, -60.0);
            world.spawn((
                Car,
                PointLight { intensity: 2e5, ..default() },
                Mesh3d(bulb.clone()),
                Transform::from_translation(at),
                GlobalTransform::from_translation(at),
            ));
        }
        let cars: Vec<(Entity, Vec3)> = world
            .query_filtered::<(Entity, &GlobalTransform), With<Car>>()
            .iter(world)
            .map(|(e, t)| (e, t.translation()))
            .collect();
        for (e, at) in &cars {
            if at.z > 1.0 {
                world.despawn(*e);
            } else {
                place(world, *e, *at + Vec3::Z * 25.0 / 60.0);
            }
        }
        most_cars = most_cars.max(cars.len());
        match frame {
            // A level change: every mesh goes at once.
            100 => {
                let meshes: Vec<Entity> = world.query_filtered::<Entity, With<Mesh3d>>().iter(world).collect();
                for e in meshes {
                    world.despawn(e);
                }
            }
            150 => {
                let wipers: Vec<Entity> = world.query_filtered::<Entity, With<Wiper>>().iter(world).collect();
                for e in wipers {
                    world.despawn(e);
                }
            }
            // The camera is replaced (a new view, a respawned player).
            180 => {
                world.despawn(cam);
                cam = app.spawn_camera();
            }
            // Glare off and on again, eight times (it ends on).
            200..240 if frame % 5 == 0 => {
                let mut w = world.get_mut::<Windshield>(cam).unwrap();
                w.glare = !w.glare;
            }
            260 => world.get_mut::<Windshield>(cam).unwrap().glare_mode = GlareMode::Convolution,
            290 => world.get_mut::<Windshield>(cam).unwrap().glare_mode = GlareMode::PerSource,
            310 => world.get_mut::<Windshield>(cam).unwrap().psf_compute = PsfCompute::Gpu,
            325 => world.get_mut::<Windshield>(cam).unwrap().patch_resolution = 128,
            340 => world.get_mut::<Windshield>(cam).unwrap().patch_resolution = 256,
            355 => world.get_mut::<Windshield>(cam).unwrap().psf_compute = PsfCompute::Cpu,
            _ => {}
        }
        app.frame();

        // Bounds: what the plugin keeps grows with what is in view, never
        // with the frames gone by.
        let world = app.world_mut();
        let live = world.query_filtered::<(), With<PointLight>>().iter(world).count();
        let images = allocated_images(world);
        let materials = world.resource::<Assets<StandardMaterial>>().len();
        let meshes = world.resource::<Assets<Mesh>>().len();
        let entities = world.entities().count_spawned() as usize;
        // The atlas holds the PSFs in view: one camera, so per light at most
        // the PSF drawn, the one before it (still extracted, the render
        // world running up to a frame behind) and the next one, baked into
        // its slot on the GPU while it computes; last frame's lights count
        // too. Its memory stays within twice that (a page doubles when
        // full).
        most_live = most_live.max(live);
        let in_view = live.max(last_live);
        last_live = live;
        let atlas = app.glare_pass_stats();
        if let Some(a) = atlas {
            assert!(a.atlas_slots <= 3 * in_view, "frame {frame}: {} atlas slots for {in_view} lights", a.atlas_slots);
            // Three PSF sides in the soak (the patch resolution changes
            // twice): each page at most twice its peak, or its first four
            // layers.
            assert!(
                a.atlas_capacity <= 3 * (2 * 3 * most_live + 4),
                "frame {frame}: atlas {a:?}, {most_live} lights at most"
            );
            most_slots = most_slots.max(a.atlas_slots);
        }
        let world = app.world_mut();
        // The glare is drawn from the atlas: the plugin's one image is the
        // windshield's mask, and it makes no material, mesh or entity.
        assert!(images <= own.images + 1, "frame {frame}: {images} images for {live} lights ({own:?})");
        assert_eq!(materials, own.materials, "frame {frame}: {materials} materials for {live} lights");
        assert!(meshes <= own.meshes + 2, "frame {frame}: {meshes} meshes (the bulb and the road; {own:?})");
        let base = *base_entities.get_or_insert(entities);
        // The cars (one entity each) come and go; the rest is the app's.
        assert!(entities <= base + live + 4, "frame {frame}: {entities} entities for {live} lights ({base} at first)");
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
        // GPU plans (rendering tier): three sizes were used, two are kept.
        if let Some(gpu) = world.get_resource::<GpuPsfContext>() {
            let plans = gpu.planned_sides().len();
            assert!(plans <= 2, "frame {frame}: {plans} GPU plans kept ({:?})", gpu.planned_sides());
            most_plans = most_plans.max(plans);
        }
    }
    assert!(most_cars >= 6, "traffic: at most {most_cars} cars at once");
    // The replacement camera has its glare: sources in view with PSFs, in
    // its glare pass's instances.
    let world = app.world_mut();
    assert!(world.get::<Windshield>(cam).unwrap().glare);
    let glare = world.get::<VisibleGlare>(cam).expect("the new camera is set up");
    let with_psf = glare.sources.iter().filter(|s| s.psf.is_some()).count();
    assert!(
        with_psf > 0 && with_psf == glare.sources.len(),
        "glare on the new camera: {with_psf} of {}",
        glare.sources.len()
    );
    let instances = world.get::<GlareInstances>(cam).map_or(0, |g| g.sources.len());
    assert!(instances > 0, "the new camera's glare is drawn");
    if app.glare_pass_stats().is_some() {
        assert!(most_slots > 0, "the atlas held the PSFs drawn");
    }
    let world = app.world_mut();
    if world.get_resource::<GpuPsfContext>().is_some() {
        assert!(most_plans >= 1, "the GPU made PSFs while it was the device");
    }
    cam
}
