//! The road: asphalt (dry or wet), lane markings, kerbs, street lamps and
//! roadside trees, and the own car (the camera at the driver's eye). The
//! car drives along −z; lamps, dashes and trees are moved ahead as they
//! fall behind, so the road never ends.

use crate::Args;
use bevy::camera::{Exposure, RenderTarget};
use bevy::prelude::*;
use bevy_windshield_diffraction::prelude::*;
use windshield_optics::rng::SplitMix64;

/// Lane width, metres (a two-lane rural road).
pub const LANE_M: f32 = 3.5;
/// Spacing of the street lamps along the road, metres.
const LAMP_SPACING_M: f32 = 35.0;
const LAMPS: usize = 8;
/// Dashed centre line: 3 m dashes every 12 m.
const DASH_SPACING_M: f32 = 12.0;
const DASHES: usize = 30;
const TREES: usize = 40;
const TREE_PERIOD_M: f32 = 320.0;

/// What the drive looks like and does; the panel edits it live.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct DriveConfig {
    /// Seed of traffic and trees.
    pub seed: u64,
    /// Own speed, m/s.
    pub ego_speed_mps: f32,
    /// Multiplies every other car's speed.
    pub traffic_speed_scale: f32,
    /// Stops the other cars (the own car too when its speed is 0).
    pub traffic_paused: bool,
    /// Wet asphalt (mirror-like) instead of dry.
    pub wet_road: bool,
    /// Vertical field of view, radians.
    pub fov_rad: f32,
    /// The windshield the camera starts with.
    pub windshield: Windshield,
    /// The wiper switch the blades start with.
    pub wiper_mode: WiperMode,
}

impl DriveConfig {
    pub fn new(args: &Args) -> Self {
        Self {
            seed: args.seed,
            ego_speed_mps: 14.0,
            traffic_speed_scale: 1.0,
            traffic_paused: false,
            wet_road: true,
            fov_rad: 50f32.to_radians(),
            windshield: args.windshield(),
            wiper_mode: args.wipers.mode(),
        }
    }
}

/// Set by the headless runner: the camera renders into this image.
#[derive(Resource, Clone)]
pub struct RenderTo(pub Handle<Image>);

/// The own car; the camera is its child.
#[derive(Component)]
pub struct Ego;

/// The driver's camera.
#[derive(Component)]
pub struct DriverCamera;

/// A static object that is moved `period_m` ahead once it is behind the car.
#[derive(Component)]
pub struct Recycle {
    pub period_m: f32,
}

/// The asphalt's material (switched between dry and wet).
#[derive(Resource)]
pub struct RoadMaterial(pub Handle<StandardMaterial>);

/// Dry: rough, dark. Wet: a water film makes it a dim mirror (Fresnel
/// reflectance of water, ~2 % at normal incidence, more at grazing angles,
/// which Bevy's specular model supplies from `reflectance`).
pub fn asphalt(wet: bool) -> StandardMaterial {
    StandardMaterial {
        base_color: Color::srgb(0.08, 0.08, 0.085),
        perceptual_roughness: if wet { 0.08 } else { 0.85 },
        reflectance: if wet { 0.5 } else { 0.3 },
        ..default()
    }
}

pub fn spawn_world(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    config: Res<DriveConfig>,
    target: Option<Res<RenderTo>>,
) {
    let mut rng = SplitMix64::new(config.seed ^ 0x5EED_0F_7EE5);
    let road_material = materials.add(asphalt(config.wet_road));
    commands.insert_resource(RoadMaterial(road_material.clone()));
    let paint = materials.add(StandardMaterial { base_color: Color::srgb(0.7, 0.7, 0.65), ..default() });
    let kerb = materials.add(StandardMaterial { base_color: Color::srgb(0.18, 0.18, 0.17), ..default() });
    let verge = materials.add(StandardMaterial {
        base_color: Color::srgb(0.02, 0.04, 0.015),
        perceptual_roughness: 1.0,
        ..default()
    });

    // The own car, its camera at the driver's eye (left-hand drive: 0.35 m
    // left of the car's centre line, which matches the windshield's default
    // `eye_on_glass_m`), and the road surfaces that move with it (they look
    // the same everywhere along the road).
    let ego = commands.spawn((Ego, Transform::from_xyz(LANE_M / 2.0, 0.0, 0.0), Visibility::default())).id();
    let mut camera = commands.spawn((
        DriverCamera,
        Camera3d::default(),
        Projection::Perspective(PerspectiveProjection { fov: config.fov_rad, ..default() }),
        // A dark-adapted view of a lit road: EV100 2.5 shows the lamp-lit
        // asphalt (~0.5 nit) and leaves the headlights far above white.
        Exposure { ev100: 2.5 },
        config.windshield.clone(),
        Transform::from_xyz(-0.35, 1.2, 0.0),
        ChildOf(ego),
    ));
    if let Some(target) = target {
        camera.insert(RenderTarget::Image(target.0.clone().into()));
    }
    let camera = camera.id();
    commands.spawn(Wiper::driver(camera).with_mode(config.wiper_mode));
    commands.spawn(Wiper::passenger(camera).with_mode(config.wiper_mode));

    // The own low beams light the road ahead; they are behind the glass's
    // field of view, and marked so they are never glare sources.
    for x in [-0.62, 0.62] {
        commands.spawn((
            SpotLight {
                intensity: 1_200.0,
                range: 80.0,
                outer_angle: 0.5,
                inner_angle: 0.3,
                color: Color::srgb(1.0, 0.97, 0.92),
                ..default()
            },
            GlareSource { intensity_scale: 0.0, ..default() },
            Transform::from_xyz(x, 0.7, -2.2).looking_to(Vec3::new(0.0, -0.08, -1.0), Vec3::Y),
            ChildOf(ego),
        ));
    }

    let road_len = 800.0;
    let strip = |w: f32| Plane3d::default().mesh().size(w, road_len).build();
    let z_mid = -road_len / 2.0 + 60.0;
    let surfaces = [
        (meshes.add(strip(2.0 * LANE_M + 1.0)), road_material, Vec3::new(-LANE_M / 2.0, 0.0, z_mid)),
        (meshes.add(strip(0.15)), paint.clone(), Vec3::new(-LANE_M / 2.0 - LANE_M, 0.002, z_mid)),
        (meshes.add(strip(0.15)), paint.clone(), Vec3::new(-LANE_M / 2.0 + LANE_M, 0.002, z_mid)),
        (meshes.add(strip(40.0)), verge.clone(), Vec3::new(-LANE_M / 2.0 - LANE_M - 20.8, -0.01, z_mid)),
        (meshes.add(strip(40.0)), verge, Vec3::new(-LANE_M / 2.0 + LANE_M + 20.8, -0.01, z_mid)),
    ];
    for (mesh, material, at) in surfaces {
        commands.spawn((Mesh3d(mesh), MeshMaterial3d(material), Transform::from_translation(at), ChildOf(ego)));
    }
    let kerb_mesh = meshes.add(Cuboid::new(0.3, 0.15, road_len));
    for side in [-1.0, 1.0] {
        commands.spawn((
            Mesh3d(kerb_mesh.clone()),
            MeshMaterial3d(kerb.clone()),
            Transform::from_xyz(-LANE_M / 2.0 + side * (LANE_M + 0.65), 0.075, z_mid),
            ChildOf(ego),
        ));
    }

    // Centre-line dashes: static, so they show the motion.
    let dash = meshes.add(Cuboid::new(0.12, 0.01, 3.0));
    for i in 0..DASHES {
        commands.spawn((
            Mesh3d(dash.clone()),
            MeshMaterial3d(paint.clone()),
            Transform::from_xyz(0.0, 0.005, 20.0 - i as f32 * DASH_SPACING_M),
            Recycle { period_m: DASHES as f32 * DASH_SPACING_M },
        ));
    }

    // Street lamps, staggered on both sides: LED heads of ~20 000 nits
    // with a downward spot light. Bevy counts a spot light's lumens as if it
    // shone all round (intensity/4π candela in its cone): 30 000 lm gives
    // ~2 400 cd, a road luminaire's peak, and ~15-40 lux on the road.
    let pole = meshes.add(Cylinder::new(0.08, 8.0));
    let arm = meshes.add(Cuboid::new(1.6, 0.08, 0.08));
    let head = meshes.add(Cuboid::new(0.6, 0.12, 0.3));
    let steel = materials.add(StandardMaterial { base_color: Color::srgb(0.25, 0.25, 0.27), ..default() });
    let lamp_glow = materials.add(StandardMaterial {
        base_color: Color::BLACK,
        emissive: LinearRgba::rgb(20_000.0, 18_500.0, 15_000.0),
        // Luminance in nits, exposed like the light it casts and its glare.
        emissive_exposure_weight: 1.0,
        ..default()
    });
    for i in 0..LAMPS {
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        let x = -LANE_M / 2.0 + side * (LANE_M + 1.6);
        let z = -15.0 - i as f32 * LAMP_SPACING_M;
        commands
            .spawn((
                Transform::from_xyz(x, 0.0, z),
                Visibility::default(),
                Recycle { period_m: LAMPS as f32 * LAMP_SPACING_M },
            ))
            .with_children(|lamp| {
                lamp.spawn((Mesh3d(pole.clone()), MeshMaterial3d(steel.clone()), Transform::from_xyz(0.0, 4.0, 0.0)));
                lamp.spawn((
                    Mesh3d(arm.clone()),
                    MeshMaterial3d(steel.clone()),
                    Transform::from_xyz(-side * 0.8, 8.0, 0.0),
                ));
                lamp.spawn((
                    Mesh3d(head.clone()),
                    MeshMaterial3d(lamp_glow.clone()),
                    SpotLight {
                        intensity: 30_000.0,
                        range: 40.0,
                        outer_angle: 1.1,
                        inner_angle: 0.7,
                        color: Color::srgb(1.0, 0.93, 0.8),
                        ..default()
                    },
                    // LED luminaires: the glare's colour from the LED model.
                    GlareSource { spectrum: SourceSpectrumKind::Led, ..default() },
                    Transform::from_xyz(-side * 1.5, 7.9, 0.0).looking_to(Vec3::NEG_Y, Vec3::Z),
                ));
            });
    }

    // Trees on the verges for depth.
    let trunk = meshes.add(Cylinder::new(0.15, 2.5));
    let crown = meshes.add(Cone { radius: 1.6, height: 5.0 });
    let bark = materials.add(StandardMaterial { base_color: Color::srgb(0.08, 0.05, 0.03), ..default() });
    let leaves = materials.add(StandardMaterial { base_color: Color::srgb(0.02, 0.08, 0.03), ..default() });
    for _ in 0..TREES {
        let side = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        let x = -LANE_M / 2.0 + side * (LANE_M + 4.0 + 12.0 * rng.next_f64() as f32);
        let z = 20.0 - TREE_PERIOD_M * rng.next_f64() as f32;
        commands
            .spawn((Transform::from_xyz(x, 0.0, z), Visibility::default(), Recycle { period_m: TREE_PERIOD_M }))
            .with_children(|tree| {
                tree.spawn((Mesh3d(trunk.clone()), MeshMaterial3d(bark.clone()), Transform::from_xyz(0.0, 1.25, 0.0)));
                tree.spawn((Mesh3d(crown.clone()), MeshMaterial3d(leaves.clone()), Transform::from_xyz(0.0, 4.5, 0.0)));
            });
    }
}

/// Moves the own car along the road.
pub fn drive(time: Res<Time>, config: Res<DriveConfig>, mut ego: Single<&mut Transform, With<Ego>>) {
    ego.translation.z -= config.ego_speed_mps * time.delta_secs();
}

/// Moves static objects that fell behind the car a period ahead.
pub fn recycle(ego: Single<&Transform, With<Ego>>, mut objects: Query<(&mut Transform, &Recycle), Without<Ego>>) {
    let behind = ego.translation.z + 20.0;
    for (mut t, r) in &mut objects {
        if t.translation.z > behind {
            let periods = ((t.translation.z - behind) / r.period_m).ceil();
            t.translation.z -= periods * r.period_m;
        }
    }
}

/// Applies live edits of the road's wetness and the field of view.
pub fn apply_config(
    config: Res<DriveConfig>,
    road: Option<Res<RoadMaterial>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut projection: Single<&mut Projection, With<DriverCamera>>,
) {
    if !config.is_changed() {
        return;
    }
    if let Some(road) = road
        && let Some(mut m) = materials.get_mut(&road.0)
    {
        let want = asphalt(config.wet_road);
        if m.perceptual_roughness != want.perceptual_roughness {
            *m = want;
        }
    }
    if let Projection::Perspective(p) = &mut **projection
        && p.fov != config.fov_rad
    {
        p.fov = config.fov_rad;
    }
}
