//! The glare's shape and colour through the plugin: no window edge, the
//! eye's CIE 146 glare, sources in their own colour and white, the
//! driver-assistance camera's preset.

use super::*;

/// The azimuthal mean of a drawn PSF (the centre sample, the core, left
/// out) at each whole radius in samples.
fn azimuthal_profile(psf: &bevy_windshield_diffraction::GlarePsf) -> Vec<f64> {
    let (n, c) = (psf.n, (psf.n / 2) as f64);
    let (mut sum, mut count) = (vec![0.0f64; n], vec![0usize; n]);
    for (k, v) in psf.intensity.iter().enumerate() {
        let r = ((k / n) as f64 - c).hypot((k % n) as f64 - c).round() as usize;
        if r > 0 && r < n {
            sum[r] += *v as f64;
            count[r] += 1;
        }
    }
    sum.iter().zip(&count).map(|(s, c)| if *c > 0 { s / *c as f64 } else { 0.0 }).collect()
}

/// The default glare is drawn without a window's edge: its PSF reaches 6.4°
/// on the glass (stretched along the plane of incidence on screen), its
/// azimuthal profile falls smoothly to the reach (averaged over 8 radii, as
/// a coherent point source's PSF speckles from sample to sample: no step
/// between neighbouring averages larger than three times their neighbours'
/// change), and at the reach the residue's light has fallen to nothing
/// visible (below 10⁻⁵ of its level at 0.2°), not because a taper cut it;
/// the single-window PSF of before, tapered, ended ±0.72° out.
#[test]
fn the_default_glare_has_no_window_edge() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    app.update();
    let found = bevy_windshield_diffraction::psf_towards(app.world(), cam, Vec3::new(0.0, 0.0, -1.0), default())
        .expect("the view axis crosses the glass")
        .unwrap();
    let psf = &found.psf;
    assert!(!psf.edge_taper && psf.core_half_width == 0, "a multi-scale PSF, drawn as it is");
    let reach_on_glass = psf.n as f64 / 2.0 * psf.angular_pitch_rad * found.incidence_rad.cos() as f64;
    assert!((reach_on_glass.to_degrees() - 6.4).abs() < 0.01, "reach {:.3}°", reach_on_glass.to_degrees());
    let p = azimuthal_profile(psf);
    let last = psf.n / 2;
    let means: Vec<f64> = (0..last / 8).map(|b| p[8 * b..8 * b + 8].iter().sum::<f64>() / 8.0).collect();
    for b in 1..means.len() - 2 {
        let step = (means[b] - means[b + 1]).abs();
        let neighbours = (means[b - 1] - means[b]).abs().max((means[b + 1] - means[b + 2]).abs());
        assert!(step <= 3.0 * neighbours, "a step after radius {}: {step:.3e} vs {neighbours:.3e}", 8 * b + 8);
    }
    let at_02 = (0.2f64.to_radians() / psf.angular_pitch_rad).round() as usize;
    eprintln!("drawn glare at the reach {:.2e} of its level at 0.2°", means[means.len() - 1] / p[at_02]);
    assert!(
        means[means.len() - 1] < 1e-5 * p[at_02],
        "at the reach the light is gone: {:.3e} vs {:.3e}",
        means[means.len() - 1],
        p[at_02]
    );
}

/// The eye's own glare (CIE 146) added on the grid: from 0.1° out the
/// drawn glare gains the CIE function × the light that passes, and the core
/// gives up what it gains.
#[test]
fn the_eye_glare_adds_the_cie_146_function() {
    use bevy_windshield_diffraction::EyeGlare;
    let mut app = app();
    let plain = camera(&mut app, Windshield { refraction: false, ..Windshield::default() });
    let eye =
        camera(&mut app, Windshield { refraction: false, eye_glare: Some(EyeGlare::YOUNG), ..Windshield::default() });
    app.update();
    let get =
        |cam| bevy_windshield_diffraction::psf_towards(app.world(), cam, Vec3::NEG_Z, default()).unwrap().unwrap().psf;
    let (a, b) = (get(plain), get(eye));
    assert_eq!((a.n, a.angular_pitch_rad), (b.n, b.angular_pitch_rad));
    let (n, c) = (a.n, a.n / 2);
    // Back to sr⁻¹ of the incident light: intensity × passed / solid angle.
    let sr = |p: &bevy_windshield_diffraction::GlarePsf, k: usize| {
        p.intensity[k] as f64 * p.transmitted_fraction as f64 / p.angular_pitch_rad.powi(2)
    };
    let young = windshield_optics::straylight::Eye::YOUNG;
    for deg in [0.5f64, 1.0, 2.0, 4.0] {
        let k = c * n + c + (deg.to_radians() / a.angular_pitch_rad).round() as usize;
        let theta = ((k % n) - c) as f64 * a.angular_pitch_rad;
        let added = sr(&b, k) - sr(&a, k);
        let want = young.psf_sr(theta.to_degrees()).unwrap() * a.transmitted_fraction as f64;
        assert!((added / want - 1.0).abs() < 0.01, "{deg}°: added {added:.4e} sr⁻¹, CIE 146 × passed {want:.4e}");
    }
}

/// A coloured source glares in its own colour: red, amber and green lights
/// (and a red emissive bulb, with no light) tint their glare instances
/// with their linear RGB, scaled to unit luminance, so the glare's
/// chromaticity is the source's and its brightness the light's; a white
/// light stays white.
#[test]
fn coloured_sources_glare_in_their_own_colour() {
    use bevy::pbr::StandardMaterial;
    use bevy_windshield_diffraction::GlareInstances;
    let mut app = app();
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    let cam = camera(&mut app, Windshield::default());
    let colours = [Color::srgb(1.0, 0.0, 0.0), Color::srgb(1.0, 0.5, 0.0), Color::srgb(0.0, 1.0, 0.2), Color::WHITE];
    let lights: Vec<(Entity, LinearRgba)> = colours
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let at = Vec3::new(-3.0 + 2.0 * i as f32, -0.5, -30.0);
            let e = app
                .world_mut()
                .spawn((PointLight { intensity: 1e5, color: *c, ..default() }, GlobalTransform::from_translation(at)))
                .id();
            (e, LinearRgba::from(*c))
        })
        .collect();
    let red = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial { emissive: LinearRgba::rgb(5000.0, 0.0, 0.0), ..default() });
    let bulb = app.world_mut().resource_mut::<Assets<Mesh>>().add(Sphere::new(0.1));
    let tail = app
        .world_mut()
        .spawn((Mesh3d(bulb), MeshMaterial3d(red), GlobalTransform::from_translation(Vec3::new(0.0, -1.0, -20.0))))
        .id();
    settle(&mut app, cam);
    app.update();
    let xy = |c: [f32; 3]| {
        // Linear Rec.709 to CIE XYZ (IEC 61966-2-1), then chromaticity.
        let [r, g, b] = c.map(|v| v as f64);
        let (x, y, z) = (
            0.4124 * r + 0.3576 * g + 0.1805 * b,
            0.2126 * r + 0.7152 * g + 0.0722 * b,
            0.0193 * r + 0.1192 * g + 0.9505 * b,
        );
        (x / (x + y + z), y / (x + y + z))
    };
    let glare = app.world().get::<GlareInstances>(cam).expect("instances on the camera");
    let colour_of = |source: Entity| {
        let s = glare.sources.iter().find(|s| s.source == source).expect("an instance for every source");
        s.color.to_array()
    };
    for (source, want) in lights.iter().map(|(e, c)| (*e, [c.red, c.green, c.blue])).chain([(tail, [1.0, 0.0, 0.0])]) {
        let colour = colour_of(source);
        let luminance = 0.2126 * colour[0] + 0.7152 * colour[1] + 0.0722 * colour[2];
        assert!((luminance - 1.0).abs() < 1e-4, "the colour carries no brightness: luminance {luminance}");
        let (got, want_xy) = (xy(colour), xy(want));
        assert!(
            (got.0 - want_xy.0).abs() < 0.02 && (got.1 - want_xy.1).abs() < 0.02,
            "glare chromaticity {got:?}, the source's {want_xy:?}"
        );
    }
}

/// White sources still glare in their spectrum's colour where the PSFs are
/// spectral: a halogen lamp (CIE illuminant A, 2856 K) warmer than a white
/// LED, both with the same white light colour.
#[test]
fn a_white_led_and_a_halogen_lamp_glare_in_different_whites() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::BALANCED);
    let source = |app: &mut App, x: f32, spectrum: SourceSpectrumKind| {
        let at = GlobalTransform::from_translation(Vec3::new(x, -0.5, -30.0));
        app.world_mut()
            .spawn((PointLight { intensity: 1e5, ..default() }, GlareSource { spectrum, ..default() }, at))
            .id()
    };
    let halogen = source(&mut app, -2.0, SourceSpectrumKind::Halogen);
    let led = source(&mut app, 2.0, SourceSpectrumKind::Led);
    settle(&mut app, cam);
    let glare = app.world().get::<VisibleGlare>(cam).unwrap();
    let x_of = |e: Entity| {
        let psf = glare.sources.iter().find(|s| s.entity == e).and_then(|s| s.psf.clone()).expect("a PSF");
        let rgb = psf.rgb.as_ref().expect("a spectral PSF has colour");
        let sum = rgb.iter().fold([0.0f64; 3], |a, c| [a[0] + c[0] as f64, a[1] + c[1] as f64, a[2] + c[2] as f64]);
        // Linear Rec.709 to CIE x (IEC 61966-2-1).
        let [r, g, b] = sum;
        let (x, y, z) = (
            0.4124 * r + 0.3576 * g + 0.1805 * b,
            0.2126 * r + 0.7152 * g + 0.0722 * b,
            0.0193 * r + 0.1192 * g + 0.9505 * b,
        );
        x / (x + y + z)
    };
    let (x_halogen, x_led) = (x_of(halogen), x_of(led));
    eprintln!("CIE x of the glare: halogen {x_halogen:.4}, LED {x_led:.4}");
    // Illuminant A's x is 0.4476, a phosphor-white LED's about 0.33.
    assert!(x_halogen > x_led + 0.05, "halogen {x_halogen:.4} is not warmer than the LED's {x_led:.4}");
}

/// The camera preset works as a preset: a 3 mm pupil 5 cm behind the
/// glass, its aperture's diffraction drawn, each angle from the glass its
/// light leaves; a source ahead gets a multi-scale PSF with more light in
/// its glare than the eye's default (the aperture's Airy pattern is in it).
#[test]
fn the_adas_camera_preset_makes_its_glare() {
    let mut app = app();
    let camera_cam = camera(&mut app, Windshield::ADAS_CAMERA);
    let eye_cam = camera(&mut app, Windshield::default());
    light(&mut app, Vec3::new(0.0, -0.5, -30.0));
    settle(&mut app, camera_cam);
    settle(&mut app, eye_cam);
    let glare_share = |cam: Entity| {
        let glare = app.world().get::<VisibleGlare>(cam).unwrap();
        let psf = glare.sources[0].psf.as_ref().expect("a PSF");
        assert!(!psf.edge_taper && psf.intensity.iter().all(|v| v.is_finite()));
        1.0 - psf.intensity[(psf.n / 2) * psf.n + psf.n / 2] as f64
    };
    let (camera_glare, eye_glare) = (glare_share(camera_cam), glare_share(eye_cam));
    assert!(camera_glare > eye_glare, "aperture diffraction drawn: {camera_glare} vs {eye_glare}");
}
