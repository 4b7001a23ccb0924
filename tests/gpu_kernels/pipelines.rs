//! Pipelines are compiled once per device and shared by plans of every
//! size: a new FFT side or view size (a window resize) compiles no shader.

use super::support::device;
use bevy_windshield_diffraction::gpu::{GlareConvolver, GpuFft2, GpuPsf, plan_grid, twiddles};

#[test]
fn plans_of_new_sizes_compile_no_shader() {
    let Some((kernels, queue)) = device() else { return };
    let format = wgpu::TextureFormat::Rgba16Float;
    let _first = GlareConvolver::new(&kernels, plan_grid([320, 180], 20.0, 1024), format).expect("plans");
    let psf = GpuPsf::new(&kernels, 256).expect("plans");
    psf.psf_blocking(&queue, &vec![[0.5, 0.0]; 256 * 256], 1e-5, 550e-9, 0.7, true).expect("runs");
    let compiled = kernels.pipelines_compiled();
    assert_eq!(compiled, 6, "bright, multiply, composite, FFT lines, chirp, intensity");
    // A resized view, other PSF and FFT sides: new buffers, the same pipelines.
    for view in [[640u32, 360], [1280, 720], [97, 55]] {
        GlareConvolver::new(&kernels, plan_grid(view, 20.0, 1024), format).expect("plans");
    }
    let psf = GpuPsf::new_batched(&kernels, 512, 4).expect("plans");
    psf.psf_blocking(&queue, &vec![[0.5, 0.0]; 512 * 512], 1e-5, 550e-9, 0.7, true).expect("runs");
    GpuFft2::new(&kernels, 64, &twiddles(64)).expect("plans");
    assert_eq!(kernels.pipelines_compiled(), compiled, "a new size compiled a shader");
    // A new target format is a new composite pipeline, once.
    GlareConvolver::new(&kernels, plan_grid([320, 180], 20.0, 1024), wgpu::TextureFormat::Rgba8Unorm).expect("plans");
    GlareConvolver::new(&kernels, plan_grid([640, 360], 20.0, 1024), wgpu::TextureFormat::Rgba8Unorm).expect("plans");
    assert_eq!(kernels.pipelines_compiled(), compiled + 1);
}
