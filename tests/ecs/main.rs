//! ECS integration tests of the plugin: no window, no GPU, manual time.
//! The helpers here build the app, its camera and lights, and step it;
//! the tests are in one module a subject.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{PsfCache, WindshieldDisabled, WindshieldResidue};
use std::time::Duration;

mod drawing;
mod glare;
mod mask;
mod settings_and_entities;
mod work;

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
