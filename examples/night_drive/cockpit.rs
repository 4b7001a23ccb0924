//! The own car seen from the driver's seat: dashboard, A-pillars, roof
//! header and bonnet framing the windshield, and the wiper blades, placed
//! from the plugin's glass geometry so that what is drawn is where the
//! residue is written.

use crate::scene::DriverCamera;
use bevy::prelude::*;
use bevy_windshield_diffraction::{Windshield, WindshieldGlass, WindshieldResidue};

/// A piece of the cockpit (rebuilt when the windshield's state is).
#[derive(Component)]
pub struct CockpitPiece;

/// The visible blade of wiper `index`.
#[derive(Component)]
pub struct BladeVisual {
    index: usize,
}

#[derive(Resource)]
pub struct CockpitLook {
    beam: Handle<Mesh>,
    trim: Handle<StandardMaterial>,
    rubber: Handle<StandardMaterial>,
    paint: Handle<StandardMaterial>,
}

pub fn spawn_cockpit(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    commands.insert_resource(CockpitLook {
        beam: meshes.add(Cuboid::new(1.0, 1.0, 1.0)),
        trim: materials.add(StandardMaterial {
            base_color: Color::srgb(0.03, 0.03, 0.032),
            perceptual_roughness: 0.9,
            ..default()
        }),
        rubber: materials.add(StandardMaterial {
            base_color: Color::srgb(0.01, 0.01, 0.01),
            perceptual_roughness: 0.6,
            ..default()
        }),
        paint: materials.add(StandardMaterial {
            base_color: Color::srgb(0.05, 0.06, 0.09),
            metallic: 0.7,
            perceptual_roughness: 0.35,
            ..default()
        }),
    });
}

/// A box from `a` to `b` (its x axis), `width` × `depth` across.
fn beam(a: Vec3, b: Vec3, width: f32, depth: f32, up: Vec3) -> Transform {
    let along = b - a;
    let x = along.normalize_or(Vec3::X);
    let z = x.cross(up).normalize_or(Vec3::Z);
    let y = z.cross(x);
    Transform {
        translation: (a + b) / 2.0,
        rotation: Quat::from_mat3(&Mat3::from_cols(x, y, z)),
        scale: Vec3::new(along.length(), width, depth),
    }
}

/// Builds the cockpit around each new or changed windshield glass (in view space: the
/// pieces are children of the camera).
pub fn build_cockpit(
    mut commands: Commands,
    look: Res<CockpitLook>,
    new: Query<
        (Entity, &Windshield, &WindshieldGlass, Option<&Children>),
        (With<DriverCamera>, Changed<WindshieldGlass>),
    >,
    pieces: Query<(), With<CockpitPiece>>,
) {
    for (camera, settings, glass, children) in &new {
        for child in children.into_iter().flatten() {
            if pieces.contains(*child) {
                commands.entity(*child).despawn();
            }
        }
        let size = settings.glass_size_m;
        let at = |u: f32, v: f32| glass.glass_point_in_view(Vec2::new(u, v));
        let (bl, br, tl, tr) = (at(0.0, 0.0), at(size.x, 0.0), at(0.0, size.y), at(size.x, size.y));
        let mut piece = |t: Transform, m: &Handle<StandardMaterial>| {
            commands.spawn((CockpitPiece, Mesh3d(look.beam.clone()), MeshMaterial3d(m.clone()), t, ChildOf(camera)));
        };
        let out = Vec3::new(0.0, 0.5, 0.87); // roughly along the glass normal, towards the eye
        piece(beam(bl, tl, 0.10, 0.08, out), &look.trim);
        piece(beam(br, tr, 0.10, 0.08, out), &look.trim);
        piece(beam(tl, tr, 0.12, 0.06, out), &look.trim);
        // Roof lining above, dashboard below: from the glass back past the eye.
        piece(
            Transform::from_xyz((tl.x + tr.x) / 2.0, tl.y + 0.06, tl.z / 2.0 + 0.1).with_scale(Vec3::new(
                tr.x - tl.x + 0.3,
                0.04,
                -tl.z + 0.6,
            )),
            &look.trim,
        );
        let dash_top = bl.y.min(br.y) - 0.01;
        piece(
            Transform::from_xyz((bl.x + br.x) / 2.0, dash_top - 0.25, (bl.z - 0.3) / 2.0).with_scale(Vec3::new(
                br.x - bl.x + 0.3,
                0.5,
                -bl.z + 0.3,
            )),
            &look.trim,
        );
        // The bonnet beyond the glass's lower edge (the car's centre is
        // 0.35 m right of the driver's eye).
        piece(
            Transform::from_xyz(0.35, dash_top - 0.12, bl.z - 1.0).with_scale(Vec3::new(1.75, 0.1, 2.0)),
            &look.paint,
        );
    }
}

/// Places each blade where the wiper model has it now, on the outer
/// surface of the glass.
pub fn place_blades(
    mut commands: Commands,
    look: Option<Res<CockpitLook>>,
    cameras: Query<(Entity, &WindshieldGlass, &WindshieldResidue, &GlobalTransform), With<DriverCamera>>,
    mut blades: Query<(&BladeVisual, &ChildOf, &mut Transform, &mut GlobalTransform), Without<DriverCamera>>,
) {
    let Some(look) = look else { return };
    for (camera, glass, residue, camera_gt) in &cameras {
        for (i, (inner, tip)) in residue.blades_m().enumerate() {
            let (a, b) = (glass.glass_point_in_view(inner), glass.glass_point_in_view(tip));
            // 1 cm outside the glass, as the eye sees it.
            let (a, b) = (a * 1.015, b * 1.015);
            let t = beam(a, b, 0.025, 0.02, Vec3::new(0.0, 0.5, 0.87));
            let existing = blades.iter_mut().find(|(v, parent, _, _)| v.index == i && parent.parent() == camera);
            match existing {
                Some((_, _, mut local, mut global)) => {
                    *local = t;
                    // After transform propagation: set the global one too,
                    // or the blade lags its mask by a frame.
                    *global = camera_gt.mul_transform(t);
                }
                None => {
                    commands.spawn((
                        BladeVisual { index: i },
                        Mesh3d(look.beam.clone()),
                        MeshMaterial3d(look.rubber.clone()),
                        t,
                        camera_gt.mul_transform(t),
                        ChildOf(camera),
                    ));
                }
            }
        }
    }
}
