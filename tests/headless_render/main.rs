//! The plugin in a rendering Bevy app, headless, on a real adapter (Mesa's
//! lavapipe in CI): frames with and without glare, both glare modes, and
//! the plugin's GPU PSFs against its CPU ones. Without an adapter:
//! "skipped", except under CI, where the tests fail.

#[path = "../support/mod.rs"]
mod support;

mod colour_and_cameras;
mod glare_radiometry;
mod gpu_plugin;
mod gpu_readbacks;
mod lifecycle;
mod mask_gpu;
mod mask_upload;
mod occlusion;
mod render;
mod work_counters;
