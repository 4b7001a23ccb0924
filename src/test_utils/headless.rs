//! Headless frames for tests, examples and docs: an app without windows
//! that renders to an image on any Vulkan adapter (Mesa's lavapipe
//! included) and reads frames back, and the test scene of one oncoming
//! headlight.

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

type Captured = Arc<Mutex<Vec<(u64, Image)>>>;

/// An app rendering into an sRGB RGBA8 image instead of a window, stepped
/// by hand. Frames are read back with [`HeadlessRenderer::capture`].
pub struct HeadlessRenderer {
    apps: SubApps,
    target: Handle<Image>,
    size: UVec2,
    captured: Captured,
    pending: usize,
}

impl HeadlessRenderer {
    /// Default plugins without a window, the windshield plugin, and a
    /// `width`×`height` target image; `configure` adds the scene (its
    /// camera renders to the handle it is given, `RenderTarget::Image`).
    pub fn new(width: u32, height: u32, configure: impl FnOnce(&mut App, Handle<Image>)) -> Self {
        Self::with_format(width, height, TextureFormat::Rgba8UnormSrgb, configure)
    }

    /// As [`HeadlessRenderer::new`] with a target of `format`: e.g.
    /// `Rgba16Float` with `Tonemapping::None` reads back the HDR values
    /// themselves (8 bytes a pixel), where an overflow shows as Inf.
    pub fn with_format(
        width: u32,
        height: u32,
        format: TextureFormat,
        configure: impl FnOnce(&mut App, Handle<Image>),
    ) -> Self {
        let mut app = App::new();
        app.add_plugins(
            DefaultPlugins
                .set(WindowPlugin { primary_window: None, exit_condition: ExitCondition::DontExit, ..default() })
                .set(RenderPlugin { synchronous_pipeline_compilation: true, ..default() })
                .disable::<WinitPlugin>(),
        )
        .add_plugins(crate::WindshieldDiffractionPlugin);
        let mut target = Image::new_uninit(
            Extent3d { width, height, depth_or_array_layers: 1 },
            TextureDimension::D2,
            format,
            RenderAssetUsages::RENDER_WORLD,
        );
        target.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT | TextureUsages::COPY_SRC;
        let target = app.world_mut().resource_mut::<Assets<Image>>().add(target);
        configure(&mut app, target.clone());
        app.finish();
        app.cleanup();
        // Stepped through the sub-apps so that each step can wait for the GPU.
        let apps = std::mem::take(app.sub_apps_mut());
        Self { apps, target, size: UVec2::new(width, height), captured: Arc::default(), pending: 0 }
    }

    /// The image the camera renders to.
    pub fn target(&self) -> &Handle<Image> {
        &self.target
    }

    /// Target size, pixels.
    pub fn size(&self) -> UVec2 {
        self.size
    }

    /// The main world.
    pub fn world(&self) -> &World {
        self.apps.main.world()
    }

    /// The main world, mutably.
    pub fn world_mut(&mut self) -> &mut World {
        self.apps.main.world_mut()
    }

    /// What the glare pass did in the last frame the render world prepared
    /// (None in an app without the glare pass).
    pub fn glare_pass_stats(&self) -> Option<crate::GlarePassStats> {
        self.world().get_resource::<crate::GlarePassReport>().map(|r| r.last())
    }

    /// The atlas slot of a PSF baked on the GPU ([`crate::GlarePsf::is_resident`]),
    /// read back: level 0 (the red channel, f16 as f32, row-major) and the
    /// slot's scale. For tests: the plugin itself never reads a slot.
    pub fn read_resident_slot(&self, psf: &crate::GlarePsf) -> Result<(Vec<f32>, f32), String> {
        let (rgb, scale) = self.read_resident_slot_rgb(psf)?;
        Ok((rgb.iter().map(|t| t[0]).collect(), scale))
    }

    /// [`HeadlessRenderer::read_resident_slot`] with all three channels.
    pub fn read_resident_slot_rgb(&self, psf: &crate::GlarePsf) -> Result<(Vec<[f32; 3]>, f32), String> {
        let resident = psf.resident.as_ref().ok_or("the PSF is not baked on the GPU")?;
        let world = self.world();
        let device = world.resource::<RenderDevice>().wgpu_device().clone();
        let queue: wgpu::Queue = (****world.resource::<bevy::render::renderer::RenderQueue>()).clone();
        let handle = world.resource::<crate::maths::glare_psf::AtlasHandle>().clone();
        let n = psf.n as u32;
        let row = (8 * n).next_multiple_of(256);
        let texels = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("test:slot"),
            size: (row * n) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let scale = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("test:scale"),
            size: 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        {
            let atlas = handle.0.lock().map_err(|_| "atlas poisoned")?;
            let atlas = atlas.as_ref().filter(|a| a.id() == resident.atlas_id).ok_or("the PSF's atlas is gone")?;
            let slot = resident.slot;
            let texture = atlas.texture(slot.page).ok_or("no such page")?;
            let (_, scales, _) = atlas.page(slot.page).ok_or("no such page")?;
            let mut encoder = device.create_command_encoder(&Default::default());
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: 0, z: slot.layer },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &texels,
                    layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: None },
                },
                wgpu::Extent3d { width: n, height: n, depth_or_array_layers: 1 },
            );
            encoder.copy_buffer_to_buffer(scales, 4 * slot.layer as u64, &scale, 0, 4);
            queue.submit([encoder.finish()]);
        }
        texels.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        scale.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        device.poll(PollType::Wait { submission_index: None, timeout: None }).map_err(|e| e.to_string())?;
        let data = texels.slice(..).get_mapped_range().to_vec();
        let level0 = (0..(n * n) as usize)
            .map(|i| {
                let o = (i / n as usize) * row as usize + 8 * (i % n as usize);
                std::array::from_fn(|c| half::f16::from_le_bytes([data[o + 2 * c], data[o + 2 * c + 1]]).to_f32())
            })
            .collect();
        let s = f32::from_le_bytes(scale.slice(..).get_mapped_range()[..4].try_into().map_err(|_| "scale")?);
        Ok((level0, s))
    }

    /// Runs one frame (main and render world) and waits for the GPU.
    pub fn step(&mut self) -> Result<(), String> {
        self.apps.update();
        self.apps
            .main
            .world()
            .resource::<RenderDevice>()
            .wgpu_device()
            .poll(PollType::Wait { submission_index: None, timeout: None })
            .map(|_| ())
            .map_err(|e| format!("GPU poll failed: {e}"))
    }

    /// Steps with virtual time paused (nothing moves, no wiper sweeps)
    /// until the renderer is ready: at least 8 frames, then until for 3
    /// frames in a row no pipeline waited and none was added (shaders load
    /// asynchronously, and the glare pass adds pipelines a few frames in;
    /// before that, frames lack what they should show). At most 600
    /// frames. Returns the frames it took. Recordings that start after it
    /// are the same on a fast or a slow machine.
    pub fn warm_up(&mut self) -> Result<usize, String> {
        use bevy::app::AppLabel;
        use bevy::render::{RenderApp, render_resource::PipelineCache};
        self.world_mut().resource_mut::<Time<Virtual>>().pause();
        let (mut quiet, mut steps, mut last_count) = (0, 0, usize::MAX);
        while steps < 600 {
            self.step()?;
            steps += 1;
            let (waiting, count) = self
                .apps
                .sub_apps
                .get(&RenderApp.intern())
                .and_then(|render| render.world().get_resource::<PipelineCache>())
                .map_or((false, 0), |c| (c.waiting_pipelines().next().is_some(), c.pipelines().count()));
            quiet = if waiting || count != last_count { 0 } else { quiet + 1 };
            last_count = count;
            if steps >= 8 && quiet >= 3 {
                break;
            }
        }
        self.world_mut().resource_mut::<Time<Virtual>>().unpause();
        Ok(steps)
    }

    /// Asks for the next frame [`HeadlessRenderer::step`] renders, tagged
    /// `tag`; it arrives a few steps later (see `take_captured`).
    pub fn capture(&mut self, tag: u64) {
        self.capture_image(self.target.clone(), tag);
    }

    /// As [`HeadlessRenderer::capture`], of another render-target `image`
    /// of the app (e.g. a second camera's; it needs `COPY_SRC` usage). Its
    /// frames arrive with the others: give them tags of their own.
    pub fn capture_image(&mut self, image: Handle<Image>, tag: u64) {
        let sink = self.captured.clone();
        self.world_mut().spawn(Screenshot::image(image)).observe(move |shot: On<ScreenshotCaptured>| {
            sink.lock().expect("not poisoned").push((tag, shot.image.clone()));
        });
        self.pending += 1;
    }

    /// The asked-for frames that have arrived so far, without stepping, as
    /// (tag, rows of the target's format: RGBA8 sRGB by default).
    pub fn take_arrived(&mut self) -> Vec<(u64, Vec<u8>)> {
        let frames = std::mem::take(&mut *self.captured.lock().expect("not poisoned"));
        self.pending -= frames.len().min(self.pending);
        frames.into_iter().filter_map(|(tag, image)| image.data.map(|d| (tag, d))).collect()
    }

    /// Steps (at most 30 more frames) until every asked-for frame has
    /// arrived; returns them as (tag, rows of the target's format) in the
    /// order asked.
    pub fn take_captured(&mut self) -> Result<Vec<(u64, Vec<u8>)>, String> {
        for _ in 0..30 {
            if self.captured.lock().expect("not poisoned").len() >= self.pending {
                break;
            }
            self.step()?;
        }
        let mut frames = std::mem::take(&mut *self.captured.lock().expect("not poisoned"));
        if frames.len() < self.pending {
            return Err(format!("{} of {} frames arrived", frames.len(), self.pending));
        }
        self.pending = 0;
        frames.sort_by_key(|(tag, _)| *tag);
        frames
            .into_iter()
            .map(|(tag, image)| image.data.map(|d| (tag, d)).ok_or_else(|| format!("frame {tag} has no data")))
            .collect()
    }
}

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
    render_headlight_frame_with(windshield, width, height, None)
}

/// The headlight's emissive luminance (linear RGB, nits) and radius
/// (metres) in [`render_headlight_frame`]'s scene.
pub const HEADLIGHT_NITS: [f32; 3] = [20000.0, 18000.0, 15000.0];
/// See [`HEADLIGHT_NITS`].
pub const HEADLIGHT_RADIUS_M: f32 = 0.08;

/// As [`render_headlight_frame`], the headlight carrying `marker` (e.g. an
/// intensity matching its emissive disc rather than its point light).
pub fn render_headlight_frame_with(
    windshield: Option<crate::Windshield>,
    width: u32,
    height: u32,
    marker: Option<crate::GlareSource>,
) -> Result<Vec<u8>, String> {
    render_headlight_scene(windshield, width, height, marker, |_| {})
}

/// As [`render_headlight_frame_with`], with `extra` adding to the scene
/// before the first frame (e.g. an occluder). A frame whose windshield
/// finds no source to draw (all hidden) is taken after a few steps rather
/// than waited on.
pub fn render_headlight_scene(
    windshield: Option<crate::Windshield>,
    width: u32,
    height: u32,
    marker: Option<crate::GlareSource>,
    extra: impl FnOnce(&mut World),
) -> Result<Vec<u8>, String> {
    let glare = windshield.is_some();
    let mut renderer = HeadlessRenderer::new(width, height, |app, target| {
        // Every frame's PSFs waited for: the frame is a function of the
        // scene alone (a bright source's widened PSF included).
        app.insert_resource(crate::PsfScheduling::WithinFrame);
        let world = app.world_mut();
        let road = world.resource_mut::<Assets<Mesh>>().add(Plane3d::default().mesh().size(20.0, 200.0));
        let asphalt = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
            base_color: Color::srgb(0.05, 0.05, 0.05),
            perceptual_roughness: 0.9,
            ..default()
        });
        world.spawn((Mesh3d(road), MeshMaterial3d(asphalt), Transform::from_xyz(0.0, -1.2, -90.0)));
        let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(HEADLIGHT_RADIUS_M));
        let [r, g, b] = HEADLIGHT_NITS;
        let hot = world
            .resource_mut::<Assets<StandardMaterial>>()
            // Exposed like every other light in the scene (Bevy's default
            // weight, 0, shows an emissive's nits as they are), so that the
            // lamp, the road it lights and its glare share one scale.
            .add(StandardMaterial { emissive: LinearRgba::rgb(r, g, b), emissive_exposure_weight: 1.0, ..default() });
        let mut light = world.spawn((
            Mesh3d(bulb),
            MeshMaterial3d(hot),
            PointLight { intensity: 2e6, range: 100.0, ..default() },
            Transform::from_translation(HEADLIGHT_M),
        ));
        if let Some(marker) = marker {
            light.insert(marker);
        }
        // Both frames are HDR (a Windshield requires Hdr), so they differ
        // only by the glare.
        let mut camera = world.spawn((Camera3d::default(), RenderTarget::Image(target.into()), Transform::IDENTITY));
        camera.insert(bevy::camera::Hdr);
        if let Some(w) = windshield {
            camera.insert(w);
        }
        extra(world);
    });
    for step in 0..4000 {
        renderer.step()?;
        let world = renderer.world_mut();
        let drawn = world.query::<&crate::GlareInstances>().iter(world).filter(|g| !g.sources.is_empty()).count();
        let kernels = world.query::<&crate::ConvolutionGlare>().iter(world).count();
        // Nothing to wait for: every source this windshield sees is hidden.
        let nothing_to_draw = step >= 8
            && world.query::<&crate::VisibleGlare>().iter(world).all(|g| g.sources.is_empty() && g.kernel.is_none());
        if !glare || drawn + kernels > 0 || nothing_to_draw {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    for _ in 0..3 {
        renderer.step()?;
    }
    renderer.capture(0);
    renderer.step()?;
    let mut frames = renderer.take_captured()?;
    Ok(frames.remove(0).1)
}
