//! Helpers for tests, benchmarks and the examples' headless modes, behind
//! the `test-utils` feature (a game never compiles them): the
//! [`headless`] renderer with its one-headlight scene, Vulkan devices that
//! skip or fail by CI's rule, and frame measurements.

pub mod headless;

pub use headless::{
    HEADLIGHT_M, HEADLIGHT_NITS, HEADLIGHT_RADIUS_M, HeadlessRenderer, render_headlight_frame,
    render_headlight_frame_with, render_headlight_scene,
};

/// A frame size written `WxH` in pixels, each between 16 and 8192, as the
/// examples' `--size` takes it; the error names the value and the range.
pub fn parse_frame_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{s:?} is invalid: must be WxH with each between 16 and 8192 pixels, e.g. 1280x720");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

fn vulkan_adapter() -> Result<wgpu::Adapter, String> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| e.to_string())
}

/// For tests: whether a Vulkan adapter exists. Without one it prints
/// "skipped: no adapter" and returns false, except when `CI` is set: CI
/// installs lavapipe, so a missing adapter there is a broken setup and this
/// panics (the GPU tests fail, not skip).
pub fn vulkan_adapter_or_skip() -> bool {
    vulkan_device_or_skip().is_some()
}

/// For tests and benchmarks: a device on the first Vulkan adapter, with
/// timestamp queries where the adapter has them, and the adapter's
/// description; or why there is none.
pub fn vulkan_device() -> Result<(wgpu::Device, wgpu::Queue, wgpu::AdapterInfo), String> {
    let adapter = vulkan_adapter()?;
    let descriptor = wgpu::DeviceDescriptor {
        required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
        ..Default::default()
    };
    let (device, queue) = bevy::tasks::block_on(adapter.request_device(&descriptor)).map_err(|e| e.to_string())?;
    Ok((device, queue, adapter.get_info()))
}

/// For tests: [`vulkan_device`], or "skipped: no adapter" and None — except
/// under CI (`CI` set), where a missing adapter panics.
pub fn vulkan_device_or_skip() -> Option<(wgpu::Device, wgpu::Queue)> {
    match vulkan_device() {
        Ok((device, queue, info)) => {
            eprintln!("adapter: {} ({:?})", info.name, info.device_type);
            Some((device, queue))
        }
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "CI must have a Vulkan adapter (lavapipe): {e}");
            eprintln!("skipped: no adapter ({e})");
            None
        }
    }
}

/// For tests: the summed Rec. 709 luma of the pixels in `[x0, x1) × [y0,
/// y1)` of an RGBA8 frame `width` pixels wide.
pub fn luminance_in(rgba: &[u8], width: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> f64 {
    let mut s = 0.0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * width + x);
            s += 0.2126 * rgba[i] as f64 + 0.7152 * rgba[i + 1] as f64 + 0.0722 * rgba[i + 2] as f64;
        }
    }
    s
}
