//! Coloured sources: the tail and brake lights of the cars ahead, and a
//! traffic signal on the verge that cycles green, amber, red. Each lit
//! lens is a `GlareSource` whose glare takes the lens's emissive colour, so
//! a red tail light glares red and a green signal green.
//!
//! Intensities are on-axis values chosen inside the ranges the standards
//! set: UN ECE Regulation No. 7 (rear position lamps 4–17 cd, stop lamps
//! 60–185 cd) and EN 12368 (signal heads, a few hundred candela on the
//! reference axis). The plugin's radiometry takes a source's flux as
//! `4π·I` lumens (isotropic equivalent).

use crate::scene::{LANE_M, Recycle};
use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use std::f32::consts::PI;

/// A rear position lamp towards a following driver, candela.
const TAIL_CD: f32 = 10.0;
/// A stop lamp, candela.
const BRAKE_CD: f32 = 120.0;
/// A signal head's lit lens, candela.
const SIGNAL_CD: f32 = 300.0;
/// Luminance of a lit signal lens, nits: 300 cd over a 200 mm lens.
const SIGNAL_NITS: f32 = SIGNAL_CD / (PI * 0.1 * 0.1);

/// The cars ahead brake for this long every `BRAKE_PERIOD_S` (a fixed
/// schedule, not a driver model: each car is offset by its index).
const BRAKE_S: f32 = 2.0;
const BRAKE_PERIOD_S: f32 = 9.0;

/// The signal's cycle: green, amber, red, seconds each.
const CYCLE_S: [f32; 3] = [8.0, 3.0, 9.0];
/// Where the first signal stands along the road and how far ahead it is
/// put again once passed, metres.
const SIGNAL_Z_M: f32 = -85.0;
const SIGNAL_PERIOD_M: f32 = 260.0;

/// Linear-RGB colours of the lenses (saturated, as LED signals are; the
/// green and the red lie on or near the sRGB gamut's edge).
const RED: Vec3 = Vec3::new(1.0, 0.02, 0.0);
const AMBER: Vec3 = Vec3::new(1.0, 0.42, 0.0);
const GREEN: Vec3 = Vec3::new(0.0, 1.0, 0.45);

fn flux_lm(cd: f32) -> Option<f32> {
    Some(4.0 * PI * cd)
}

/// An emissive colour of `nits` luminance (Rec. 709 luminance weights).
fn emissive(rgb: Vec3, nits: f32) -> LinearRgba {
    let y = 0.2126 * rgb.x + 0.7152 * rgb.y + 0.0722 * rgb.z;
    let c = rgb * (nits / y);
    LinearRgba::rgb(c.x, c.y, c.z)
}

/// A tail lamp of car number `car` ahead (it lights up when it brakes).
#[derive(Component)]
pub struct RearLamp {
    pub car: usize,
    braking: bool,
}

impl RearLamp {
    pub fn new(car: usize) -> Self {
        Self { car, braking: false }
    }
}

/// The looks of a rear lamp, shared by every car.
#[derive(Resource, Clone)]
pub struct RearLampLook {
    pub tail: Handle<StandardMaterial>,
    pub brake: Handle<StandardMaterial>,
}

impl RearLampLook {
    pub fn new(materials: &mut Assets<StandardMaterial>) -> Self {
        let lamp = |nits| StandardMaterial {
            base_color: Color::BLACK,
            emissive: emissive(RED, nits),
            emissive_exposure_weight: 1.0,
            ..default()
        };
        // Tail 10 cd and stop 120 cd over the 0.3 × 0.12 m lens.
        Self { tail: materials.add(lamp(TAIL_CD / 0.036)), brake: materials.add(lamp(BRAKE_CD / 0.036)) }
    }

    /// The components of a lit rear lamp of car `car` (tail light on).
    pub fn lit(&self, car: usize) -> impl Bundle {
        (
            MeshMaterial3d(self.tail.clone()),
            RearLamp::new(car),
            GlareSource { intensity_lm: flux_lm(TAIL_CD), ..default() },
        )
    }
}

/// Lights the brake lamps of the cars ahead on their schedule.
pub fn brake_lights(
    time: Res<Time>,
    look: Option<Res<RearLampLook>>,
    mut lamps: Query<(&mut RearLamp, &mut MeshMaterial3d<StandardMaterial>, &mut GlareSource)>,
) {
    let Some(look) = look else { return };
    let t = time.elapsed_secs();
    for (mut lamp, mut material, mut source) in &mut lamps {
        let braking = (t + 3.7 * lamp.car as f32).rem_euclid(BRAKE_PERIOD_S) < BRAKE_S;
        if braking != lamp.braking {
            lamp.braking = braking;
            material.0 = if braking { look.brake.clone() } else { look.tail.clone() };
            source.intensity_lm = flux_lm(if braking { BRAKE_CD } else { TAIL_CD });
        }
    }
}

/// One lens of the signal: 0 green, 1 amber, 2 red.
#[derive(Component)]
pub struct SignalLens {
    phase: usize,
    lit: bool,
}

#[derive(Resource)]
pub struct SignalLook {
    on: [Handle<StandardMaterial>; 3],
    off: [Handle<StandardMaterial>; 3],
}

/// Which lens is lit `t` seconds into the drive.
fn signal_phase(t: f32) -> usize {
    let mut t = t.rem_euclid(CYCLE_S.iter().sum());
    for (phase, length) in CYCLE_S.iter().enumerate() {
        if t < *length {
            return phase;
        }
        t -= length;
    }
    0
}

/// A signal head on a pole on the right verge, facing the own car.
pub fn spawn_signal(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let colours = [GREEN, AMBER, RED];
    let lens = |m: &mut Assets<StandardMaterial>, nits: f32, i: usize| {
        m.add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: emissive(colours[i], nits),
            emissive_exposure_weight: 1.0,
            ..default()
        })
    };
    // An unlit lens still shows its colour faintly in the lamps' light.
    let look = SignalLook {
        on: std::array::from_fn(|i| lens(&mut materials, SIGNAL_NITS, i)),
        off: std::array::from_fn(|i| lens(&mut materials, 0.5, i)),
    };
    let pole = meshes.add(Cylinder::new(0.06, 3.0));
    let housing = meshes.add(Cuboid::new(0.34, 0.95, 0.25));
    let disc = meshes.add(Cylinder::new(0.1, 0.02));
    let black = materials.add(StandardMaterial { base_color: Color::srgb(0.02, 0.02, 0.02), ..default() });
    let x = -LANE_M / 2.0 + LANE_M + 1.1;
    commands
        .spawn((Transform::from_xyz(x, 0.0, SIGNAL_Z_M), Visibility::default(), Recycle { period_m: SIGNAL_PERIOD_M }))
        .with_children(|signal| {
            signal.spawn((Mesh3d(pole), MeshMaterial3d(black.clone()), Transform::from_xyz(0.0, 1.5, 0.0)));
            signal.spawn((Mesh3d(housing), MeshMaterial3d(black), Transform::from_xyz(0.0, 3.4, 0.0)));
            // Green at the bottom, red at the top; lenses face +z (the own
            // car comes from there), just proud of the housing.
            for phase in 0..3 {
                signal.spawn((
                    Mesh3d(disc.clone()),
                    MeshMaterial3d(look.off[phase].clone()),
                    SignalLens { phase, lit: false },
                    GlareSource { intensity_scale: 0.0, intensity_lm: flux_lm(SIGNAL_CD), ..default() },
                    Transform::from_xyz(0.0, 3.1 + 0.3 * phase as f32, 0.135)
                        .with_rotation(Quat::from_rotation_x(PI / 2.0)),
                ));
            }
        });
    commands.insert_resource(look);
}

/// Lights the lens of the signal's phase and puts out the others.
pub fn cycle_signal(
    time: Res<Time>,
    look: Option<Res<SignalLook>>,
    mut lenses: Query<(&mut SignalLens, &mut MeshMaterial3d<StandardMaterial>, &mut GlareSource)>,
) {
    let Some(look) = look else { return };
    let phase = signal_phase(time.elapsed_secs());
    for (mut lens, mut material, mut source) in &mut lenses {
        let lit = lens.phase == phase;
        if lit != lens.lit {
            lens.lit = lit;
            material.0 = if lit { look.on[lens.phase].clone() } else { look.off[lens.phase].clone() };
            source.intensity_scale = if lit { 1.0 } else { 0.0 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_signal_cycles_green_amber_red() {
        assert_eq!(signal_phase(0.0), 0);
        assert_eq!(signal_phase(7.9), 0);
        assert_eq!(signal_phase(8.1), 1);
        assert_eq!(signal_phase(11.1), 2);
        assert_eq!(signal_phase(20.1), 0);
    }

    #[test]
    fn emissive_colours_have_the_asked_luminance() {
        for c in [RED, AMBER, GREEN] {
            let e = emissive(c, 1000.0);
            let y = 0.2126 * e.red + 0.7152 * e.green + 0.0722 * e.blue;
            assert!((y - 1000.0).abs() < 1e-2, "{y}");
        }
    }
}
