//! An app's whole lifecycle, several hundred frames (ECS tier: no window,
//! no GPU, manual time): the soak of `support/lifecycle_soak.rs`. Nothing
//! panics, the new camera gets its glare, and what the plugin keeps
//! (assets, entities, cache entries, swept rectangles, warnings) stays
//! bounded: each count is asserted every frame.

#[path = "support/lifecycle_soak.rs"]
mod lifecycle_soak;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use lifecycle_soak::{OwnAssets, SoakApp, soak, soak_settings, spawn_wipers};
use std::time::Duration;

struct EcsApp(App);

impl SoakApp for EcsApp {
    fn world_mut(&mut self) -> &mut World {
        self.0.world_mut()
    }

    fn frame(&mut self) {
        self.0.update();
    }

    fn own_assets(&self) -> OwnAssets {
        OwnAssets::default()
    }

    fn spawn_camera(&mut self) -> Entity {
        let projection = Projection::Perspective(PerspectiveProjection { aspect_ratio: 16.0 / 9.0, ..default() });
        let world = self.0.world_mut();
        let cam = world.spawn((soak_settings(), GlobalTransform::IDENTITY, projection)).id();
        spawn_wipers(world, cam);
        cam
    }
}

#[test]
fn hundreds_of_frames_of_spawning_despawning_and_switching_stay_bounded() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()));
    app.init_asset::<Image>().init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
    app.insert_resource(PsfScheduling::WithinFrame);
    app.add_plugins(WindshieldDiffractionPlugin);
    soak(&mut EcsApp(app), 400);
}
