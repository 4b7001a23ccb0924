//! Night drive: a road at night seen from the driver's seat, through a
//! wiper-streaked windshield, with oncoming traffic whose headlights
//! diffract into streaks perpendicular to the wiper arcs.
//!
//! In a window, with a control panel:
//! `cargo run --release --example night_drive`
//!
//! Headless (any Vulkan adapter, Mesa's lavapipe included), PNG frames and
//! a JSON summary, reproducible for a seed (fixed time step, PSFs waited
//! for within each frame):
//! `cargo run --release --example night_drive -- --headless --frames 30 --out frames [--size 1280x720] [--seed 7] [--compare]`

mod cockpit;
mod headless;
mod mirror;
mod panel;
mod run_list;
mod scene;
mod signals;
mod traffic;

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_windshield_diffraction::prelude::*;
use clap::{Parser, ValueEnum};
use std::path::PathBuf;

/// Quality presets of `Windshield` (docs/ACCURACY.md).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// Far field, multi-scale to 6.4°, 256², monochrome (`Windshield::default()`).
    Interactive,
    /// The same, 8 wavelengths.
    Balanced,
    /// The focused observer, 512², 16 wavelengths.
    Reference,
}

impl Quality {
    pub fn windshield(self) -> Windshield {
        match self {
            Self::Interactive => Windshield::INTERACTIVE,
            Self::Balanced => Windshield::BALANCED,
            Self::Reference => Windshield::REFERENCE,
        }
    }
}

/// PSF method override.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    Fraunhofer,
    Fresnel,
}

/// Where the PSFs are computed.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ComputeArg {
    /// The GPU on a hardware adapter, the CPU on a software one.
    Auto,
    Cpu,
    /// The GPU wherever its capability check passes (lavapipe included).
    Gpu,
}

#[derive(Parser, Debug, Clone)]
#[command(about = "A night drive through a wiper-streaked windshield")]
pub struct Args {
    /// Render without a window and write PNG frames and summary.json.
    #[arg(long)]
    pub headless: bool,
    /// Frames to render headless (1-10000).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub frames: u32,
    /// Output folder for headless frames.
    #[arg(long, default_value = "night_drive_frames")]
    pub out: PathBuf,
    /// Frame size WxH, pixels (each 16-8192).
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: UVec2,
    /// Seed of the traffic and the windshield's residue.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Headless: write each frame with glare off and on side by side.
    #[arg(long)]
    pub compare: bool,
    /// Quality preset (the default is `Windshield::default()`'s).
    #[arg(long, value_enum, default_value_t = Quality::Interactive)]
    pub quality: Quality,
    /// PSF method (default: the preset's).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Wavelengths (1-64; default: the preset's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub spectral: Option<u32>,
    /// Patch samples per side (power of two, 64-2048; default: the preset's).
    #[arg(long)]
    pub patch: Option<u32>,
    /// Where the PSFs are computed (default: the preset's, auto).
    #[arg(long, value_enum)]
    pub psf_compute: Option<ComputeArg>,
    /// How far a source's point on the glass may move before its PSF is
    /// recomputed, pupil diameters (0-4; default: the preset's, 0.25).
    #[arg(long)]
    pub glass_tolerance_pupils: Option<f32>,
    /// No glare (the wipers still run).
    #[arg(long)]
    pub no_glare: bool,
    /// No rear-view mirror (its camera renders the scene a second time).
    #[arg(long)]
    pub no_mirror: bool,
    /// Convolve the whole frame with the view centre's PSF on the GPU
    /// (`GlareMode::Convolution`) instead of drawing each source's own.
    #[arg(long)]
    pub convolution: bool,
    /// Wiper switch at start.
    #[arg(long, value_enum, default_value_t = WiperArg::Low)]
    pub wipers: WiperArg,
    /// Seconds of driving simulated before the first headless frame.
    #[arg(long, default_value_t = 0.0)]
    pub start_s: f32,
    /// In a window: save a screenshot of the window (panel included) after
    /// `--screenshot-frame` frames, then quit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// The frame of `--screenshot`.
    #[arg(long, default_value_t = 120)]
    pub screenshot_frame: u32,
    /// Headless drives from a JSON run list (seeds, presets, wiper modes,
    /// start times; docs/BATCH.md) into `--out`, each item's frames
    /// depending on the item alone.
    #[arg(long)]
    pub run_list: Option<PathBuf>,
    /// With --run-list: this process's shard, INDEX/COUNT.
    #[arg(long)]
    pub shard: Option<String>,
    /// With --run-list: shards in the run, the index from
    /// JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm).
    #[arg(long)]
    pub shard_count: Option<usize>,
    /// Check a run-list folder (every item with its checksums) and write its index.json.
    #[arg(long)]
    pub verify: Option<PathBuf>,
}

/// Wiper switch positions on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WiperArg {
    Off,
    Intermittent,
    Low,
    High,
}

impl WiperArg {
    pub fn mode(self) -> WiperMode {
        match self {
            Self::Off => WiperMode::Off,
            Self::Intermittent => WiperMode::Intermittent(4.0),
            Self::Low => WiperMode::Low,
            Self::High => WiperMode::High,
        }
    }
}

pub fn parse_size(s: &str) -> Result<UVec2, String> {
    let (w, h) = bevy_windshield_diffraction::test_utils::parse_frame_size(s).map_err(|e| format!("--size {e}"))?;
    Ok(UVec2::new(w, h))
}

impl Args {
    /// The windshield these arguments ask for.
    pub fn windshield(&self) -> Windshield {
        let mut w = Windshield { seed: self.seed, ..self.quality.windshield() };
        match self.method {
            Some(MethodArg::Fraunhofer) => w.method = GlareMethod::Fraunhofer,
            Some(MethodArg::Fresnel) => w.method = GlareMethod::Fresnel,
            None => {}
        }
        if let Some(n) = self.spectral {
            w.spectral_samples = n;
        }
        if let Some(n) = self.patch {
            w.patch_resolution = n;
        }
        match self.psf_compute {
            Some(ComputeArg::Auto) => w.psf_compute = PsfCompute::Auto,
            Some(ComputeArg::Cpu) => w.psf_compute = PsfCompute::Cpu,
            Some(ComputeArg::Gpu) => w.psf_compute = PsfCompute::Gpu,
            None => {}
        }
        if let Some(t) = self.glass_tolerance_pupils {
            // Validated with the rest of the Windshield when it is spawned.
            w.glass_tolerance_pupils = t;
        }
        w.glare = !self.no_glare;
        if self.convolution {
            w.glare_mode = GlareMode::Convolution;
        }
        w
    }
}

/// The scene, traffic, cockpit and wipers (shared by both modes).
pub struct NightDrivePlugin {
    pub args: Args,
}

impl Plugin for NightDrivePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(scene::DriveConfig::new(&self.args))
            .insert_resource(ClearColor(Color::srgb(0.004, 0.005, 0.012)))
            .insert_resource(GlobalAmbientLight { brightness: 0.02, ..default() })
            .add_systems(
                Startup,
                (scene::spawn_world, traffic::spawn_traffic, signals::spawn_signal, cockpit::spawn_cockpit).chain(),
            )
            .add_systems(
                Update,
                (
                    (scene::apply_config, scene::drive, traffic::move_traffic, scene::recycle).chain(),
                    signals::brake_lights,
                    signals::cycle_signal,
                ),
            )
            .add_systems(
                PostUpdate,
                (
                    cockpit::build_cockpit.after(WindshieldSystems::Setup).before(WindshieldSystems::AnimateWipers),
                    cockpit::place_blades
                        .after(WindshieldSystems::AnimateWipers)
                        .before(bevy::camera::visibility::VisibilitySystems::CheckVisibility),
                ),
            );
        if !self.args.no_mirror {
            app.add_systems(Startup, mirror::spawn_mirror.after(scene::spawn_world));
        }
    }
}

/// `--verify` and `--run-list`: the batch modes (docs/BATCH.md), or None.
/// Errors carry the exit status: 2 for a bad list, shard or folder
/// (refused before anything renders), 1 for a failed render.
pub fn batch_main(args: &Args) -> Option<Result<String, (i32, String)>> {
    if let Some(dir) = &args.verify {
        return Some(run_list::verify(dir).map_err(|e| (2, e)));
    }
    let list = args.run_list.as_ref()?;
    let shard =
        windshield_optics::batch::Shard::resolve(args.shard.as_deref(), args.shard_count, |k| std::env::var(k).ok())
            .map_err(|e| e.to_string())
            .and_then(|s| run_list::load(list, args).map(|_| s));
    Some(match shard {
        Err(e) => Err((2, e)),
        Ok(shard) => run_list::run(args, list, &args.out, shard).map_err(|e| (1, e)),
    })
}

fn main() {
    let args = Args::parse();
    if let Err(e) = args.windshield().validate() {
        eprintln!("night_drive: {e}");
        std::process::exit(2);
    }
    if let Some(result) = batch_main(&args) {
        match result {
            Ok(summary) => println!("{summary}"),
            Err((code, e)) => {
                eprintln!("night_drive: {e}");
                std::process::exit(code);
            }
        }
        return;
    }
    if args.headless {
        match headless::run(&args) {
            Ok(summary) => println!("{summary}"),
            Err(e) => {
                eprintln!("night_drive: {e}");
                std::process::exit(1);
            }
        }
        return;
    }
    let screenshot = args.screenshot.clone().map(|path| (path, args.screenshot_frame));
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window { title: "Night drive — windshield diffraction".into(), ..default() }),
        ..default()
    }))
    .add_plugins((WindshieldDiffractionPlugin, bevy_egui::EguiPlugin::default()))
    .add_plugins(NightDrivePlugin { args })
    .add_plugins(panel::PanelPlugin);
    if let Some((path, frame)) = screenshot {
        app.add_systems(
            Update,
            move |mut commands: Commands, mut frames: Local<u32>, mut exit: MessageWriter<AppExit>| {
                *frames += 1;
                if *frames == frame {
                    commands.spawn(Screenshot::primary_window()).observe(save_to_disk(path.clone()));
                } else if *frames == frame + 30 {
                    exit.write(AppExit::Success);
                }
            },
        );
    }
    app.run();
}
