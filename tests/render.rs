//! Headless render test (Mesa's lavapipe in CI): one emissive headlight
//! through the default streaked windshield, glare on and off. The glare
//! adds light around the source and leaves the rest of the frame alone.
//! Without an adapter: "skipped", except under CI, where it fails.

use bevy_windshield_diffraction::Windshield;
use bevy_windshield_diffraction::headless::{HEADLIGHT_M, render_headlight_frame};

fn has_adapter() -> bool {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let ok = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).is_ok();
    assert!(ok || std::env::var_os("CI").is_none(), "CI must have a Vulkan adapter (lavapipe)");
    if !ok {
        eprintln!("skipped: no adapter");
    }
    ok
}

fn luminance_in(px: &[u8], w: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> f64 {
    let mut s = 0.0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * w + x);
            s += 0.2126 * px[i] as f64 + 0.7152 * px[i + 1] as f64 + 0.0722 * px[i + 2] as f64;
        }
    }
    s
}

#[test]
fn glare_adds_light_around_the_headlight_only() {
    if !has_adapter() {
        return;
    }
    let (w, h) = (320usize, 180usize);
    let on = render_headlight_frame(Some(Windshield::default()), w as u32, h as u32).unwrap();
    let off = render_headlight_frame(None, w as u32, h as u32).unwrap();
    assert_eq!((on.len(), off.len()), (w * h * 4, w * h * 4));
    // The headlight's pixel (default 45° vertical field of view).
    let t = (22.5f64).to_radians().tan();
    let aspect = w as f64 / h as f64;
    let ndc_x = (HEADLIGHT_M.x as f64 / -HEADLIGHT_M.z as f64) / (t * aspect);
    let ndc_y = (HEADLIGHT_M.y as f64 / -HEADLIGHT_M.z as f64) / t;
    let (cx, cy) = (((1.0 + ndc_x) / 2.0 * w as f64) as usize, ((1.0 - ndc_y) / 2.0 * h as f64) as usize);
    let (r, far) = (16usize, 60usize);
    let near_on = luminance_in(&on, w, cx - r, cy - r, cx + r, cy + r);
    let near_off = luminance_in(&off, w, cx - r, cy - r, cx + r, cy + r);
    eprintln!("around the headlight: {near_off:.0} without glare, {near_on:.0} with");
    // Measured here: +7.4 % in the 32×32 window (the default 256² PSF spans
    // ±0.7°, a few pixels); the rest of the frame is bit-identical, so half
    // of that is a safe floor.
    assert!(near_on > 1.05 * near_off, "the glare adds light around the source: {near_on} vs {near_off}");
    // Far from the source (top-left corner region) nothing changes.
    let corner_on = luminance_in(&on, w, 0, 0, far, far);
    let corner_off = luminance_in(&off, w, 0, 0, far, far);
    assert_eq!(corner_on, corner_off, "far from the source the frame is unchanged");
}
