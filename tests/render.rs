//! Headless render test (Mesa's lavapipe in CI): one emissive headlight
//! through the default streaked windshield, glare on and off. The glare
//! adds light around the source and leaves the rest of the frame alone.
//! Without an adapter: "skipped", except under CI, where it fails.

use bevy_windshield_diffraction::Windshield;
use bevy_windshield_diffraction::headless::{HEADLIGHT_M, render_headlight_frame};

use bevy_windshield_diffraction::headless::luminance_in;

#[test]
fn glare_adds_light_around_the_headlight_only() {
    if !bevy_windshield_diffraction::headless::vulkan_adapter_or_skip() {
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

/// 1e5 : 1 through the HDR path (issue 9): a headlight 1e5 times brighter
/// than a uniform emissive backdrop, and a light 1e6 times stronger again,
/// with glare on and off, bloom on: no pixel lit without the glare is
/// black with it (a NaN in the HDR target shows black), the backdrop's
/// corners are unchanged, the glare adds light. (Overflow of the f16 target
/// itself is prevented by `draw::MAX_GLARE_HDR_VALUE`; with the clamp
/// removed this test still passed on lavapipe, so it does not prove it.)
#[test]
fn a_1e5_to_1_headlight_neither_overflows_nor_disturbs_the_backdrop() {
    use bevy::camera::{Exposure, RenderTarget};
    use bevy::prelude::*;
    use bevy_windshield_diffraction::headless::HeadlessRenderer;
    use bevy_windshield_diffraction::prelude::*;
    if !bevy_windshield_diffraction::headless::vulkan_adapter_or_skip() {
        return;
    }
    let (w, h) = (160usize, 90usize);
    // The low beam of the night drive, then a light 1e6 times stronger
    // (whose glare would overflow f16 unless the quad is clamped).
    for intensity_lm in [4.0 * std::f32::consts::PI * 500.0, 6.3e9] {
        let frame = |glare: bool| {
            let mut r = HeadlessRenderer::new(w as u32, h as u32, move |app, target| {
                app.insert_resource(PsfScheduling::WithinFrame);
                let world = app.world_mut();
                let backdrop_nits = 1.0;
                let flat = world.resource_mut::<Assets<Mesh>>().add(Rectangle::new(400.0, 400.0));
                let back = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
                    base_color: Color::BLACK,
                    emissive: LinearRgba::rgb(backdrop_nits, backdrop_nits, backdrop_nits),
                    ..default()
                });
                world.spawn((Mesh3d(flat), MeshMaterial3d(back), Transform::from_xyz(0.0, 0.0, -60.0)));
                let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.15));
                let hot = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
                    emissive: LinearRgba::rgb(1e5 * backdrop_nits, 1e5 * backdrop_nits, 1e5 * backdrop_nits),
                    ..default()
                });
                // A low beam's intensity towards the driver, as the night drive's.
                world.spawn((
                    Mesh3d(bulb),
                    MeshMaterial3d(hot),
                    GlareSource { intensity_lm: Some(intensity_lm), ..default() },
                    Transform::from_xyz(-1.0, -0.3, -20.0),
                ));
                // EV100 2.2 puts the 1-nit backdrop near mid-grey.
                let mut camera =
                    world.spawn((Camera3d::default(), RenderTarget::Image(target.into()), Exposure { ev100: 2.2 }));
                camera.insert(Windshield { glare, patch_resolution: 512, ..Windshield::default() });
            });
            for _ in 0..6 {
                r.step().unwrap();
            }
            r.capture(0);
            r.step().unwrap();
            r.take_captured().unwrap().remove(0).1
        };
        let on = frame(true);
        let off = frame(false);
        let lum = |p: &[u8]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
        let backdrop = lum(&off[..4]);
        eprintln!("backdrop pixel {backdrop:.0} of 255");
        assert!(backdrop > 20.0 && backdrop < 235.0, "the backdrop is neither black nor clipped");
        let blackened =
            on.chunks(4).zip(off.chunks(4)).filter(|(a, b)| a[..3] == [0, 0, 0] && b[..3] != [0, 0, 0]).count();
        assert_eq!(blackened, 0, "glare overflowed the f16 HDR target (Inf/NaN shows black)");
        // The corners are far outside the PSF window: unchanged.
        for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
            let i = 4 * (y * w + x);
            assert_eq!(on[i..i + 3], off[i..i + 3], "corner ({x}, {y}) unchanged");
        }
        let total = |f: &[u8]| f.chunks(4).map(lum).sum::<f64>();
        assert!(total(&on) > total(&off), "the glare adds light");
    }
}
