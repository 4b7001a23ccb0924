//! The lifecycle soak of `support/lifecycle_soak.rs` in a rendering app on
//! lavapipe: the same 400 frames as the ECS tier, now with the glare pass
//! drawing, the convolution pass planned, GPU PSFs at three sizes (64², 128²,
//! 256²) while the device is the GPU, and the camera's render target
//! replaced with the camera. The counts are the ECS tier's, plus the GPU
//! plans kept (at most two).

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use std::time::Duration;

#[path = "../support/lifecycle_soak.rs"]
mod lifecycle_soak;

use lifecycle_soak::{OwnAssets, SoakApp, soak, soak_settings, spawn_wipers};

struct Rendered {
    renderer: HeadlessRenderer,
    own: OwnAssets,
}

impl SoakApp for Rendered {
    fn world_mut(&mut self) -> &mut World {
        self.renderer.world_mut()
    }

    fn frame(&mut self) {
        self.renderer.step().expect("a frame");
    }

    fn own_assets(&self) -> OwnAssets {
        self.own
    }

    fn glare_pass_stats(&self) -> Option<bevy_windshield_diffraction::GlarePassStats> {
        self.renderer.glare_pass_stats()
    }

    fn spawn_camera(&mut self) -> Entity {
        let target = self.renderer.target().clone();
        let world = self.renderer.world_mut();
        let cam = world
            .spawn((
                Camera3d::default(),
                bevy::camera::RenderTarget::Image(target.into()),
                soak_settings(),
                Transform::IDENTITY,
            ))
            .id();
        spawn_wipers(world, cam);
        cam
    }
}

#[test]
fn a_rendering_app_survives_the_lifecycle_soak_with_everything_bounded() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let mut renderer = HeadlessRenderer::new(128, 72, |app, _| {
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
            .insert_resource(PsfScheduling::WithinFrame);
    });
    // What the renderer holds before any windshield: its target and
    // built-in textures and meshes.
    for _ in 0..3 {
        renderer.step().unwrap();
    }
    let own = OwnAssets::of(renderer.world());
    eprintln!("the renderer's own assets: {own:?}");
    let mut app = Rendered { renderer, own };
    let cam = soak(&mut app, 400);
    assert!(app.renderer.world().get::<WindshieldStats>(cam).is_some());
    // The GPU path ran (the soak then checked that it made plans and kept
    // at most two).
    assert!(app.renderer.world().get_resource::<bevy_windshield_diffraction::GpuPsfContext>().is_some());
}
