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
