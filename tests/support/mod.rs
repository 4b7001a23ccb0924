//! Helpers shared by the test binaries (each includes this module).
#![allow(dead_code)]

use bevy_windshield_diffraction::gpu::GpuKernels;
use bevy_windshield_diffraction::test_utils;

/// The kernels and queue of a device on the first Vulkan adapter (Mesa's
/// lavapipe in CI), or None after printing "skipped: no adapter"; under CI
/// (`CI` set) a missing adapter fails the test instead.
pub fn device() -> Option<(GpuKernels, wgpu::Queue)> {
    test_utils::vulkan_device_or_skip().map(|(device, queue)| (GpuKernels::new(&device), queue))
}

/// Whether a Vulkan adapter exists (the same rule as [`device`]).
pub fn adapter_or_skip() -> bool {
    test_utils::vulkan_adapter_or_skip()
}

/// A 64×64 headless app with four point lights 30 m ahead, side by side,
/// seen through a single-window windshield whose PSFs run on `compute`,
/// waited for within each frame.
pub fn four_lights(compute: bevy_windshield_diffraction::PsfCompute) -> test_utils::HeadlessRenderer {
    let shield = bevy_windshield_diffraction::Windshield { glare_reach_rad: 0.0, ..Default::default() };
    four_lights_through(compute, shield)
}

/// [`four_lights`] through `shield` (its `psf_compute` replaced).
pub fn four_lights_through(
    compute: bevy_windshield_diffraction::PsfCompute,
    shield: bevy_windshield_diffraction::Windshield,
) -> test_utils::HeadlessRenderer {
    use bevy::prelude::*;
    use bevy_windshield_diffraction::{PsfScheduling, Windshield};
    test_utils::HeadlessRenderer::new(64, 64, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        for x in [-3.0, -1.0, 1.0, 3.0] {
            world.spawn((PointLight { intensity: 1e5, ..default() }, Transform::from_xyz(x, -0.3, -30.0)));
        }
        world.spawn((
            Camera3d::default(),
            bevy::camera::RenderTarget::Image(target.into()),
            Windshield { psf_compute: compute, ..shield.clone() },
        ));
    })
}

/// Whether the renderer's device has timestamp queries (the plugin then
/// times its GPU passes).
/// A `w`×`h` headless app stepped at 30 frames a second: a camera seen
/// through `shield`, with the driver's blade wiping fast. Returns the app
/// and the camera.
pub fn wiping_camera(
    w: u32,
    h: u32,
    shield: bevy_windshield_diffraction::Windshield,
) -> (test_utils::HeadlessRenderer, bevy::prelude::Entity) {
    use bevy::prelude::*;
    use bevy_windshield_diffraction::{Wiper, WiperMode};
    let mut cam = Entity::PLACEHOLDER;
    let r = test_utils::HeadlessRenderer::new(w, h, |app, target| {
        app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(std::time::Duration::from_secs_f64(
            1.0 / 30.0,
        )));
        cam = app
            .world_mut()
            .spawn((Camera3d::default(), Camera::default(), bevy::camera::RenderTarget::Image(target.into()), shield))
            .id();
        app.world_mut().spawn(Wiper { mode: WiperMode::High, ..Wiper::driver(cam) });
    });
    (r, cam)
}

/// Switches every blade off and steps until `cam`'s mask has been left
/// alone for three frames (the blade parked), at most 120 frames.
pub fn park_blades(r: &mut test_utils::HeadlessRenderer, cam: bevy::prelude::Entity) {
    use bevy_windshield_diffraction::{WindshieldStats, Wiper, WiperMode};
    for mut w in r.world_mut().query::<&mut Wiper>().iter_mut(r.world_mut()) {
        w.mode = WiperMode::Off;
    }
    let mut quiet = 0;
    for _ in 0..120 {
        r.step().unwrap();
        let written = r.world().get::<WindshieldStats>(cam).unwrap().mask_texels_written;
        quiet = if written == 0 { quiet + 1 } else { 0 };
        if quiet >= 3 {
            return;
        }
    }
    panic!("the blade did not park in 120 frames");
}

/// The main world's data of the mask image of `cam`'s windshield.
pub fn mask_data(r: &test_utils::HeadlessRenderer, cam: bevy::prelude::Entity) -> Vec<u8> {
    use bevy::prelude::*;
    let mask = r.world().get::<bevy_windshield_diffraction::WindshieldMask>(cam).expect("a mask");
    r.world().resource::<Assets<Image>>().get(&mask.image).and_then(|i| i.data.clone()).expect("mask data")
}

pub fn timestamps(r: &test_utils::HeadlessRenderer) -> bool {
    r.world().resource::<bevy::render::renderer::RenderDevice>().features().contains(wgpu::Features::TIMESTAMP_QUERY)
}

/// The complex samples of `buffer`'s first `bytes` (which must allow COPY_SRC), read back.
pub fn read_buffer(
    kernels: &bevy_windshield_diffraction::gpu::GpuKernels,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    bytes: u64,
) -> Vec<[f32; 2]> {
    let device = kernels.device();
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test:readback"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(buffer, 0, &readback, 0, bytes);
    queue.submit([encoder.finish()]);
    let slice = readback.slice(..);
    slice.map_async(wgpu::MapMode::Read, |r| r.expect("maps"));
    device.poll(wgpu::PollType::wait_indefinitely()).expect("polls");
    let out = bytemuck::pod_collect_to_vec(&slice.get_mapped_range());
    readback.unmap();
    out
}

/// A single window's radial cos² taper at sample `i` of `n`², over the
/// outer 40 % of the inscribed circle, zero beyond it: the CPU's drawn
/// glare by its definition, written out here as the tests' reference.
pub fn window_taper(i: usize, n: usize) -> f64 {
    let c = (n / 2) as f64;
    let (y, x) = ((i / n) as f64 - c, (i % n) as f64 - c);
    let r = (x * x + y * y).sqrt() / c;
    if r <= 0.6 {
        1.0
    } else if r >= 1.0 {
        0.0
    } else {
        (std::f64::consts::FRAC_PI_2 * (r - 0.6) / 0.4).cos().powi(2)
    }
}
