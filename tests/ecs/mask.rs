//! The mask the wipers write: what changes while they run and while they
//! are parked, how it is published, and what despawned wipers leave.

use super::*;

#[test]
fn the_mask_changes_while_wipers_run_and_not_while_parked() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    app.world_mut().spawn(Wiper::driver(cam));
    app.world_mut().spawn(Wiper::passenger(cam));
    app.update(); // adopts the blades the residue was made with: nothing to rebuild
    let before = mask_bytes(&app, cam);
    for _ in 0..30 {
        app.update();
        assert_eq!(stats(&app, cam).mask_texels_written, 0, "parked wipers write nothing");
    }
    assert_eq!(mask_bytes(&app, cam), before);
    for mut w in app.world_mut().query::<&mut Wiper>().iter_mut(app.world_mut()) {
        w.mode = WiperMode::High;
    }
    let mut written = 0;
    for _ in 0..20 {
        app.update();
        written += stats(&app, cam).mask_texels_written;
    }
    assert!(written > 0, "running wipers write their swept texels");
    let changes = app.world().get::<MaskChanges>(cam).unwrap();
    assert!(!changes.rects.is_empty(), "this frame's written rectangles are published");
    assert!(written < 20 * 1024 * 512 / 4, "only swept regions are written ({written})");
    assert_ne!(mask_bytes(&app, cam), before);
}

/// Change events of the camera's mask image since the last call.
fn mask_events(app: &mut App, cam: Entity, reader: &mut bevy::ecs::message::MessageCursor<AssetEvent<Image>>) -> usize {
    let id = app.world().get::<WindshieldMask>(cam).unwrap().image.id();
    let events = app.world().resource::<Messages<AssetEvent<Image>>>();
    reader.read(events).filter(|e| e.is_modified(id)).count()
}

#[test]
fn wiping_writes_the_mask_without_change_events_and_publishes_every_changed_texel() {
    // A change event makes Bevy re-extract and upload the whole image: the
    // swept rectangles, published in `MaskChanges`, are all the render
    // world needs. Checked here texel by texel: every texel that differs
    // from the frame before lies in one of this frame's rectangles.
    let mut app = app();
    let cam = camera(&mut app, Windshield { mask_size: UVec2::new(256, 128), ..default() });
    app.world_mut().spawn(Wiper { mode: WiperMode::High, ..Wiper::driver(cam) });
    app.update();
    let mut reader = bevy::ecs::message::MessageCursor::<AssetEvent<Image>>::default();
    let _ = mask_events(&mut app, cam, &mut reader);
    let (mut before, mut wiping_frames) = (mask_bytes(&app, cam), 0);
    for _ in 0..90 {
        app.update();
        let after = mask_bytes(&app, cam);
        let rects = app.world().get::<MaskChanges>(cam).unwrap().rects.clone();
        for (i, (a, b)) in before.chunks(4).zip(after.chunks(4)).enumerate() {
            let texel = UVec2::new(i as u32 % 256, i as u32 / 256);
            if a != b {
                assert!(
                    rects.iter().any(|r| r.contains(texel) && texel.x < r.max.x && texel.y < r.max.y),
                    "texel {texel} changed outside {rects:?}"
                );
            }
        }
        wiping_frames += usize::from(!rects.is_empty());
        assert_eq!(mask_events(&mut app, cam, &mut reader), 0, "no change event while wiping");
        before = after;
    }
    assert!(wiping_frames > 30, "the blade swept on {wiping_frames} of 90 frames");
    // Without a render world nothing is uploaded.
    assert_eq!(stats(&app, cam).mask_upload_bytes, 0);
}

/// The wipers' lifecycle: with every `Wiper` despawned the motor stops (the
/// blades finish their stroke and park, then no texel is written), and with
/// `glare: false` the swept rectangles are not kept (they grew by one per
/// wiping frame before).
#[test]
fn despawned_wipers_stop_and_glare_off_keeps_nothing_swept() {
    use bevy_windshield_diffraction::WindshieldResidue;
    let mut app = app();
    let cam = camera(&mut app, Windshield { glare: false, ..Windshield::default() });
    let wiper = app.world_mut().spawn(Wiper::driver(cam).with_mode(WiperMode::High)).id();
    let mut written = 0;
    for _ in 0..120 {
        app.update();
        written += stats(&app, cam).mask_texels_written;
        let pending = app.world().get::<WindshieldResidue>(cam).unwrap().pending_swept_rects();
        assert_eq!(pending, 0, "glare off: nothing swept is kept");
    }
    assert!(written > 0, "the wiper wipes");
    app.world_mut().despawn(wiper);
    // High speed: a stroke takes well under a second; 3 s to park.
    for _ in 0..180 {
        app.update();
    }
    for _ in 0..60 {
        app.update();
        assert_eq!(stats(&app, cam).mask_texels_written, 0, "parked: the mask is left alone");
    }
}

/// Spawning the blade pair the residue was made with (what the README and
/// the examples do) rebuilds nothing: no texel written, the mask's bytes
/// as they were. Other blades rebuild the glass once, the whole mask
/// written that frame and never again while they are parked.
#[test]
fn the_default_blades_rebuild_nothing_and_others_rebuild_once() {
    let mut app = app();
    let cam = camera(&mut app, Windshield::default());
    app.update();
    let made = mask_bytes(&app, cam);
    app.world_mut().spawn(Wiper::driver(cam));
    let passenger = app.world_mut().spawn(Wiper::passenger(cam)).id();
    for _ in 0..3 {
        app.update();
        assert_eq!(stats(&app, cam).mask_texels_written, 0, "the same blades: nothing rebuilt");
    }
    assert_eq!(mask_bytes(&app, cam), made);
    app.world_mut().despawn(passenger);
    let mut written = Vec::new();
    for _ in 0..3 {
        app.update();
        written.push(stats(&app, cam).mask_texels_written);
    }
    assert_eq!(written, [1024 * 512, 0, 0], "the driver's blade alone: the whole mask once");
    assert_ne!(mask_bytes(&app, cam), made, "the passenger's streaks are gone");
}
