//! The PSF cache of one windshield: per source, what its PSF was computed
//! for, the PSF, and the task computing the next one.

use crate::maths::GlarePsf;
use crate::settings::{PsfSettings, SourceSpectrumKind, Windshield};
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use bevy::tasks::Task;
use std::sync::Arc;
use windshield_optics::OpticsError;

/// What a PSF was computed for: recompute when it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PsfInputs {
    pub glass_uv_m: Vec2,
    pub incidence_rad: f32,
    pub azimuth_rad: f32,
    pub spectrum: SourceSpectrumKind,
    pub settings: PsfSettings,
}

/// One source's cache entry.
pub(crate) struct SourceRecord {
    pub inputs: PsfInputs,
    pub psf: Option<Arc<GlarePsf>>,
    pub task: Option<Task<Result<GlarePsf, OpticsError>>>,
    /// Its PSF is being computed in one of the cache's [`PsfBatch`]es.
    pub batched: bool,
    pub stale: bool,
}

/// Several sources' PSFs computed by one task, the GPU transforms batched.
pub(crate) struct PsfBatch {
    pub sources: Vec<Entity>,
    pub task: Task<Vec<Result<GlarePsf, OpticsError>>>,
}

/// The PSFs of one windshield's sources (on its camera, made by the plugin).
#[derive(Component, Default)]
pub struct PsfCache {
    pub(crate) sources: HashMap<Entity, SourceRecord>,
    /// GPU PSF batches running: their sources (in order) and the task.
    pub(crate) batches: Vec<PsfBatch>,
    /// Warnings already logged (each once).
    pub(crate) warned: HashSet<String>,
}

impl PsfCache {
    /// The PSF cached for `source`, if one is done.
    pub fn psf(&self, source: Entity) -> Option<&Arc<GlarePsf>> {
        self.sources.get(&source).and_then(|r| r.psf.as_ref())
    }

    /// Keeps a cache entry for `source` (new ones stale), marked stale when
    /// its inputs moved past the tolerances or its patch was swept.
    pub(crate) fn track(&mut self, source: Entity, inputs: PsfInputs, swept: bool, settings: &Windshield) {
        let record = self.sources.entry(source).or_insert_with(|| SourceRecord {
            inputs,
            psf: None,
            task: None,
            batched: false,
            stale: true,
        });
        record.refresh(inputs, swept, settings);
    }
}

impl SourceRecord {
    /// Marks it stale when its inputs moved past the tolerances or its
    /// patch was swept.
    fn refresh(&mut self, inputs: PsfInputs, swept: bool, settings: &Windshield) {
        let moved = (self.inputs.glass_uv_m - inputs.glass_uv_m).length() > 0.25 * settings.pupil_diameter_m
            || (self.inputs.incidence_rad - inputs.incidence_rad).abs() > settings.incidence_tolerance_rad
            || self.inputs.spectrum != inputs.spectrum
            || self.inputs.settings != inputs.settings;
        if moved || swept {
            self.inputs = inputs;
            self.stale = true;
        }
    }
}
