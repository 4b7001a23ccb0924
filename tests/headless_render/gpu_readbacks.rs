//! What the GPU path reads back while sources move, on lavapipe: a
//! multi-scale PSF baked on the GPU brings its edge and peak back (16
//! bytes, for the reach's widening) only when it is its source's first at
//! a reach, or the first since a sweep changed the residue at its glass
//! point otherwise than by a factor. Four lights that cross the glass
//! every frame, one of them bright enough that its reach doubles, get a
//! new PSF every frame and, once each is measured at its reach, read
//! nothing back for a hundred frames; nor while both wipers sweep their
//! streaked glass points, each sweep scaling the residue there (and so the
//! measured edge) by its new deposit.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_windshield_diffraction::prelude::*;
use bevy_windshield_diffraction::test_utils::HeadlessRenderer;
use bevy_windshield_diffraction::{PsfCache, PsfScheduling};
use std::time::Duration;

/// The lights slide sideways by this much a frame, metres, at 30 m: a
/// glass point 0.1–0.8 m from the eye moves by millimetres, past the
/// quarter pupil (1.5 mm) that keeps a PSF.
const SWEEP_M_PER_FRAME: f32 = 0.35;

#[derive(Component)]
struct Mover {
    start_x: f32,
}

/// Each light slides to the right and wraps around within ±3.5 m.
fn sweep(mut lights: Query<(&mut Transform, &Mover)>, mut frame: Local<u32>) {
    *frame += 1;
    for (mut t, m) in &mut lights {
        t.translation.x = (m.start_x + 3.5 + *frame as f32 * SWEEP_M_PER_FRAME).rem_euclid(7.0) - 3.5;
    }
}

/// Four moving lights (the first 2·10⁶ lm, whose streak outreaches the
/// default 6.4°; the others 10⁵ lm) behind the default windshield with
/// its PSFs on the GPU, and the camera.
fn moving_lights() -> (HeadlessRenderer, Entity) {
    let mut camera = None;
    let r = HeadlessRenderer::new(64, 64, |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame)
            // 60 frames a second, however long lavapipe takes: the wipers
            // sweep at their real pace per frame.
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
            .add_systems(Update, sweep);
        let world = app.world_mut();
        for (i, x) in [-3.0f32, -1.0, 1.0, 3.0].into_iter().enumerate() {
            let lumens = if i == 0 { 2e6 } else { 1e5 };
            world.spawn((
                PointLight { intensity: lumens, ..default() },
                Transform::from_xyz(x, -0.3, -30.0),
                Mover { start_x: x },
            ));
        }
        let shield = Windshield { psf_compute: PsfCompute::Gpu, ..Windshield::default() };
        camera =
            Some(world.spawn((Camera3d::default(), bevy::camera::RenderTarget::Image(target.into()), shield)).id());
    });
    (r, camera.expect("the camera was spawned"))
}

/// One frame's counters and the sides of the drawn PSFs.
fn step(r: &mut HeadlessRenderer) -> (WindshieldStats, Vec<usize>) {
    r.step().unwrap();
    let world = r.world_mut();
    let (glare, s) = world.query::<(&VisibleGlare, &WindshieldStats)>().single(world).unwrap();
    let mut sides: Vec<usize> = glare.sources.iter().filter_map(|g| g.psf.as_ref().map(|p| p.n)).collect();
    sides.sort_unstable();
    (s.clone(), sides)
}

#[test]
fn moving_sources_read_nothing_back_while_the_wipers_sweep_streaked_glass() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let (mut r, camera) = moving_lights();
    // Warm-up: every source measured at its reach, the bright one's
    // doubled once (a widened PSF is measured again).
    let mut warm = 0;
    loop {
        let (s, sides) = step(&mut r);
        warm += 1;
        // The first frame measures all four at once: their edges come back
        // in one map.
        assert!(s.gpu_readbacks <= 1, "warm-up frame {warm}: {} readbacks", s.gpu_readbacks);
        assert!(warm <= 40, "the bright light widened within 40 frames: {sides:?}");
        if sides == [256, 256, 256, 512] && s.gpu_readbacks == 0 {
            break;
        }
    }
    let (mut psfs, mut on_gpu, mut dispatches, mut most_slots) = (0, 0, 0, 0);
    for frame in 0..100 {
        let (s, sides) = step(&mut r);
        assert_eq!(s.gpu_readbacks, 0, "frame {frame}: nothing read back ({} PSFs)", s.psfs_completed);
        assert_eq!(sides, [256, 256, 256, 512], "frame {frame}: the reaches hold");
        psfs += s.psfs_completed;
        on_gpu += s.psfs_on_gpu;
        dispatches += s.gpu_dispatches;
        most_slots = most_slots.max(r.glare_pass_stats().map_or(0, |p| p.atlas_slots));
    }
    eprintln!("100 frames after {warm} of warm-up: {psfs} PSFs, {on_gpu} on the GPU, {dispatches} dispatches");
    // Every light crosses the glass every frame: a new PSF each, on the GPU.
    assert!(psfs >= 4 * 95 && on_gpu == psfs, "{psfs} PSFs, {on_gpu} on the GPU");
    assert!(dispatches > 0);
    // A replaced PSF's slot is freed: the atlas holds the drawn PSFs and
    // those of the frames the render world is behind, not a hundred frames'.
    assert!(most_slots <= 12, "atlas slots in use: {most_slots}");

    // The wipers start (one test, not two side by side: each runs the GPU
    // path on lavapipe for minutes, and the other headless tests share the
    // machine's two cores).
    let world = r.world_mut();
    world.spawn(Wiper { mode: WiperMode::High, ..Wiper::driver(camera) });
    world.spawn(Wiper { mode: WiperMode::High, ..Wiper::passenger(camera) });
    // A second and a half of wiping, both blades at their fast speed.
    let (mut readbacks, mut psfs) = (0, 0);
    for _ in 0..90 {
        let (s, _) = step(&mut r);
        readbacks += s.gpu_readbacks;
        psfs += s.psfs_completed;
    }
    let world = r.world_mut();
    let lights: Vec<Entity> = world.query_filtered::<Entity, With<Mover>>().iter(world).collect();
    let cache = world.get::<PsfCache>(camera).expect("the windshield's PSF cache");
    let sweeps: u32 = lights.iter().filter_map(|l| cache.sweeps(*l)).sum();
    eprintln!("90 frames of wiping: {sweeps} sweeps of the lights' glass points, {readbacks} readbacks, {psfs} PSFs");
    assert!(sweeps >= 4, "the blades swept the lights' glass points: {sweeps}");
    assert!(psfs >= 4 * 85, "a new PSF a light a frame: {psfs}");
    // The glass under the lights was streaked before: each sweep leaves a
    // new deposit there, which scales the measured edge, so no PSF is
    // measured again (the cache's tests check that a sweep that streaks
    // clean glass, or changes the wipers' shares, is).
    assert_eq!(readbacks, 0, "sweeps that scale the residue read nothing back");
}

/// The sides of the PSFs drawn in each of a bright still light's first
/// `frames` frames, its PSFs computed by `compute`, waited for within the
/// frame.
fn widening(compute: PsfCompute, frames: usize) -> Vec<Vec<usize>> {
    let mut r = HeadlessRenderer::new(64, 64, |app, target| {
        app.insert_resource(PsfScheduling::WithinFrame);
        let world = app.world_mut();
        world.spawn((PointLight { intensity: 2e6, ..default() }, Transform::from_xyz(-1.0, -0.3, -30.0)));
        let shield = Windshield { psf_compute: compute, ..Windshield::default() };
        world.spawn((Camera3d::default(), bevy::camera::RenderTarget::Image(target.into()), shield));
    });
    (0..frames).map(|_| step(&mut r).1).collect()
}

/// Under `WithinFrame` a frame is a function of the inputs: a PSF baked on
/// the GPU widens its source's reach in the frame a CPU PSF does, however
/// long the GPU takes to bring its edge back (it is waited for), so the two
/// paths draw the same reaches frame by frame.
#[test]
fn within_frame_the_gpu_widens_a_reach_in_the_frame_the_cpu_does() {
    if !super::support::adapter_or_skip() {
        return;
    }
    let cpu = widening(PsfCompute::Cpu, 4);
    let gpu = widening(PsfCompute::Gpu, 4);
    eprintln!("drawn sides per frame: CPU {cpu:?}, GPU {gpu:?}");
    assert!(cpu.windows(2).any(|w| w[0] != w[1]), "the bright light's reach widened: {cpu:?}");
    assert_eq!(gpu, cpu, "the GPU path draws the CPU's reaches frame by frame");
}
