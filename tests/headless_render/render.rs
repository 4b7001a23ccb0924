//! Headless render test (Mesa's lavapipe in CI): one emissive headlight
//! through the default streaked windshield, glare on and off. The glare
//! adds light around the source and leaves the rest of the frame alone.
//! Without an adapter: "skipped", except under CI, where it fails.

use bevy_windshield_diffraction::Windshield;
use bevy_windshield_diffraction::test_utils::{HEADLIGHT_M, render_headlight_frame};

use bevy_windshield_diffraction::test_utils::luminance_in;

#[test]
fn glare_adds_light_around_the_headlight_only() {
    if !super::support::adapter_or_skip() {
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
    // Measured here: +11.7 % in the 32×32 window (+7.4 % before the PSF
    // textures had mip levels; the default 256² PSF spans ±0.7°, a few
    // pixels); the rest of the frame is bit-identical, so 5 % is a safe floor.
    assert!(near_on > 1.05 * near_off, "the glare adds light around the source: {near_on} vs {near_off}");
    // Far from the source (top-left corner region) nothing changes.
    let corner_on = luminance_in(&on, w, 0, 0, far, far);
    let corner_off = luminance_in(&off, w, 0, 0, far, far);
    assert_eq!(corner_on, corner_off, "far from the source the frame is unchanged");
}

/// The glare does not depend on the camera's near plane: with a near plane
/// of 0.5 m (beyond the glare quads' 0.12 m, as a simulator may set it for
/// depth precision) the README's headlight gets the light it gets at Bevy's
/// default 0.1 m, within 1 %. Before the glare pass set its own depth, the
/// near plane clipped every quad and the glare vanished.
#[test]
fn the_glare_does_not_depend_on_the_near_plane() {
    use bevy::prelude::{Camera3d, Entity, PerspectiveProjection, Projection, With};
    use bevy_windshield_diffraction::test_utils::render_headlight_scene;
    if !super::support::adapter_or_skip() {
        return;
    }
    let (w, h) = (320usize, 180usize);
    let with_near = |near: f32, glare: bool| {
        render_headlight_scene(glare.then(Windshield::default), w as u32, h as u32, None, move |world| {
            let cams: Vec<Entity> = world.query_filtered::<Entity, With<Camera3d>>().iter(world).collect();
            for c in cams {
                world
                    .entity_mut(c)
                    .insert(Projection::Perspective(PerspectiveProjection { near, ..Default::default() }));
            }
        })
        .unwrap()
    };
    let lum = |f: &[u8]| luminance_in(f, w, 0, 0, w - 1, h - 1);
    let added = |near: f32| lum(&with_near(near, true)) - lum(&with_near(near, false));
    let (default_near, far_near) = (added(0.1), added(0.5));
    eprintln!("glare's added luma: near 0.1 m {default_near:.0}, near 0.5 m {far_near:.0}");
    assert!(default_near > 0.0, "the glare adds light");
    assert!((far_near / default_near - 1.0).abs() <= 0.01, "near 0.5 m: {far_near} against {default_near}");
}

/// What a new user sees: `Windshield::default()` on the README's scene
/// (an emissive headlight and its point light 30 m ahead, 480×270, Bevy's
/// 45° field of view). The glare is a streak, not a bigger dot: it adds
/// light more than 6 pixels from the lamp over more than 100 pixels (the
/// single 256² window of before added none beyond 6), those pixels lie
/// along one line (their spread across it under a tenth of their spread
/// along it) perpendicular, on screen, to the residue's arcs, and its
/// profile along the line falls with no step at the end of the quad.
#[test]
fn the_default_glare_is_a_streak_not_a_dot() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (w, h) = (480usize, 270usize);
    let on = render_headlight_frame(Some(Windshield::default()), w as u32, h as u32).unwrap();
    let off = render_headlight_frame(None, w as u32, h as u32).unwrap();
    if let Some(dir) = std::env::var_os("WINDSHIELD_TEST_DUMP") {
        for (name, f) in [("streak_on", &on), ("streak_off", &off)] {
            let mut ppm = format!("P6 {w} {h} 255\n").into_bytes();
            f.chunks_exact(4).for_each(|p| ppm.extend_from_slice(&p[..3]));
            std::fs::write(std::path::Path::new(&dir).join(format!("{name}.ppm")), ppm).unwrap();
        }
    }
    let t = (22.5f64).to_radians().tan();
    let ndc_x = (HEADLIGHT_M.x as f64 / -HEADLIGHT_M.z as f64) / (t * w as f64 / h as f64);
    let ndc_y = (HEADLIGHT_M.y as f64 / -HEADLIGHT_M.z as f64) / t;
    let (cx, cy) = ((1.0 + ndc_x) / 2.0 * w as f64, (1.0 - ndc_y) / 2.0 * h as f64);
    let luma =
        |f: &[u8], i: usize| 0.2126 * f[4 * i] as f64 + 0.7152 * f[4 * i + 1] as f64 + 0.0722 * f[4 * i + 2] as f64;
    let mut lit = Vec::new();
    for i in 0..w * h {
        let (x, y) = ((i % w) as f64 + 0.5 - cx, (i / w) as f64 + 0.5 - cy);
        if x.hypot(y) > 6.0 && luma(&on, i) > luma(&off, i) + 1.0 {
            lit.push((x, y));
        }
    }
    eprintln!("pixels lit by the glare beyond 6 px: {}", lit.len());
    assert!(lit.len() > 100, "the glare reaches beyond 6 pixels over {} pixels only", lit.len());
    let m = |f: &dyn Fn(&(f64, f64)) -> f64| lit.iter().map(f).sum::<f64>() / lit.len() as f64;
    let (sxx, syy, sxy) = (m(&|p| p.0 * p.0), m(&|p| p.1 * p.1), m(&|p| p.0 * p.1));
    let axis = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (along, across) = (
        lit.iter().map(|p| (p.0 * axis.cos() + p.1 * axis.sin()).powi(2)).sum::<f64>(),
        lit.iter().map(|p| (-p.0 * axis.sin() + p.1 * axis.cos()).powi(2)).sum::<f64>(),
    );
    eprintln!("streak axis {:.1}°, spread across/along {:.3}", axis.to_degrees(), (across / along).sqrt());
    assert!((across / along).sqrt() < 0.1, "a line, not a blob: spread ratio {:.3}", (across / along).sqrt());
    let expected = residue_streak_normal_on_screen(&Windshield::default(), w, h);
    let d = (axis - expected).rem_euclid(std::f64::consts::PI);
    let off_by = d.min(std::f64::consts::PI - d).to_degrees();
    assert!(off_by < 15.0, "streak {off_by:.1}° off the residue's normal");
    // No window edge along the streak: on each side it either runs out of
    // the frame or fades out (at most 8 of 255 in its last 3 pixels), not a
    // bright line cut off at the reach (110–150 of 255 falling to 0 within
    // two pixels, before a bright source's reach was widened).
    let (c, s) = (axis.cos(), axis.sin());
    let mut profile = std::collections::BTreeMap::<i64, f64>::new();
    for i in 0..w * h {
        let (x, y) = ((i % w) as f64 + 0.5 - cx, (i / w) as f64 + 0.5 - cy);
        if (-x * s + y * c).abs() <= 2.5 {
            let k = (x * c + y * s).round() as i64;
            let added = (luma(&on, i) - luma(&off, i)).max(0.0);
            let e = profile.entry(k).or_insert(0.0);
            *e = e.max(added);
        }
    }
    for side in [1i64, -1] {
        let along: Vec<(i64, f64)> =
            profile.iter().filter(|(k, _)| **k * side > 6).map(|(k, v)| (*k * side, *v)).collect();
        let (frame_end, _) = *along.iter().max_by_key(|(k, _)| *k).expect("the axis leaves the lamp");
        let Some(&(end, _)) = along.iter().filter(|(_, v)| *v > 1.0).max_by_key(|(k, _)| *k) else { continue };
        let tail: Vec<f64> = along.iter().filter(|(k, _)| *k > end - 3 && *k <= end).map(|(_, v)| *v).collect();
        eprintln!("side {side}: lit to {end} of {frame_end} px along the streak, its last pixels {tail:?}");
        assert!(
            end >= frame_end - 3 || tail.iter().all(|v| *v <= 8.0),
            "side {side}: the streak is cut off at {end} px: {tail:?}"
        );
    }
}

/// 1e5 : 1 through the HDR path: a headlight 1e5 times brighter
/// than a uniform emissive backdrop, and a light 1e6 times stronger again,
/// with glare on and off: no pixel lit without the glare is black with it
/// (a NaN in the HDR target shows black), the backdrop's corners are
/// unchanged, the glare adds light. The displayed frame hides an overflow
/// (a saturated or Inf texel shows white), so the HDR values themselves are
/// read back too (an Rgba16Float target, no tonemapping): the glare adds at
/// most the clamp to any of them, none is Inf or NaN.
/// Without the glare clamp (`MAX_GLARE_HDR_VALUE`) the stronger light's
/// glare stores Inf and this fails.
#[test]
fn a_1e5_to_1_headlight_neither_overflows_nor_disturbs_the_backdrop() {
    use bevy::camera::{Exposure, RenderTarget};
    use bevy::core_pipeline::tonemapping::Tonemapping;
    use bevy::prelude::*;
    use bevy::render::render_resource::TextureFormat;
    use bevy_windshield_diffraction::MAX_GLARE_HDR_VALUE;
    use bevy_windshield_diffraction::prelude::*;
    use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
    use half::f16;
    if !super::support::adapter_or_skip() {
        return;
    }
    let (w, h) = (160usize, 90usize);
    // The low beam of the night drive, then a light 1e6 times stronger
    // (whose glare would overflow f16 unless the quad is clamped).
    for intensity_lm in [4.0 * std::f32::consts::PI * 500.0, 6.3e9] {
        let frame = |glare: bool, hdr: bool| {
            let format = if hdr { TextureFormat::Rgba16Float } else { TextureFormat::Rgba8UnormSrgb };
            let mut r = HeadlessRenderer::with_format(w as u32, h as u32, format, move |app, target| {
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
                if hdr {
                    camera.insert(Tonemapping::None);
                }
            });
            for _ in 0..6 {
                r.step().unwrap();
            }
            r.capture(0);
            r.step().unwrap();
            r.take_captured().unwrap().remove(0).1
        };
        // The glare added to each HDR value (the bulb itself may saturate
        // f16 in both frames: it is the scene's, not the glare's).
        let values =
            |f: &[u8]| -> Vec<f32> { f.chunks_exact(2).map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32()).collect() };
        let (hdr_on, hdr_off) = (values(&frame(true, true)), values(&frame(false, true)));
        let broken = hdr_on.iter().filter(|v| !v.is_finite()).count();
        let most_added = hdr_on.iter().zip(&hdr_off).map(|(a, b)| a - b).fold(0.0f32, f32::max);
        eprintln!("{intensity_lm:.0} lm: most glare added to an HDR value {most_added:.0}, {broken} non-finite");
        // One quad adds at most MAX_GLARE_HDR_VALUE (16 384) to a texel; an
        // unclamped quad reaches f16's limit, stored as Inf or (lavapipe)
        // saturated to 65 504.
        assert!(
            broken == 0 && most_added <= 1.01 * MAX_GLARE_HDR_VALUE,
            "glare overflowed the f16 HDR target: {most_added} added, {broken} Inf/NaN"
        );
        assert!(most_added > 0.0, "the HDR frame holds the glare");
        let on = frame(true, false);
        let off = frame(false, false);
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

/// The principal axis (radians, x right, y down, modulo π) and the summed
/// luma of the light `on` adds to `off` within `r` pixels of (cx, cy).
fn added_light_axis(on: &[u8], off: &[u8], w: usize, (cx, cy): (usize, usize), r: usize) -> (f64, f64) {
    let (mut sxx, mut syy, mut sxy, mut total) = (0.0, 0.0, 0.0, 0.0);
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            let i = 4 * (y * w + x);
            let luma = |f: &[u8]| 0.2126 * f[i] as f64 + 0.7152 * f[i + 1] as f64 + 0.0722 * f[i + 2] as f64;
            let d = (luma(on) - luma(off)).max(0.0);
            let (dx, dy) = (x as f64 - cx as f64, y as f64 - cy as f64);
            sxx += d * dx * dx;
            syy += d * dy * dy;
            sxy += d * dx * dy;
            total += d;
        }
    }
    (0.5 * (2.0 * sxy).atan2(sxx - syy), total)
}

/// `GlareMode::Convolution` through Bevy's frame (the `Core3d` pass before
/// bloom): it adds light around the headlight, blackens no pixel, and its
/// streak runs the way the per-source quad's does, with a comparable amount
/// of light (the headlight sits 3° off the view axis, so the kernel's glass
/// point is 4 cm from the quad's). `WINDSHIELD_TEST_DUMP=dir` writes the frames.
#[test]
fn convolution_glare_adds_the_same_streak_as_the_per_source_quad() {
    use bevy_windshield_diffraction::GlareMode;
    if !super::support::adapter_or_skip() {
        return;
    }
    let (w, h) = (320usize, 180usize);
    // Only the bulb (20 000 nits) glares: with every pixel glaring (the
    // default threshold 0) the road the headlight lights adds its own veil.
    // 1024² patches: a ±2.9° window, ±11 pixels here (256² spans ±3,
    // too few pixels for an axis).
    let per_source = Windshield { patch_resolution: 1024, ..Windshield::default() };
    let convolution =
        Windshield { glare_mode: GlareMode::Convolution, convolution_threshold_nits: 5000.0, ..per_source.clone() };
    // The lamp alone, at a night exposure (the night drive's ev100 2.5): the
    // bulb without its point light and no ambient light, so that both modes
    // see the same light (the bulb's disc) and no lit road fills the frame
    // around it. At Bevy's default exposure (147 times less) this glare is a
    // few 8-bit steps, too little to compare.
    use bevy_windshield_diffraction::test_utils::render_headlight_scene;
    let lamp_at_night = |world: &mut bevy::prelude::World| {
        use bevy::prelude::{Camera3d, Entity, PointLight, With};
        let lights: Vec<Entity> = world.query_filtered::<Entity, With<PointLight>>().iter(world).collect();
        for l in lights {
            world.entity_mut(l).remove::<PointLight>();
        }
        let cams: Vec<Entity> = world.query_filtered::<Entity, With<Camera3d>>().iter(world).collect();
        for c in cams {
            world.entity_mut(c).insert(bevy::camera::Exposure { ev100: 2.5 });
        }
        world.insert_resource(bevy::light::GlobalAmbientLight { brightness: 0.0, ..Default::default() });
    };
    let conv = render_headlight_scene(Some(convolution), w as u32, h as u32, None, lamp_at_night).unwrap();
    // The per-source glare from the light the bulb's disc sends (the scene's
    // point light is far stronger than its emissive sphere): E = L·πR²/d²,
    // and the per-source glare takes E = I/(4πd²), so I = 4π²R²L.
    use bevy_windshield_diffraction::GlareSource;
    use bevy_windshield_diffraction::test_utils::{HEADLIGHT_NITS, HEADLIGHT_RADIUS_M};
    let [r_nits, g_nits, b_nits] = HEADLIGHT_NITS;
    let luminance = 0.2126 * r_nits + 0.7152 * g_nits + 0.0722 * b_nits;
    let disc_lm = 4.0 * std::f32::consts::PI.powi(2) * HEADLIGHT_RADIUS_M.powi(2) * luminance;
    let marker = GlareSource { intensity_lm: Some(disc_lm), ..GlareSource::default() };
    let quad =
        render_headlight_scene(Some(per_source.clone()), w as u32, h as u32, Some(marker), lamp_at_night).unwrap();
    let off = render_headlight_scene(None, w as u32, h as u32, None, lamp_at_night).unwrap();
    let t = (22.5f64).to_radians().tan();
    let ndc_x = (HEADLIGHT_M.x as f64 / -HEADLIGHT_M.z as f64) / (t * w as f64 / h as f64);
    let ndc_y = (HEADLIGHT_M.y as f64 / -HEADLIGHT_M.z as f64) / t;
    let c = (((1.0 + ndc_x) / 2.0 * w as f64) as usize, ((1.0 - ndc_y) / 2.0 * h as f64) as usize);
    let r = 16;
    let near = |f: &[u8]| luminance_in(f, w, c.0 - r, c.1 - r, c.0 + r, c.1 + r);
    eprintln!(
        "around the headlight: off {:.0}, per source {:.0}, convolution {:.0}",
        near(&off),
        near(&quad),
        near(&conv)
    );
    assert!(near(&conv) > 1.05 * near(&off), "convolution glare adds light: {} vs {}", near(&conv), near(&off));
    for (i, (a, b)) in conv.chunks_exact(4).zip(off.chunks_exact(4)).enumerate() {
        let (la, lb) = (a[0] as u32 + a[1] as u32 + a[2] as u32, b[0] as u32 + b[1] as u32 + b[2] as u32);
        assert!(la + 3 >= lb, "pixel {i} darkened by the glare: {a:?} vs {b:?}");
    }
    if let Some(dir) = std::env::var_os("WINDSHIELD_TEST_DUMP") {
        for (name, f) in [("conv", &conv), ("quad", &quad), ("off", &off)] {
            let mut ppm = format!("P6 {w} {h} 255\n").into_bytes();
            f.chunks_exact(4).for_each(|p| ppm.extend_from_slice(&p[..3]));
            std::fs::write(std::path::Path::new(&dir).join(format!("{name}.ppm")), ppm).unwrap();
        }
    }
    let (axis_conv, added_conv) = added_light_axis(&conv, &off, w, c, r);
    let (axis_quad, added_quad) = added_light_axis(&quad, &off, w, c, r);
    let diff = ((axis_conv - axis_quad).rem_euclid(std::f64::consts::PI))
        .min(std::f64::consts::PI - (axis_conv - axis_quad).rem_euclid(std::f64::consts::PI));
    eprintln!(
        "streak axis: per source {:.1}°, convolution {:.1}°; added luma {added_quad:.0} vs {added_conv:.0}",
        axis_quad.to_degrees(),
        axis_conv.to_degrees()
    );
    assert!(diff.to_degrees() < 15.0, "streaks differ by {:.1}°", diff.to_degrees());
    // The same light either way, to within what the two paths sample
    // differently (measured: the convolution adds 0.87× the per-source
    // glare's luma: the kernel's splat onto the frame's grid and the
    // trilinear atlas texture sample the PSF differently).
    // Both perpendicular, on screen, to the residue streaks where the light
    // crosses the glass: arcs about the driver's wiper pivot (the only blade
    // reaching the view axis, 0.49 m out), projected to the screen.
    let expected = residue_streak_normal_on_screen(&per_source, w, h);
    let off_by = |a: f64| {
        let d = (a - expected).rem_euclid(std::f64::consts::PI);
        d.min(std::f64::consts::PI - d).to_degrees()
    };
    eprintln!("perpendicular to the residue on screen: {:.1}°", expected.to_degrees());
    assert!(off_by(axis_quad) < 15.0, "per-source streak {:.1}° off the residue's normal", off_by(axis_quad));
    assert!(off_by(axis_conv) < 15.0, "convolution streak {:.1}° off the residue's normal", off_by(axis_conv));
    let ratio = added_conv / added_quad;
    assert!((0.5..2.5).contains(&ratio), "added light differs {ratio:.2}x between the modes");
}

/// The screen direction (radians, x right, y down, modulo π) perpendicular
/// to the projected residue streak at the view axis's glass point: the arc
/// about the nearest wiper pivot, its tangent carried through
/// `WindshieldGlass::glass_point_in_view` and the 45° camera.
fn residue_streak_normal_on_screen(settings: &Windshield, w: usize, h: usize) -> f64 {
    use bevy::prelude::*;
    use bevy_windshield_diffraction::{WindshieldDiffractionPlugin, WindshieldGlass, WindshieldResidue};
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()))
        .init_asset::<Image>()
        .add_plugins(WindshieldDiffractionPlugin);
    let cam = app.world_mut().spawn((settings.clone(), GlobalTransform::IDENTITY, Projection::default())).id();
    app.update();
    let residue = app.world().get::<WindshieldResidue>(cam).expect("a windshield residue");
    let glass = app.world().get::<WindshieldGlass>(cam).expect("a windshield glass");
    let uv = settings.eye_on_glass_m;
    let pivot = residue.wiper_pivots_m().min_by(|a, b| a.distance(uv).total_cmp(&b.distance(uv))).unwrap();
    let radial = (uv - pivot).normalize();
    let tangent = Vec2::new(-radial.y, radial.x);
    let t = (22.5f32).to_radians().tan();
    let aspect = w as f32 / h as f32;
    let screen = |p: Vec3| {
        let ndc = Vec2::new(p.x / -p.z / (t * aspect), p.y / -p.z / t);
        Vec2::new((1.0 + ndc.x) / 2.0 * w as f32, (1.0 - ndc.y) / 2.0 * h as f32)
    };
    let s = screen(glass.glass_point_in_view(uv + 0.01 * tangent)) - screen(glass.glass_point_in_view(uv));
    (s.x as f64).atan2(-s.y as f64)
}
