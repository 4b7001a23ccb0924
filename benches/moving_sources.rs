//! What the per-source glare costs when every source moves (a benchmark, not
//! a test): 16 oncoming lights that cross the glass every frame, so that
//! each needs a new PSF each frame, rendered headless on whatever Vulkan
//! adapter there is, with the PSF device set to the CPU and to the GPU, at
//! the interactive and balanced presets (multi-scale PSFs), the reference
//! and driver-assistance camera presets (the focused observer's), the
//! camera's on clean glass no blade has streaked, at the
//! interactive and balanced presets with a single window, and at the field
//! on a plane (a Fresnel single window, 1024², 64 wavelengths), each drawn
//! by the glare pass; and the balanced preset with the blade pair wiping,
//! so that the mask follows them every frame.
//!
//! Per frame it reports the median of `WindshieldStats::cpu_time_s` (all
//! the plugin's CPU time: systems in both worlds and PSF jobs, thread CPU
//! time), and the means of the GPU readbacks (over all frames, and over
//! the second half alone: a GPU multi-scale PSF reads its edge back only as
//! its source's first at a reach), bytes uploaded (the mean, the most in
//! one frame, and the frames over the GPU path's 64 KiB goal), compute
//! dispatches, PSFs finished (and of those on the GPU) and the GPU time of
//! the PSF passes where the adapter has timestamp queries, and the median
//! wall time of the whole frame (Bevy's systems and the GPU's work
//! included). PSFs are waited
//! for within each frame (`PsfScheduling::WithinFrame`), so every frame
//! pays for its 16 PSFs and a seed gives the same work on any machine.
//!
//! `cargo bench --bench moving_sources` (lavapipe runs the GPU's work on
//! the CPU: its counts mean what they say, its times do not). Options:
//! `FRAMES=N` (default 20); `PINNED=1` makes rayon's global pool with each
//! worker on a CPU of its own (`windshield_optics::threads::pin_global_pool`);
//! `ONLY=text` runs only the rows whose
//! `preset/device/wiping` (as in `balanced/Gpu/parked`) contains it,
//! for a profiler.

use bevy::camera::RenderTarget;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use std::time::Duration;

const SOURCES: usize = 16;
/// The lights sweep across the view at this speed, metres per frame, at
/// 25–40 m: their directions turn by 10–40 mrad a frame, their glass points
/// move by centimetres, far beyond the quarter pupil that keeps a PSF.
const SWEEP_M_PER_FRAME: f32 = 0.6;

#[derive(Component)]
struct Mover {
    phase: f32,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Moves the lights: each slides sideways and wraps around the view.
fn sweep(mut lights: Query<(&mut Transform, &Mover)>, mut frame: Local<u32>) {
    *frame += 1;
    for (mut t, m) in &mut lights {
        let x = (m.phase + *frame as f32 * SWEEP_M_PER_FRAME).rem_euclid(16.0) - 8.0;
        t.translation.x = x;
    }
}

struct Row {
    name: &'static str,
    device: PsfCompute,
    wiping: bool,
    wall_ms: f64,
    cpu_ms: f64,
    psf_cpu_ms: f64,
    occlusion_ms: f64,
    readbacks: f64,
    late_readbacks: f64,
    upload_kib: f64,
    /// The most bytes one frame uploaded, KiB, and how many frames
    /// uploaded more than the GPU path's 64 KiB goal.
    most_upload_kib: f64,
    frames_over_64_kib: usize,
    dispatches: f64,
    psfs: f64,
    on_gpu: f64,
    gpu_ms: f64,
}

/// One row: `preset` with its PSFs on `device`, with
/// the blade pair wiping at low speed where `wiping` (else parked, as the
/// glass is left after rain).
fn run(name: &'static str, preset: Windshield, (device, wiping): (PsfCompute, bool), frames: usize) -> Row {
    let shield = Windshield { psf_compute: device, ..preset };
    let mut r = HeadlessRenderer::new(320, 180, move |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame)
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
            .add_systems(Update, sweep);
        let world = app.world_mut();
        for i in 0..SOURCES {
            let z = -25.0 - (i % 4) as f32 * 5.0;
            let y = -0.6 + (i / 4) as f32 * 0.5;
            world.spawn((
                PointLight { intensity: 2e5, ..default() },
                Transform::from_xyz(0.0, y, z),
                Mover { phase: i as f32 * 16.0 / SOURCES as f32 },
            ));
        }
        let camera = world.spawn((Camera3d::default(), RenderTarget::Image(target.into()), shield)).id();
        if wiping {
            world.spawn(Wiper { mode: WiperMode::Low, ..Wiper::driver(camera) });
            world.spawn(Wiper { mode: WiperMode::Low, ..Wiper::passenger(camera) });
        }
    });
    if let Err(e) = r.warm_up() {
        eprintln!("{name}: warm-up failed: {e}");
    }
    let (mut cpu, mut readbacks, mut upload, mut dispatches, mut psfs, mut on_gpu, mut gpu_s) =
        (Vec::new(), 0, 0, 0, 0, 0, 0.0);
    let mut late_readbacks = 0;
    let (mut most_upload, mut over_64_kib) = (0, 0);
    let mut wall = Vec::new();
    let (mut psf_cpu, mut occlusion) = (Vec::new(), Vec::new());
    for frame in 0..frames {
        let start = std::time::Instant::now();
        if let Err(e) = r.step() {
            eprintln!("{name}: {e}");
            break;
        }
        wall.push(start.elapsed().as_secs_f64());
        let world = r.world_mut();
        let Ok(s) = world.query::<&WindshieldStats>().single(world) else { continue };
        cpu.push(s.cpu_time_s as f64);
        psf_cpu.push(s.psf_cpu_time_s as f64);
        occlusion.push(s.occlusion_time_s as f64);
        readbacks += s.gpu_readbacks;
        if frame >= frames / 2 {
            late_readbacks += s.gpu_readbacks;
        }
        upload += s.gpu_upload_bytes;
        most_upload = most_upload.max(s.gpu_upload_bytes);
        over_64_kib += usize::from(s.gpu_upload_bytes > 64 << 10);
        dispatches += s.gpu_dispatches;
        psfs += s.psfs_completed;
        on_gpu += s.psfs_on_gpu;
        gpu_s += s.psf_gpu_passes.total_s();
    }
    let per = |v: usize| v as f64 / frames as f64;
    Row {
        name,
        device,
        wiping,
        wall_ms: 1e3 * median(wall),
        cpu_ms: 1e3 * median(cpu),
        psf_cpu_ms: 1e3 * median(psf_cpu),
        occlusion_ms: 1e3 * median(occlusion),
        readbacks: per(readbacks),
        late_readbacks: late_readbacks as f64 / (frames - frames / 2).max(1) as f64,
        upload_kib: per(upload) / 1024.0,
        most_upload_kib: most_upload as f64 / 1024.0,
        frames_over_64_kib: over_64_kib,
        dispatches: per(dispatches),
        psfs: per(psfs),
        on_gpu: per(on_gpu),
        gpu_ms: 1e3 * gpu_s / frames as f64,
    }
}

fn main() {
    if bevy_windshield_diffraction::test_utils::vulkan_device().is_err() {
        eprintln!("no Vulkan adapter: nothing to measure");
        return;
    }
    let frames = std::env::var("FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(20);
    if std::env::var("PINNED").is_ok_and(|v| v == "1") {
        // rayon's global pool, which the CPU PSFs use, with a CPU per worker.
        if let Err(e) = bevy_windshield_diffraction::windshield_optics::threads::pin_global_pool(0) {
            eprintln!("PINNED=1: {e}");
        }
    }
    let configs = [
        ("interactive", Windshield::INTERACTIVE),
        ("balanced", Windshield::BALANCED),
        ("interactive, single window", Windshield { glare_reach_rad: 0.0, ..Windshield::INTERACTIVE }),
        ("balanced, single window", Windshield { glare_reach_rad: 0.0, ..Windshield::BALANCED }),
        ("reference (focused observer)", Windshield::REFERENCE),
        ("driver-assistance camera (focused)", Windshield::ADAS_CAMERA),
        ("clean glass, driver-assistance camera", Windshield { residue: Residue::Clean, ..Windshield::ADAS_CAMERA }),
        ("field on a plane", Windshield::FIELD_ON_A_PLANE),
    ];
    // The wipers running: the mask follows them every frame (made where the
    // PSFs are, `MaskCompute::Auto`).
    let wiping = [
        ("balanced, wipers running", Windshield::BALANCED),
        (
            "balanced, wipers running, mask on the CPU",
            Windshield { mask_compute: MaskCompute::Cpu, ..Windshield::BALANCED },
        ),
    ];
    let only = std::env::var("ONLY").unwrap_or_default();
    let mut rows = Vec::new();
    let mut plan = Vec::new();
    for ((name, preset), wiping) in configs.into_iter().map(|c| (c, false)).chain(wiping.into_iter().map(|c| (c, true)))
    {
        for device in [PsfCompute::Cpu, PsfCompute::Gpu] {
            plan.push((name, preset.clone(), (device, wiping)));
        }
    }
    for (name, preset, (device, wiping)) in plan {
        let blades = if wiping { "wiping" } else { "parked" };
        if format!("{name}/{device:?}/{blades}").contains(only.as_str()) {
            rows.push(run(name, preset, (device, wiping), frames));
        }
    }
    println!("{SOURCES} sources crossing the glass every frame, {frames} frames each, per frame:");
    println!();
    println!(
        "| preset | PSF device | blades | CPU time ms (median) | of which PSF jobs ms | occlusion ms | frame wall ms (median) | PSFs | on GPU | readbacks | readbacks, 2nd half | upload KiB | most in a frame KiB | frames over 64 KiB | dispatches | GPU PSF passes ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {:?} | {} | {:.2} | {:.2} | {:.2} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {} | {:.1} | {:.2} |",
            r.name,
            r.device,
            if r.wiping { "wiping" } else { "parked" },
            r.cpu_ms,
            r.psf_cpu_ms,
            r.occlusion_ms,
            r.wall_ms,
            r.psfs,
            r.on_gpu,
            r.readbacks,
            r.late_readbacks,
            r.upload_kib,
            r.most_upload_kib,
            r.frames_over_64_kib,
            r.dispatches,
            r.gpu_ms
        );
    }
}
