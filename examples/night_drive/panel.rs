//! The control panel (bevy_egui) and keyboard shortcuts: every effect,
//! quality and traffic setting changes the image live, and the numbers show
//! what the glare costs this frame.

use crate::scene::{DriveConfig, DriverCamera};
use bevy::diagnostic::{DiagnosticPath, DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui, input::egui_wants_any_keyboard_input};
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::{GpuPsfSupport, WindshieldDisabled, stats};

pub struct PanelPlugin;

impl Plugin for PanelPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(PanelState { visible: true, intermittent_pause_s: 4.0 })
            .add_plugins(FrameTimeDiagnosticsPlugin::default())
            .add_systems(EguiPrimaryContextPass, (panel, crate::mirror::show_mirror))
            .add_systems(Update, shortcuts.run_if(not(egui_wants_any_keyboard_input)));
    }
}

#[derive(Resource)]
pub struct PanelState {
    visible: bool,
    intermittent_pause_s: f32,
}

const KEYS: &[(&str, &str)] = &[
    ("W", "next wiper mode"),
    ("G", "glare on/off"),
    ("F", "Fraunhofer / Fresnel"),
    ("C", "per-source / convolution glare"),
    ("R", "refraction on/off"),
    ("1 2 3", "interactive / balanced / reference"),
    ("P", "pause traffic"),
    ("Up / Down", "own speed ±2 m/s"),
    ("H", "hide / show this panel"),
];

fn next_mode(m: WiperMode, pause_s: f32) -> WiperMode {
    match m {
        WiperMode::Off => WiperMode::Intermittent(pause_s),
        WiperMode::Intermittent(_) => WiperMode::Low,
        WiperMode::Low => WiperMode::High,
        WiperMode::High => WiperMode::Off,
    }
}

/// A preset's quality with this windshield's scene-specific fields kept.
fn with_preset(w: &Windshield, preset: Windshield) -> Windshield {
    Windshield {
        seed: w.seed,
        glare: w.glare,
        glare_mode: w.glare_mode,
        wetness: w.wetness,
        residue: w.residue,
        ..preset
    }
}

fn set_wipers(wipers: &mut Query<&mut Wiper>, mode: WiperMode) {
    for mut w in wipers.iter_mut() {
        if w.mode != mode {
            w.mode = mode;
        }
    }
}

fn shortcuts(
    keys: Res<ButtonInput<KeyCode>>,
    mut state: ResMut<PanelState>,
    mut shield: Single<&mut Windshield, With<DriverCamera>>,
    mut wipers: Query<&mut Wiper>,
    mut config: ResMut<DriveConfig>,
) {
    let mut w = shield.clone();
    if keys.just_pressed(KeyCode::KeyW) {
        let now = wipers.iter().next().map(|w| w.mode).unwrap_or_default();
        set_wipers(&mut wipers, next_mode(now, state.intermittent_pause_s));
    }
    if keys.just_pressed(KeyCode::KeyG) {
        w.glare = !w.glare;
    }
    if keys.just_pressed(KeyCode::KeyF) {
        w.method = match w.method {
            GlareMethod::Fraunhofer => GlareMethod::Fresnel,
            GlareMethod::Fresnel => GlareMethod::Fraunhofer,
        };
    }
    if keys.just_pressed(KeyCode::KeyR) {
        w.refraction = !w.refraction;
    }
    if keys.just_pressed(KeyCode::KeyC) {
        w.glare_mode = match w.glare_mode {
            GlareMode::PerSource => GlareMode::Convolution,
            GlareMode::Convolution => GlareMode::PerSource,
        };
    }
    for (key, preset) in [
        (KeyCode::Digit1, Windshield::INTERACTIVE),
        (KeyCode::Digit2, Windshield::BALANCED),
        (KeyCode::Digit3, Windshield::REFERENCE),
    ] {
        if keys.just_pressed(key) {
            w = with_preset(&w, preset);
        }
    }
    if keys.just_pressed(KeyCode::KeyP) {
        config.traffic_paused = !config.traffic_paused;
    }
    if keys.just_pressed(KeyCode::ArrowUp) {
        config.ego_speed_mps = (config.ego_speed_mps + 2.0).min(40.0);
    }
    if keys.just_pressed(KeyCode::ArrowDown) {
        config.ego_speed_mps = (config.ego_speed_mps - 2.0).max(0.0);
    }
    if keys.just_pressed(KeyCode::KeyH) {
        state.visible = !state.visible;
    }
    if w != **shield {
        **shield = w;
    }
}

fn smoothed(store: &DiagnosticsStore, path: &DiagnosticPath) -> f64 {
    store.get(path).and_then(|d| d.smoothed()).unwrap_or(0.0)
}

#[allow(clippy::too_many_arguments)]
fn panel(
    mut contexts: EguiContexts,
    mut state: ResMut<PanelState>,
    mut shield: Single<(&mut Windshield, Option<&VisibleGlare>, Option<&WindshieldDisabled>), With<DriverCamera>>,
    mut wipers: Query<&mut Wiper>,
    mut config: ResMut<DriveConfig>,
    store: Res<DiagnosticsStore>,
    gpu: Option<Res<GpuPsfSupport>>,
) -> Result {
    if !state.visible {
        return Ok(());
    }
    let ctx = contexts.ctx_mut()?;
    let (shield, glare, disabled) = &mut *shield;
    let mut w = shield.clone();
    let mut c = config.clone();
    let mut mode = wipers.iter().next().map(|w| w.mode).unwrap_or_default();
    let mode_before = mode;
    egui::Window::new("Windshield diffraction").default_width(290.0).show(ctx, |ui| {
        ui.heading("Wipers");
        ui.horizontal(|ui| {
            ui.radio_value(&mut mode, WiperMode::Off, "off");
            let pause = state.intermittent_pause_s;
            if ui.radio(matches!(mode, WiperMode::Intermittent(_)), "interval").clicked() {
                mode = WiperMode::Intermittent(pause);
            }
            ui.radio_value(&mut mode, WiperMode::Low, "low");
            ui.radio_value(&mut mode, WiperMode::High, "high");
        });
        if ui.add(egui::Slider::new(&mut state.intermittent_pause_s, 1.0..=30.0).text("interval pause, s")).changed()
            && let WiperMode::Intermittent(_) = mode
        {
            mode = WiperMode::Intermittent(state.intermittent_pause_s);
        }
        ui.add(egui::Slider::new(&mut w.wetness, 0.0..=1.0).text("glass wetness (residue per pass)"));

        ui.separator();
        ui.heading("Effects");
        ui.checkbox(&mut w.glare, "diffraction glare (G)");
        ui.horizontal(|ui| {
            ui.label("method (F):");
            ui.radio_value(&mut w.method, GlareMethod::Fraunhofer, "Fraunhofer");
            ui.radio_value(&mut w.method, GlareMethod::Fresnel, "Fresnel (field on a plane at d)");
        });
        ui.checkbox(&mut w.refraction, "glass refraction and foreshortening (R)");
        ui.add(egui::Slider::new(&mut w.spectral_samples, 1..=64).text("wavelengths"));
        ui.horizontal(|ui| {
            ui.label("PSFs on:");
            ui.radio_value(&mut w.psf_compute, PsfCompute::Auto, "auto");
            ui.radio_value(&mut w.psf_compute, PsfCompute::Cpu, "CPU");
            ui.radio_value(&mut w.psf_compute, PsfCompute::Gpu, "GPU");
        });
        ui.horizontal(|ui| {
            ui.label("glare mode (C):");
            ui.radio_value(&mut w.glare_mode, GlareMode::PerSource, "per source");
            ui.radio_value(&mut w.glare_mode, GlareMode::Convolution, "convolution (GPU)");
        });

        ui.separator();
        ui.heading("Quality");
        ui.horizontal(|ui| {
            for (name, preset) in [
                ("interactive (1)", Windshield::INTERACTIVE),
                ("balanced (2)", Windshield::BALANCED),
                ("reference (3)", Windshield::REFERENCE),
            ] {
                if ui.button(name).clicked() {
                    w = with_preset(&w, preset);
                }
            }
        });
        egui::ComboBox::from_label("patch samples per side")
            .selected_text(format!("{0}²", w.patch_resolution))
            .show_ui(ui, |ui| {
                for n in [64u32, 128, 256, 512, 1024, 2048] {
                    ui.selectable_value(&mut w.patch_resolution, n, format!("{n}²"));
                }
            });

        ui.separator();
        ui.heading("Drive");
        ui.add(egui::Slider::new(&mut c.ego_speed_mps, 0.0..=40.0).text("own speed, m/s (Up/Down)"));
        ui.add(egui::Slider::new(&mut c.traffic_speed_scale, 0.0..=3.0).text("traffic speed ×"));
        ui.checkbox(&mut c.traffic_paused, "pause traffic (P)");
        ui.checkbox(&mut c.wet_road, "wet road");
        let mut fov_deg = c.fov_rad.to_degrees();
        if ui.add(egui::Slider::new(&mut fov_deg, 30.0..=90.0).text("vertical field of view, °")).changed() {
            c.fov_rad = fov_deg.to_radians();
        }

        ui.separator();
        ui.heading("This frame");
        let frame_ms = smoothed(&store, &FrameTimeDiagnosticsPlugin::FRAME_TIME);
        ui.label(format!("frame time: {frame_ms:.1} ms"));
        ui.label(format!(
            "the plugin's CPU time: {:.2} ms per frame (systems and PSF jobs)",
            1e3 * smoothed(&store, &stats::CPU_TIME)
        ));
        ui.label(format!(
            "GPU: {:.1} readbacks, {:.0} KiB uploaded, {:.1} dispatches per frame",
            smoothed(&store, &stats::GPU_READBACKS),
            smoothed(&store, &stats::GPU_UPLOAD_BYTES) / 1024.0,
            smoothed(&store, &stats::GPU_DISPATCHES)
        ));
        ui.label(format!(
            "glare PSFs: {:.2} ms of CPU time per frame ({:.2} ms from start to result)",
            1e3 * smoothed(&store, &stats::PSF_CPU_TIME),
            1e3 * smoothed(&store, &stats::PSF_WALL_TIME)
        ));
        ui.label(format!(
            "PSF transforms on the GPU: {:.1} per frame{}",
            smoothed(&store, &stats::PSFS_ON_GPU),
            match &gpu {
                Some(g) if g.missing.is_some() => " (the GPU cannot: see the log)".to_string(),
                Some(g) => format!(" ({}{})", g.adapter, if g.software { ", software" } else { "" }),
                None => " (no render device)".to_string(),
            }
        ));
        ui.label(format!(
            "glare PSFs, GPU: {:.2} ms per frame, of which FFT {:.2} ms (timestamp queries)",
            1e3 * smoothed(&store, &stats::PSF_GPU_TIME),
            1e3 * smoothed(&store, &stats::PSF_GPU_FFT_TIME)
        ));
        ui.label(format!(
            "PSFs started / finished per frame: {:.1} / {:.1}",
            smoothed(&store, &stats::PSFS_STARTED),
            smoothed(&store, &stats::PSFS_COMPLETED)
        ));
        let shown = glare.map(|g| g.sources.iter().filter(|s| s.psf.is_some()).count()).unwrap_or(0);
        ui.label(format!(
            "sources in view: {:.0} ({shown} with glare), culled: {:.0}",
            smoothed(&store, &stats::SOURCES_VISIBLE),
            smoothed(&store, &stats::SOURCES_CULLED)
        ));
        ui.label(format!("mask texels written: {:.0} per frame", smoothed(&store, &stats::MASK_TEXELS_WRITTEN)));
        if let Some(reason) = disabled {
            ui.colored_label(egui::Color32::LIGHT_RED, format!("windshield disabled: {}", reason.0));
        }

        ui.collapsing("Keys", |ui| {
            for (key, what) in KEYS {
                ui.label(format!("{key}: {what}"));
            }
        });
    });
    if mode != mode_before {
        set_wipers(&mut wipers, mode);
    }
    if w != **shield {
        **shield = w;
    }
    if c != *config {
        *config = c;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The shortcuts change the components the plugin reads (the plugin's
    //! own tests show that changed components change the glare).

    use super::*;
    use crate::Args;
    use clap::Parser;

    #[test]
    fn shortcuts_switch_glare_method_presets_wipers_and_traffic() {
        let mut app = App::new();
        let args = Args::parse_from(["night_drive"]);
        app.insert_resource(PanelState { visible: true, intermittent_pause_s: 4.0 })
            .insert_resource(DriveConfig::new(&args))
            .init_resource::<ButtonInput<KeyCode>>()
            .add_systems(Update, shortcuts);
        let camera = app.world_mut().spawn((DriverCamera, args.windshield())).id();
        app.world_mut().spawn(Wiper::driver(camera).with_mode(WiperMode::Low));
        let press = |app: &mut App, key: KeyCode| {
            let mut keys = app.world_mut().resource_mut::<ButtonInput<KeyCode>>();
            keys.release_all();
            keys.clear();
            keys.press(key);
            app.update();
        };
        let shield = |app: &App| app.world().get::<Windshield>(camera).unwrap().clone();
        assert!(shield(&app).glare);
        press(&mut app, KeyCode::KeyG);
        assert!(!shield(&app).glare, "G turns the glare off");
        press(&mut app, KeyCode::KeyF);
        assert_eq!(shield(&app).method, GlareMethod::Fresnel, "F switches to Fresnel");
        press(&mut app, KeyCode::KeyC);
        assert_eq!(shield(&app).glare_mode, GlareMode::Convolution, "C switches to the convolution");
        press(&mut app, KeyCode::Digit3);
        let w = shield(&app);
        assert_eq!((w.patch_resolution, w.spectral_samples), (512, 16), "3 is the reference preset");
        assert!(w.focused_observer, "the focused observer");
        assert!(!w.glare && w.seed == args.seed, "a preset keeps the scene's own fields");
        assert_eq!(w.glare_mode, GlareMode::Convolution, "and the glare mode");
        press(&mut app, KeyCode::KeyW);
        let mode = app.world_mut().query::<&Wiper>().single(app.world()).unwrap().mode;
        assert_eq!(mode, WiperMode::High, "W steps low → high");
        press(&mut app, KeyCode::KeyP);
        assert!(app.world().resource::<DriveConfig>().traffic_paused, "P pauses the traffic");
    }
}
