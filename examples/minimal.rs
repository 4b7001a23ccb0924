//! The README's app, complete: a camera behind a streaked windshield with
//! both wipers on low, an oncoming headlight 30 m ahead, and the own car's
//! headlight kept from glaring. `cargo run --release --example minimal`.
//! (crates/windshield_optics/tests/docs.rs checks that this is the README's code.)

use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;

fn main() {
    App::new().add_plugins((DefaultPlugins, WindshieldDiffractionPlugin)).add_systems(Startup, setup).run();
}

fn setup(mut commands: Commands, mut meshes: ResMut<Assets<Mesh>>, mut materials: ResMut<Assets<StandardMaterial>>) {
    // The driver's eye; `Windshield` brings `Hdr` with it.
    let camera = commands.spawn((Camera3d::default(), Windshield::default())).id();
    // Both blades: one alone leaves the passenger's side clean.
    commands.spawn(Wiper::driver(camera).with_mode(WiperMode::Low));
    commands.spawn(Wiper::passenger(camera).with_mode(WiperMode::Low));
    // An oncoming headlight 30 m ahead: an emissive bulb and its light.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.08))),
        MeshMaterial3d(materials.add(StandardMaterial { emissive: LinearRgba::rgb(2e4, 1.8e4, 1.5e4), ..default() })),
        PointLight { intensity: 1e6, range: 100.0, ..default() },
        Transform::from_xyz(-1.5, -0.5, -30.0),
    ));
    // The own car's headlight lights the road but makes no glare.
    commands.spawn((
        SpotLight { intensity: 1e6, range: 80.0, ..default() },
        GlareSource { intensity_scale: 0.0, ..default() },
        Transform::from_xyz(0.6, -0.7, 0.5).looking_at(Vec3::new(0.6, -1.2, -20.0), Vec3::Y),
    ));
}
