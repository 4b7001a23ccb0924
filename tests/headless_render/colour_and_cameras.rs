//! What real scenes need, as drawn. Colour: a red, an amber and a green
//! lamp each glare in their own chromaticity, measured on the HDR frame
//! (Rgba16Float, no tonemapping) as the light the glare adds around the
//! lamp, within 0.02 in CIE xy of the lamp's emitted colour. Cameras: a
//! second camera without a `Windshield` renders, bit for bit, the same frame
//! with the first camera's glare on and off, and a third camera with its own
//! `Windshield` sees its own glare and none of the first's.

use bevy::camera::{Hdr, RenderTarget};
use bevy::core_pipeline::tonemapping::Tonemapping;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat, TextureUsages};
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use half::f16;

const W: usize = 160;
const H: usize = 90;
/// The lamp, camera space (the camera at the origin looks along −z).
const LAMP_M: Vec3 = Vec3::new(-1.0, -0.3, -25.0);

/// CIE 1931 xy of linear Rec. 709 RGB (IEC 61966-2-1's matrix).
fn xy(rgb: [f64; 3]) -> [f64; 2] {
    let [r, g, b] = rgb;
    let x = 0.4124 * r + 0.3576 * g + 0.1805 * b;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = 0.0193 * r + 0.1192 * g + 0.9505 * b;
    let s = x + y + z;
    [x / s, y / s]
}

/// The HDR frame (linear RGB per pixel) of the lamp in `rgb` (linear,
/// scaled to 20 000 nits of luminance), with or without glare.
fn hdr_frame(rgb: Vec3, glare: bool) -> Vec<[f32; 3]> {
    let mut r = HeadlessRenderer::with_format(W as u32, H as u32, TextureFormat::Rgba16Float, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
        let y = 0.2126 * rgb.x + 0.7152 * rgb.y + 0.0722 * rgb.z;
        let c = rgb * (20_000.0 / y);
        let lamp = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: LinearRgba::rgb(c.x, c.y, c.z),
            ..default()
        });
        world.spawn((
            Mesh3d(bulb),
            MeshMaterial3d(lamp),
            GlareSource { intensity_lm: Some(4.0 * std::f32::consts::PI * 2000.0), ..default() },
            Transform::from_translation(LAMP_M),
        ));
        world.spawn((
            Camera3d::default(),
            RenderTarget::Image(target.into()),
            Tonemapping::None,
            Windshield { glare, ..Windshield::default() },
        ));
    });
    for _ in 0..8 {
        r.step().unwrap();
    }
    r.capture(0);
    r.step().unwrap();
    let bytes = r.take_captured().unwrap().remove(0).1;
    let v: Vec<f32> = bytes.chunks_exact(2).map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32()).collect();
    v.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect()
}

#[test]
fn red_amber_and_green_lamps_glare_in_their_own_chromaticity() {
    if !super::support::adapter_or_skip() {
        return;
    }
    // The lamp's pixel (Bevy's default 45° vertical field of view).
    let t = 22.5f64.to_radians().tan();
    let cx = ((1.0 + (LAMP_M.x as f64 / -LAMP_M.z as f64) / (t * W as f64 / H as f64)) / 2.0 * W as f64) as i64;
    let cy = ((1.0 - (LAMP_M.y as f64 / -LAMP_M.z as f64) / t) / 2.0 * H as f64) as i64;
    for (name, rgb) in
        [("red", Vec3::new(1.0, 0.02, 0.0)), ("amber", Vec3::new(1.0, 0.42, 0.0)), ("green", Vec3::new(0.0, 1.0, 0.45))]
    {
        let (on, off) = (hdr_frame(rgb, true), hdr_frame(rgb, false));
        // The light the glare adds outside the lamp's own ±4 px.
        let mut added = [0.0f64; 3];
        for (i, (a, b)) in on.iter().zip(&off).enumerate() {
            let (x, y) = ((i % W) as i64, (i / W) as i64);
            if (x - cx).abs() <= 4 && (y - cy).abs() <= 4 {
                continue;
            }
            for c in 0..3 {
                added[c] += (a[c] - b[c]) as f64;
            }
        }
        let (got, want) = (xy(added), xy([rgb.x as f64, rgb.y as f64, rgb.z as f64]));
        let err = (got[0] - want[0]).hypot(got[1] - want[1]);
        eprintln!("{name}: glare xy {got:.4?}, lamp xy {want:.4?}, distance {err:.4} (added {added:.3?})");
        assert!(added.iter().sum::<f64>() > 0.0, "{name}: the glare adds light");
        assert!(err <= 0.02, "{name}: the glare's chromaticity is {err:.4} from the lamp's");
    }
}

/// Frames of three cameras on one scene: A (target 0) with a windshield
/// whose glare is `a_glare`, B (target 1) without one, C (target 2, turned
/// 2° to the right) with its own windshield whose glare is `c_glare`.
fn three_cameras(a_glare: bool, c_glare: bool) -> [Vec<u8>; 3] {
    let mut targets = Vec::new();
    let mut r = HeadlessRenderer::new(W as u32, H as u32, |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        let mut second = || {
            let mut image = Image::new_fill(
                Extent3d { width: W as u32, height: H as u32, depth_or_array_layers: 1 },
                TextureDimension::D2,
                &[0, 0, 0, 255],
                TextureFormat::Rgba8UnormSrgb,
                bevy::asset::RenderAssetUsages::RENDER_WORLD,
            );
            image.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT | TextureUsages::COPY_SRC;
            world.resource_mut::<Assets<Image>>().add(image)
        };
        let (b, c) = (second(), second());
        let bulb = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
        let hot = world
            .resource_mut::<Assets<StandardMaterial>>()
            .add(StandardMaterial { emissive: LinearRgba::rgb(20_000.0, 18_000.0, 15_000.0), ..default() });
        world.spawn((
            Mesh3d(bulb),
            MeshMaterial3d(hot),
            PointLight { intensity: 2e6, range: 100.0, ..default() },
            Transform::from_translation(LAMP_M),
        ));
        let road = world.resource_mut::<Assets<Mesh>>().add(Plane3d::default().mesh().size(20.0, 200.0));
        let grey = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial::default());
        world.spawn((Mesh3d(road), MeshMaterial3d(grey), Transform::from_xyz(0.0, -1.2, -90.0)));
        world.spawn((
            Camera3d::default(),
            Camera { order: 0, ..default() },
            RenderTarget::Image(target.clone().into()),
            Windshield { glare: a_glare, ..Windshield::default() },
        ));
        // B is HDR as A is (a `Windshield` requires it), so that it differs
        // from A by the glare alone.
        world.spawn((
            Camera3d::default(),
            Camera { order: 1, ..default() },
            Hdr,
            RenderTarget::Image(b.clone().into()),
        ));
        world.spawn((
            Camera3d::default(),
            Camera { order: 2, ..default() },
            RenderTarget::Image(c.clone().into()),
            Transform::from_rotation(Quat::from_rotation_y(-2f32.to_radians())),
            Windshield { glare: c_glare, seed: 99, ..Windshield::default() },
        ));
        targets = vec![target, b, c];
    });
    for _ in 0..8 {
        r.step().unwrap();
    }
    for (i, t) in targets.iter().enumerate() {
        r.capture_image(t.clone(), i as u64);
    }
    r.step().unwrap();
    let frames = r.take_captured().unwrap();
    let mut out: [Vec<u8>; 3] = Default::default();
    for (tag, rgba) in frames {
        out[tag as usize] = rgba;
    }
    out
}

#[test]
fn each_camera_sees_its_own_glare_only() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let [a_on, b_with, c_with] = three_cameras(true, true);
    let [a_off, b_without, c_without] = three_cameras(false, true);
    let [_, _, c_own_off] = three_cameras(true, false);
    let differing = |p: &[u8], q: &[u8]| p.chunks(4).zip(q.chunks(4)).filter(|(a, b)| a != b).count();
    eprintln!(
        "pixels changed by A's glare: A {}, B {}, C {}; by C's own glare: C {}",
        differing(&a_on, &a_off),
        differing(&b_with, &b_without),
        differing(&c_with, &c_without),
        differing(&c_with, &c_own_off)
    );
    assert!(differing(&a_on, &a_off) > 50, "A's glare shows in A");
    assert!(b_with == b_without, "a camera without a windshield sees A's glare");
    assert!(c_with == c_without, "a camera with its own windshield sees A's glare");
    assert!(differing(&c_with, &c_own_off) > 50, "C's own glare shows in C");
}
