//! The render world's per-source glare ([`crate::GlareMode::PerSource`]):
//! each view's [`GlareInstances`] are extracted; every PSF they use gets a
//! slot of the device's [`GlareAtlas`] (its baked texture uploaded once,
//! when the PSF is new), kept while any view draws it and freed the first
//! frame none does; the view's instances are written (48 bytes a source)
//! and drawn in `Core3d` by one instanced draw per atlas page, before
//! bloom and tonemapping, in a debug group and a diagnostics time span
//! (`windshield/glare_pass`). A view with nothing to draw records no pass.

use crate::gpu::params::{GlareInstance, GlareView};
use crate::gpu::{AtlasSlot, GlareViewPass, GpuKernels};
use crate::main_world::glare_instances::{GLARE_QUAD_DISTANCE_M, GlareInstances, glare_luminance_nits};
use crate::maths::GlarePsf;
use crate::maths::glare_psf::AtlasHandle;
use crate::maths::psf_texture::psf_texture;
use crate::stats::PluginWork;
use bevy::core_pipeline::schedule::{Core3d, Core3dSystems};
use bevy::core_pipeline::tonemapping::tonemapping;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::post_process::bloom::bloom;
use bevy::prelude::*;
use bevy::render::diagnostic::RecordDiagnostics;
use bevy::render::extract_component::ExtractComponentPlugin;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::sync_component::SyncComponent;
use bevy::render::view::{ExtractedView, ViewTarget};
use bevy::render::{Render, RenderApp, RenderSystems};
use std::sync::{Arc, Mutex};

impl SyncComponent for GlareInstances {
    type Target = (Self, GlarePassView);
}

/// The render world's glare pass of one view.
#[derive(Component)]
pub struct GlarePassView(GlareViewPass);

/// What the glare pass did in the last frame the render world prepared.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GlarePassStats {
    /// PSFs in the atlas (slots in use).
    pub atlas_slots: usize,
    /// Slots the atlas has room for (its memory).
    pub atlas_capacity: usize,
    /// Bytes of GPU memory the atlas holds.
    pub atlas_bytes: u64,
    /// PSFs uploaded into new slots this frame.
    pub slots_filled: usize,
    /// Slots freed this frame.
    pub slots_freed: usize,
    /// Instances written this frame, over all views.
    pub instances: usize,
    /// Draw calls prepared this frame, over all views.
    pub draws: usize,
    /// Views whose glare pass records a render pass this frame.
    pub passes: usize,
}

/// [`GlarePassStats`] as the render world last wrote them, readable from
/// the main world (a resource in both, sharing one value: with pipelined
/// rendering the render world runs on its own thread, a frame behind).
#[derive(Resource, Clone, Default)]
pub struct GlarePassReport(Arc<Mutex<GlarePassStats>>);

impl GlarePassReport {
    /// The glare pass's last prepared frame.
    pub fn last(&self) -> GlarePassStats {
        self.0.lock().map(|s| *s).unwrap_or_default()
    }

    fn set(&self, stats: GlarePassStats) {
        if let Ok(mut s) = self.0.lock() {
            *s = stats;
        }
    }
}

/// A PSF's slot and whether a view drew it this frame.
struct SlotRecord {
    /// Held so that its address (the key) is not reused while it has a slot.
    _psf: Arc<GlarePsf>,
    slot: AtlasSlot,
    used: bool,
    /// Filled here from the CPU's bytes (freed here); false: baked on the
    /// GPU by its job, freed when the PSF itself goes.
    owned: bool,
}

/// The glare pass's pipelines and which PSF holds each slot.
#[derive(Resource)]
struct GlareAtlasState {
    kernels: GpuKernels,
    slots: HashMap<usize, SlotRecord>,
}

/// Adds the glare pass: extraction, preparation and the `Core3d` pass (only
/// in apps that render: add the windshield plugin after Bevy's).
pub(crate) struct GlarePassPlugin;

impl Plugin for GlarePassPlugin {
    fn build(&self, app: &mut App) {
        if app.get_sub_app(RenderApp).is_none() {
            return;
        }
        app.add_plugins(ExtractComponentPlugin::<GlareInstances>::default());
        let work = app.world().get_resource::<PluginWork>().cloned().unwrap_or_default();
        let report = GlarePassReport::default();
        // One atlas for the pass and the PSF jobs that bake into it.
        let atlas = AtlasHandle::default();
        app.insert_resource(report.clone()).insert_resource(atlas.clone());
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app.insert_resource(work).insert_resource(report).insert_resource(atlas);
        render_app
            .add_systems(Render, prepare_glare_pass.in_set(RenderSystems::PrepareResources))
            .add_systems(Core3d, glare_pass.before(bloom).before(tonemapping).in_set(Core3dSystems::PostProcess));
    }
}

/// Puts every PSF the views draw into the atlas (a baked PSF is there
/// already), frees the slots no view drew, and writes each view's
/// instances. Failures are logged once and the source (or view) draws no
/// glare; nothing panics.
#[allow(clippy::too_many_arguments)]
fn prepare_glare_pass(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut views: Query<(Entity, &ExtractedView, &GlareInstances, Option<&mut GlarePassView>)>,
    state: Option<ResMut<GlareAtlasState>>,
    handle: Res<AtlasHandle>,
    report: Res<GlarePassReport>,
    mut warned: Local<HashSet<String>>,
    work: Res<PluginWork>,
) {
    let _span = work.span();
    let queue: &wgpu::Queue = &queue;
    let mut state = match state {
        // A recreated device (after a loss) gets its own pipelines.
        Some(s) if !device.is_changed() => s,
        _ => {
            if !views.is_empty() {
                let kernels = GpuKernels::new(device.wgpu_device());
                commands.insert_resource(GlareAtlasState { kernels, slots: HashMap::new() });
            }
            // Ready next frame; this one draws nothing new.
            report.set(GlarePassStats::default());
            return;
        }
    };
    let state = &mut *state;
    let mut frame = GlarePassStats::default();
    // Records let go here, dropped once the atlas is unlocked (a baked PSF's
    // last holder frees its slot, which takes the lock).
    let mut released = Vec::new();
    let done = handle.with(device.wgpu_device(), |atlas| {
        for record in state.slots.values_mut() {
            record.used = false;
        }
        for (entity, view, glare, existing) in &mut views {
            let mut list: Vec<(usize, GlareInstance)> = Vec::with_capacity(glare.sources.len());
            for s in &glare.sources {
                let key = Arc::as_ptr(&s.psf) as usize;
                let baked = s.psf.resident.as_ref().filter(|r| r.atlas_id == atlas.id());
                let slot = match (state.slots.get_mut(&key), baked) {
                    (Some(r), _) => {
                        r.used = true;
                        r.slot
                    }
                    (None, Some(r)) => {
                        state
                            .slots
                            .insert(key, SlotRecord { _psf: s.psf.clone(), slot: r.slot, used: true, owned: false });
                        r.slot
                    }
                    // Baked into an atlas since replaced (a lost device):
                    // nothing to draw until its source's next PSF.
                    (None, None) if s.psf.is_resident() => continue,
                    (None, None) => {
                        let bytes;
                        let texture = match &s.psf.texture {
                            Some(t) => &t.0,
                            None => {
                                bytes = psf_texture(&s.psf).0;
                                &bytes
                            }
                        };
                        match atlas.insert(queue, s.psf.n as u32, texture, s.psf_scale()) {
                            Ok((slot, w)) => {
                                work.add_gpu(w);
                                frame.slots_filled += 1;
                                let record = SlotRecord { _psf: s.psf.clone(), slot, used: true, owned: true };
                                state.slots.insert(key, record);
                                slot
                            }
                            Err(e) => {
                                if warned.insert(e.clone()) {
                                    warn!("windshield glare of a source not drawn: {e}");
                                }
                                continue;
                            }
                        }
                    }
                };
                let pitch = s.psf.angular_pitch_rad as f32;
                // A source at the eye has no direction: nothing to draw.
                if s.direction_view == Vec3::ZERO {
                    continue;
                }
                list.push((
                    slot.page,
                    GlareInstance {
                        direction: s.direction_view.to_array(),
                        half_extent: s.half_extent(),
                        color: s.color.to_array(),
                        // The slot's scale (τ·peak) is the atlas's; this is the rest.
                        luminance: glare_luminance_nits(s.illuminance_lux, s.transmittance, 1.0, pitch)
                            * glare.exposure,
                        axis: [1.0, 0.0],
                        layer: slot.layer,
                        side: s.psf.n as u32,
                    },
                ));
            }
            let uniform = GlareView {
                clip_from_view: view.clip_from_view.to_cols_array_2d(),
                max_value: glare.max_hdr_value,
                quad_distance_m: GLARE_QUAD_DISTANCE_M,
                ..Default::default()
            };
            let mut created = None;
            let pass = match existing.map(|e| e.into_inner()) {
                Some(p) if p.0.target_format() == view.target_format => &mut p.0,
                _ => match GlareViewPass::new(&state.kernels, view.target_format) {
                    Ok(p) => &mut created.insert(GlarePassView(p)).0,
                    Err(e) => {
                        if warned.insert(e.clone()) {
                            warn!("windshield glare pass off for this view: {e}");
                        }
                        continue;
                    }
                },
            };
            work.add_gpu(pass.prepare(queue, atlas, &uniform, &list));
            frame.instances += pass.instance_count() as usize;
            frame.draws += pass.draw_count();
            frame.passes += usize::from(pass.draw_count() > 0);
            if let Some(c) = created {
                commands.entity(entity).insert(c);
            }
        }
        // Slots no view drew this frame are free for the next PSF.
        let unused: Vec<usize> = state.slots.iter().filter(|(_, r)| !r.used).map(|(k, _)| *k).collect();
        for key in unused {
            if let Some(r) = state.slots.remove(&key) {
                if r.owned {
                    atlas.remove(r.slot);
                }
                frame.slots_freed += 1;
                released.push(r);
            }
        }
        frame.atlas_slots = atlas.occupied();
        frame.atlas_capacity = atlas.capacity();
        frame.atlas_bytes = atlas.memory_bytes();
    });
    drop(released);
    if let Err(e) = done
        && warned.insert(e.clone())
    {
        warn!("windshield glare pass: {e}");
    }
    report.set(frame);
}

/// The per-view pass: records the view's instanced draws into its HDR
/// target, in a debug group and a diagnostics time span.
fn glare_pass(
    view: ViewQuery<(&ExtractedView, &ViewTarget, &GlarePassView)>,
    mut ctx: RenderContext,
    work: Res<PluginWork>,
) {
    let _span = work.span();
    let (extracted, target, pass) = view.into_inner();
    if pass.0.draw_count() == 0 {
        return;
    }
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "windshield/glare_pass");
    let encoder = ctx.command_encoder();
    encoder.push_debug_group("windshield:glare_pass");
    let v = extracted.viewport.as_vec4().to_array();
    pass.0.encode(encoder, target.main_texture_view(), Some(v), None);
    encoder.pop_debug_group();
    span.end(ctx.command_encoder());
}
