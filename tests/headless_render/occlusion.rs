//! Occlusion as drawn: an opaque box in front of the test scene's headlight
//! takes its glare away, and a box over half of it leaves some in between.
//! The glare is what the windshield adds: the frame with glare less the
//! frame without, each with the same box.

use bevy::prelude::*;
use bevy_windshield_diffraction::test_utils::{HEADLIGHT_M, render_headlight_scene};
use bevy_windshield_diffraction::{GlareMode, Windshield};

/// The occluder halfway to the light: 1.5 m square, 0.1 m thick.
const BOX: Vec3 = Vec3::new(1.5, 1.5, 0.1);

const W: usize = 320;
const H: usize = 180;

/// Pixels within this many of the lamp's are left out of the sums: there
/// the lamp and its glare saturate the tonemapped frame, so that a dimmer
/// glare changes them little.
const CORE_PX: i64 = 12;

/// The headlight's pixel (Bevy's default 45° vertical field of view).
fn lamp_pixel() -> (i64, i64) {
    let t = 22.5f64.to_radians().tan();
    let ndc_x = (HEADLIGHT_M.x as f64 / -HEADLIGHT_M.z as f64) / (t * W as f64 / H as f64);
    let ndc_y = (HEADLIGHT_M.y as f64 / -HEADLIGHT_M.z as f64) / t;
    (((1.0 + ndc_x) / 2.0 * W as f64) as i64, ((1.0 - ndc_y) / 2.0 * H as f64) as i64)
}

/// The frame's summed relative luminance in display-linear light, outside
/// the lamp's core: each 8-bit sRGB value decoded (IEC 61966-2-1), then
/// Rec. 709 weights.
fn linear_luminance(rgba: &[u8]) -> f64 {
    let lin = |c: u8| {
        let v = c as f64 / 255.0;
        if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
    };
    let (cx, cy) = lamp_pixel();
    let mut sum = 0.0;
    for (i, p) in rgba.chunks_exact(4).enumerate() {
        let (x, y) = ((i % W) as i64, (i / W) as i64);
        if (x - cx).abs() > CORE_PX || (y - cy).abs() > CORE_PX {
            sum += 0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2]);
        }
    }
    sum
}

/// The light the windshield adds to the whole frame with `block` (centre,
/// size, metres) in the scene ([`linear_luminance`] with glare less without).
fn added_light(shield: Windshield, block: Option<(Vec3, Vec3)>) -> f64 {
    added_light_at(shield, block, None)
}

/// [`added_light`] with the camera's exposure set (None: Bevy's default).
fn added_light_at(shield: Windshield, block: Option<(Vec3, Vec3)>, ev100: Option<f32>) -> f64 {
    let frame = |shield: Option<Windshield>| {
        render_headlight_scene(shield, W as u32, H as u32, None, |world| {
            if let Some(ev100) = ev100 {
                let cams: Vec<Entity> = world.query_filtered::<Entity, With<Camera3d>>().iter(world).collect();
                for c in cams {
                    world.entity_mut(c).insert(bevy::camera::Exposure { ev100 });
                }
            }
            if let Some((at, size)) = block {
                let mesh = world.resource_mut::<Assets<Mesh>>().add(Cuboid::from_size(size));
                let paint = world
                    .resource_mut::<Assets<StandardMaterial>>()
                    .add(StandardMaterial { base_color: Color::srgb(0.1, 0.1, 0.1), ..default() });
                world.spawn((Mesh3d(mesh), MeshMaterial3d(paint), Transform::from_translation(at)));
            }
        })
        .unwrap()
    };
    let on = frame(Some(shield));
    let off = frame(None);
    linear_luminance(&on) - linear_luminance(&off)
}

#[test]
fn a_box_in_front_of_the_headlight_takes_its_glare_away_and_half_a_box_some_of_it() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let open = added_light(Windshield::default(), None);
    // Halfway to the light, on its line of sight: 1.5 m square.
    let hidden = added_light(Windshield::default(), Some((HEADLIGHT_M * 0.5, BOX)));
    // Five sixths of the way, its right edge on the line of sight: it
    // covers the lamp's left half.
    let sight = HEADLIGHT_M * (25.0 / 30.0);
    let half = added_light(Windshield::default(), Some((sight - Vec3::X * 1.0, Vec3::new(2.0, 2.0, 0.1))));
    eprintln!("glare added: {open:.0} in view, {hidden:.0} behind the box, {half:.0} half behind it");
    assert!(open > 1.0, "the unoccluded glare shows: {open}");
    assert!(hidden.abs() <= 0.02 * open, "a hidden headlight glares {hidden} against {open}");
    // In between. Half of the rays pass here (the ECS tests check the share
    // and that the glare is scaled by it); the tonemapped frame answers a
    // glare of half the brightness with less than half the change (measured
    // 0.83 of the light added outside the core), so the bound is loose.
    assert!(half > 0.1 * open && half < 0.9 * open, "half hidden: {half} against {open}");
}

#[test]
fn the_convolution_mode_glares_only_what_the_frame_shows() {
    if !super::support::adapter_or_skip() {
        return;
    }
    // Occlusion-correct by construction: the frame is the source, so a
    // lamp the frame does not show has no glare, with no test of its own.
    // Only the lamp's pixels (20 000 nits) pass the threshold: the road it
    // lights around the box would glare too, rightly.
    // A night exposure (ev100 1, an eye adapted to a dark road): at Bevy's
    // default (9.7, 416 times less) the lamp's 20 000 nits are 20 in the
    // HDR frame and the glare it makes beyond the lamp's core falls below
    // the 8-bit frame's steps (measured at 2.5: 0.87 of light added).
    let convolution =
        Windshield { glare_mode: GlareMode::Convolution, convolution_threshold_nits: 1000.0, ..Windshield::default() };
    let open = added_light_at(convolution.clone(), None, Some(1.0));
    let hidden = added_light_at(convolution, Some((HEADLIGHT_M * 0.5, BOX)), Some(1.0));
    eprintln!("convolution glare added: {open:.0} in view, {hidden:.0} behind the box");
    assert!(open > 1.0, "the unoccluded glare shows: {open}");
    assert!(hidden.abs() <= 0.02 * open, "a hidden headlight glares {hidden} against {open}");
}
