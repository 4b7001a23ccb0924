//! Other cars: oncoming ones with their headlights on (the glare sources
//! that matter), cars ahead showing tail and brake lights, one following
//! the own car with its headlights on, and parked cars. They move along
//! the road and loop around the own car.

use crate::scene::{DriveConfig, Ego, LANE_M, Recycle};
use crate::signals::RearLampLook;
use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use windshield_optics::rng::SplitMix64;

const ONCOMING: usize = 4;
const ONCOMING_PERIOD_M: f32 = 360.0;
const AHEAD: usize = 2;
const PARKED: usize = 4;
const PARKED_PERIOD_M: f32 = 300.0;

/// Luminous intensity a low beam sends towards an oncoming driver's eyes,
/// candela: an assumed typical value (regulations cap the glare points of
/// low beams at some hundreds of candela), as the isotropic-equivalent
/// flux `4π·I` the plugin's radiometry takes (lumens).
const LOW_BEAM_TOWARD_DRIVER_CD: f32 = 500.0;

/// The car behind the own one, keeping its distance (what the rear-view
/// mirror shows: its low beams).
#[derive(Component)]
pub struct Follower;

/// How far behind the own car the follower drives, metres.
const FOLLOW_M: f32 = 22.0;

/// A moving car.
#[derive(Component)]
pub struct Car {
    /// Speed along its heading, m/s.
    pub speed_mps: f32,
    /// +1 towards +z (oncoming), −1 along −z (same direction as the own car).
    pub direction: f32,
}

struct CarLook {
    body: Handle<Mesh>,
    cabin: Handle<Mesh>,
    bulb: Handle<Mesh>,
    lamp: Handle<Mesh>,
    headlight: Handle<StandardMaterial>,
    rear: RearLampLook,
    unlit_rear: Handle<StandardMaterial>,
    glass: Handle<StandardMaterial>,
}

/// What a car's rear lamps do.
#[derive(Clone, Copy)]
enum Rear {
    /// Lit and glaring, with brake lights (car number `n` ahead of us).
    Glaring(usize),
    /// Lit, facing away from the own car (an oncoming car's): a lamp's
    /// light goes backwards, so it is no glare source for us.
    Away,
    /// Off (a parked car).
    Off,
}

fn paint(rng: &mut SplitMix64, materials: &mut Assets<StandardMaterial>) -> Handle<StandardMaterial> {
    let palette = [(0.5, 0.02, 0.02), (0.03, 0.06, 0.3), (0.6, 0.6, 0.62), (0.02, 0.02, 0.02), (0.25, 0.3, 0.32)];
    let (r, g, b) = palette[(rng.next_u64() % palette.len() as u64) as usize];
    materials.add(StandardMaterial {
        base_color: Color::srgb(r, g, b),
        perceptual_roughness: 0.3,
        metallic: 0.6,
        ..default()
    })
}

/// A car facing −z in its own frame, origin on the road at its centre.
fn spawn_car(
    commands: &mut Commands,
    look: &CarLook,
    body_paint: Handle<StandardMaterial>,
    transform: Transform,
    headlights: bool,
    rear: Rear,
    extra: impl Bundle,
) {
    commands.spawn((transform, Visibility::default(), extra)).with_children(|car| {
        car.spawn((Mesh3d(look.body.clone()), MeshMaterial3d(body_paint), Transform::from_xyz(0.0, 0.6, 0.0)));
        car.spawn((Mesh3d(look.cabin.clone()), MeshMaterial3d(look.glass.clone()), Transform::from_xyz(0.0, 1.2, 0.3)));
        for x in [-0.62, 0.62] {
            let at = Transform::from_xyz(x, 0.75, 2.21);
            match rear {
                Rear::Glaring(n) => car.spawn((Mesh3d(look.lamp.clone()), at, look.rear.lit(n))),
                Rear::Away => car.spawn((Mesh3d(look.lamp.clone()), at, MeshMaterial3d(look.rear.tail.clone()))),
                Rear::Off => car.spawn((Mesh3d(look.lamp.clone()), at, MeshMaterial3d(look.unlit_rear.clone()))),
            };
            if headlights {
                car.spawn((
                    Mesh3d(look.bulb.clone()),
                    MeshMaterial3d(look.headlight.clone()),
                    SpotLight {
                        intensity: 1_200.0,
                        range: 70.0,
                        outer_angle: 0.5,
                        inner_angle: 0.3,
                        color: Color::srgb(1.0, 0.97, 0.92),
                        ..default()
                    },
                    GlareSource {
                        intensity_lm: Some(4.0 * std::f32::consts::PI * LOW_BEAM_TOWARD_DRIVER_CD),
                        spectrum: SourceSpectrumKind::Led,
                        ..default()
                    },
                    Transform::from_xyz(x, 0.7, -2.22).looking_to(Vec3::new(0.0, -0.06, -1.0), Vec3::Y),
                ));
            }
        }
    });
}

pub fn spawn_traffic(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    config: Res<DriveConfig>,
) {
    let mut rng = SplitMix64::new(config.seed ^ 0x7AFF_1C);
    let look = CarLook {
        body: meshes.add(Cuboid::new(1.8, 0.7, 4.4)),
        cabin: meshes.add(Cuboid::new(1.6, 0.55, 2.2)),
        bulb: meshes.add(Sphere::new(0.09)),
        lamp: meshes.add(Cuboid::new(0.3, 0.12, 0.03)),
        // A headlamp's lens: far brighter than anything else in view.
        headlight: materials.add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: LinearRgba::rgb(200_000.0, 200_000.0, 190_000.0),
            emissive_exposure_weight: 1.0,
            ..default()
        }),
        rear: RearLampLook::new(&mut materials),
        unlit_rear: materials.add(StandardMaterial { base_color: Color::srgb(0.25, 0.01, 0.01), ..default() }),
        glass: materials.add(StandardMaterial {
            base_color: Color::srgb(0.01, 0.01, 0.012),
            perceptual_roughness: 0.05,
            ..default()
        }),
    };
    commands.insert_resource(look.rear.clone());
    let facing_us = Quat::from_rotation_y(std::f32::consts::PI);
    for i in 0..ONCOMING {
        let z = -50.0 - i as f32 * ONCOMING_PERIOD_M / ONCOMING as f32 - 30.0 * rng.next_f64() as f32;
        let body = paint(&mut rng, &mut materials);
        let speed = 12.0 + 4.0 * rng.next_f64() as f32;
        let t = Transform::from_xyz(-LANE_M / 2.0, 0.0, z).with_rotation(facing_us);
        spawn_car(&mut commands, &look, body, t, true, Rear::Away, Car { speed_mps: speed, direction: 1.0 });
    }
    for i in 0..AHEAD {
        let z = -45.0 - i as f32 * 70.0;
        let body = paint(&mut rng, &mut materials);
        let speed = 12.0 + 3.0 * rng.next_f64() as f32;
        let t = Transform::from_xyz(LANE_M / 2.0, 0.0, z);
        spawn_car(&mut commands, &look, body, t, false, Rear::Glaring(i), Car { speed_mps: speed, direction: -1.0 });
    }
    // The follower faces −z as the own car does; its headlights look at us.
    let body = paint(&mut rng, &mut materials);
    let t = Transform::from_xyz(LANE_M / 2.0, 0.0, FOLLOW_M);
    spawn_car(&mut commands, &look, body, t, true, Rear::Off, Follower);
    for i in 0..PARKED {
        let z = -30.0 - i as f32 * PARKED_PERIOD_M / PARKED as f32 - 20.0 * rng.next_f64() as f32;
        let body = paint(&mut rng, &mut materials);
        let t = Transform::from_xyz(LANE_M / 2.0 + LANE_M - 0.2, 0.0, z);
        spawn_car(&mut commands, &look, body, t, false, Rear::Off, Recycle { period_m: PARKED_PERIOD_M });
    }
}

/// Moves the cars; an oncoming car that passed is sent back ahead, a car
/// ahead that the own car caught up with (or lost) is put back in range.
pub fn move_traffic(
    time: Res<Time>,
    config: Res<DriveConfig>,
    ego: Single<&Transform, With<Ego>>,
    mut cars: Query<(&mut Transform, &Car), Without<Ego>>,
    mut follower: Query<&mut Transform, (With<Follower>, Without<Ego>, Without<Car>)>,
) {
    let ego_z = ego.translation.z;
    for mut t in &mut follower {
        t.translation.z = ego_z + FOLLOW_M;
    }
    let dt = if config.traffic_paused { 0.0 } else { time.delta_secs() * config.traffic_speed_scale };
    for (mut t, car) in &mut cars {
        t.translation.z += car.direction * car.speed_mps * dt;
        if car.direction > 0.0 && t.translation.z > ego_z + 25.0 {
            t.translation.z -= ONCOMING_PERIOD_M;
        } else if car.direction < 0.0 {
            if t.translation.z > ego_z - 12.0 {
                t.translation.z -= 150.0;
            } else if t.translation.z < ego_z - 250.0 {
                t.translation.z += 200.0;
            }
        }
    }
}
