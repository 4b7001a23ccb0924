//! Headless frames for tests, examples and docs: a dark road with one
//! oncoming headlight 30 m ahead, rendered without a window (any Vulkan
//! adapter, Mesa's lavapipe included), with or without a windshield.

use bevy::{
    app::SubApps,
    asset::RenderAssetUsages,
    camera::RenderTarget,
    prelude::*,
    render::{
        RenderPlugin,
        render_resource::{Extent3d, PollType, TextureDimension, TextureFormat, TextureUsages},
        renderer::RenderDevice,
        view::screenshot::{Screenshot, ScreenshotCaptured},
    },
    window::ExitCondition,
    winit::WinitPlugin,
};
use std::sync::{Arc, Mutex};

/// Where the headlight is, camera space (metres; the camera looks along −z).
pub const HEADLIGHT_M: Vec3 = Vec3::new(-1.5, -0.5, -30.0);

/// Renders one `width`×`height` frame (sRGB RGBA8, row-major) of the test
/// scene through `windshield` (None: no glare). Waits (up to ~20 s) for the
/// glare PSFs, which run on the async pool.
pub fn render_headlight_frame(
    windshield: Option<crate::Windshield>,
    width: u32,
    height: u32,
) -> Result<Vec<u8>, String> {
    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(WindowPlugin { primary_window: None, exit_condition: ExitCondition::DontExit, ..default() })
            .set(RenderPlugin { synchronous_pipeline_compilation: true, ..default() })
            .disable::<WinitPlugin>(),
    )
    .add_plugins(crate::WindshieldDiffractionPlugin);
    app.finish();
    app.cleanup();
    let mut apps: SubApps = std::mem::take(app.sub_apps_mut());
    let glare = windshield.is_some();
    let world = apps.main.world_mut();
    let mut target = Image::new_uninit(
        Extent3d { width, height, depth_or_array_layers: 1 },
        TextureDimension::D2,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    target.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT | TextureUsages::COPY_SRC;
    let target = world.resource_mut::<Assets<Image>>().add(target);
    let road = world.resource_mut::<Assets<Mesh>>().add(Plane3d::default().mesh().size(20.0, 200.0));
    let asphalt = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
        base_color: Color::srgb(0.05, 0.05, 0.05),
        perceptual_roughness: 0.9,
        ..default()
    });
    world.spawn((Mesh3d(road), MeshMaterial3d(asphalt), Transform::from_xyz(0.0, -1.2, -90.0)));
    let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.08));
    let hot = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial { emissive: LinearRgba::rgb(20000.0, 18000.0, 15000.0), ..default() });
    world.spawn((
        Mesh3d(bulb),
        MeshMaterial3d(hot),
        PointLight { intensity: 2e6, range: 100.0, ..default() },
        Transform::from_translation(HEADLIGHT_M),
    ));
    let mut camera =
        world.spawn((Camera3d::default(), RenderTarget::Image(target.clone().into()), Transform::IDENTITY));
    // Both frames are HDR (a Windshield requires Hdr), so they differ only
    // by the glare.
    camera.insert(bevy::camera::Hdr);
    if let Some(w) = windshield {
        camera.insert(w);
    }
    let step = |apps: &mut SubApps| -> Result<(), String> {
        apps.update();
        apps.main
            .world()
            .resource::<RenderDevice>()
            .wgpu_device()
            .poll(PollType::Wait { submission_index: None, timeout: None })
            .map(|_| ())
            .map_err(|e| format!("GPU poll failed: {e}"))
    };
    for _ in 0..4000 {
        step(&mut apps)?;
        let sprites = apps.main.world_mut().query::<&crate::GlareSprite>().iter(apps.main.world()).count();
        if !glare || sprites > 0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    for _ in 0..3 {
        step(&mut apps)?;
    }
    let captured: Arc<Mutex<Option<Image>>> = Arc::default();
    let sink = captured.clone();
    apps.main.world_mut().spawn(Screenshot::image(target)).observe(move |shot: On<ScreenshotCaptured>| {
        *sink.lock().expect("not poisoned") = Some(shot.image.clone());
    });
    for _ in 0..10 {
        step(&mut apps)?;
        if let Some(image) = captured.lock().expect("not poisoned").take() {
            return image.data.ok_or_else(|| "the screenshot has no data".into());
        }
    }
    Err("no screenshot arrived".into())
}
