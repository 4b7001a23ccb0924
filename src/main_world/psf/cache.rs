//! The PSF cache of one windshield: per source, what its PSF was computed
//! for, the PSF, and the task computing the next one.

use super::sweep_residue::SweepResidue;
use crate::gpu::PendingEdge;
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
    /// The reach's doublings for this source (see [`SourceRecord::reach_level`]).
    pub reach_level: u8,
}

/// The most doublings of `Windshield::glare_reach_rad` a bright source gets
/// (6.4° → 12.8° → 20°, the reach's limit).
pub(crate) const MAX_REACH_LEVEL: u8 = 2;

/// One source's cache entry.
pub(crate) struct SourceRecord {
    pub inputs: PsfInputs,
    pub psf: Option<Arc<GlarePsf>>,
    pub task: Option<Task<Result<GlarePsf, OpticsError>>>,
    /// Its PSF is being computed in one of the cache's [`PsfBatch`]es.
    pub batched: bool,
    pub stale: bool,
    /// How many times its reach was doubled because its drawn glare was
    /// still visible at the reach (a bright source's streak); never lowered
    /// while it stays in view.
    pub reach_level: u8,
    /// Which record of this source it is: a source that leaves the view and
    /// comes back gets a new record and a new generation, so that a batch
    /// started for the old one cannot hand it a PSF of old inputs.
    pub generation: u64,
    /// How many times a wiper swept its glass point while it was in view.
    pub sweeps: u32,
    /// The reach and sweeps of the PSF being computed, and of the one held.
    pub started: EdgeKey,
    pub held: EdgeKey,
    /// The latest measured edge and peak (see [`PsfCache::edge_and_peak_sr`]).
    pub edge: Option<(MeasuredEdge, EdgeKey)>,
}

/// A PSF's edge over its peak and its brightest drawn sample (sr⁻¹), as
/// measured with it: on the CPU, or on their way back from the GPU.
#[derive(Debug, Clone)]
pub(crate) enum MeasuredEdge {
    Known([f32; 2]),
    Pending(Arc<PendingEdge>),
}

impl MeasuredEdge {
    /// The values, once they are on the CPU.
    pub fn get(&self) -> Option<[f32; 2]> {
        match self {
            MeasuredEdge::Known(v) => Some(*v),
            MeasuredEdge::Pending(p) => p.get(),
        }
    }
}

/// What a PSF's edge and peak were measured for: its reach's doublings,
/// the sweeps of its glass point before it, and the residue they left
/// there.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct EdgeKey {
    pub reach_level: u8,
    pub sweeps: u32,
    pub residue: SweepResidue,
}

impl EdgeKey {
    /// Whether an edge measured at this key judges a PSF started at `later`,
    /// and the factor its brightness takes there: 1 at the same reach with
    /// no sweep between; after sweeps, the factor the residue they left
    /// gives the streaks ([`SweepResidue::glare_factor`]); `None` at
    /// another reach, or where the sweeps changed the residue otherwise
    /// than by a factor (measure again).
    pub fn judges(&self, later: &EdgeKey) -> Option<f32> {
        if self.reach_level != later.reach_level {
            return None;
        }
        if self.sweeps == later.sweeps {
            return Some(1.0);
        }
        self.residue.glare_factor(&later.residue)
    }
}

/// Several sources' PSFs computed by one task, the GPU transforms batched.
pub(crate) struct PsfBatch {
    /// Each source with the generation of the record it was started for.
    pub sources: Vec<(Entity, u64)>,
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
    /// The generation the next new record gets.
    next_generation: u64,
}

/// Whether a PSF warning is to be logged (see [`PsfCache::note_warning`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Warning {
    /// First seen: log it.
    New,
    /// First seen, and the last one logged: log it and say so.
    Last,
    /// Seen before, or past the limit.
    Seen,
}

/// Distinct PSF warnings a windshield logs (and keeps) at most: a failure
/// that recurs with new values each time (a source moving along the glass)
/// neither floods the log nor grows the set.
pub(crate) const MAX_WARNINGS: usize = 32;

impl PsfCache {
    /// Remembers `message` and says whether to log it: each once, the
    /// first [`MAX_WARNINGS`] only.
    pub(crate) fn note_warning(&mut self, message: &str) -> Warning {
        if self.warned.len() >= MAX_WARNINGS || self.warned.contains(message) {
            return Warning::Seen;
        }
        self.warned.insert(message.to_string());
        if self.warned.len() == MAX_WARNINGS { Warning::Last } else { Warning::New }
    }

    /// Sources with a cache entry (those in view, hidden ones included).
    pub fn sources_tracked(&self) -> usize {
        self.sources.len()
    }

    /// GPU batches running.
    pub fn batches_running(&self) -> usize {
        self.batches.len()
    }

    /// Distinct warnings kept (at most 32).
    pub fn warnings_kept(&self) -> usize {
        self.warned.len()
    }

    /// How many times a wiper swept `source`'s glass point while it was in
    /// view (`None` for a source not tracked).
    pub fn sweeps(&self, source: Entity) -> Option<u32> {
        self.sources.get(&source).map(|r| r.sweeps)
    }

    /// The PSF cached for `source`, if one is done.
    pub fn psf(&self, source: Entity) -> Option<&Arc<GlarePsf>> {
        self.sources.get(&source).and_then(|r| r.psf.as_ref())
    }

    /// Keeps a cache entry for `source` (new ones stale), marked stale when
    /// its inputs moved past the tolerances or its patch was swept (`swept`
    /// is asked at the source's reach level: a wider reach's PSF may read
    /// more of the glass).
    pub(crate) fn track(
        &mut self,
        source: Entity,
        inputs: PsfInputs,
        swept: impl Fn(u8) -> bool,
        settings: &Windshield,
    ) {
        let next = &mut self.next_generation;
        let record = self.sources.entry(source).or_insert_with(|| {
            *next += 1;
            SourceRecord {
                inputs,
                psf: None,
                task: None,
                batched: false,
                stale: true,
                reach_level: 0,
                generation: *next,
                sweeps: 0,
                started: EdgeKey::default(),
                held: EdgeKey::default(),
                edge: None,
            }
        });
        let inputs = PsfInputs { reach_level: record.reach_level, ..inputs };
        record.refresh(inputs, swept(record.reach_level), settings);
    }

    /// The record a batch result for `(source, generation)` belongs to: None
    /// when the source left the view since (its result is dropped), even if
    /// it came back with a new record.
    pub(crate) fn awaiting(&mut self, source: Entity, generation: u64) -> Option<&mut SourceRecord> {
        self.sources.get_mut(&source).filter(|r| r.generation == generation)
    }

    /// Drops the batches no current record waits on (dropping a task
    /// cancels it): their sources all left the view.
    pub(crate) fn drop_orphan_batches(&mut self) {
        let sources = &self.sources;
        self.batches.retain(|b| b.sources.iter().any(|(e, g)| sources.get(e).is_some_and(|r| r.generation == *g)));
    }

    /// The edge over peak and the brightest sample (sr⁻¹) last measured for
    /// `source`'s held PSF's reach, the brightest scaled by what the sweeps
    /// since did to the residue: what judges whether its reach widens, on
    /// the CPU path and the GPU path alike.
    ///
    /// A PSF is measured when it is the first at its reach, or the first
    /// since a sweep changed the residue at its glass point otherwise than
    /// by a factor ([`SourceRecord::measures_edge`], [`EdgeKey::judges`]):
    /// one that stays on the GPU brings these back then only; the PSFs in
    /// between, as the source moves along the glass and the wipers pass,
    /// use the latest, on the CPU too, so that both paths widen the same
    /// reaches in the same frames. Both are maxima over
    /// speckle: between glass points a quarter pupil apart they vary by
    /// tens of per cent, and their product (the edge's brightness) stayed
    /// within a factor 3.2 over 30 cm of the built-in glass (multi-scale
    /// default, every 5 mm), so the latest measurement judges the reach as
    /// well as a new one would. A sweep at one point scales the streaks'
    /// brightness as the square of the deposit it leaves, within 1.5 % (see
    /// [`SweepResidue`]); the edge over peak is a ratio of two such
    /// brightnesses and keeps.
    pub fn edge_and_peak_sr(&self, source: Entity) -> Option<[f32; 2]> {
        let r = self.sources.get(&source)?;
        let (edge, key) = r.edge.as_ref()?;
        let factor = key.judges(&r.held)?;
        edge.get().map(|[edge_over_peak, peak_sr]| [edge_over_peak, peak_sr * factor])
    }

    /// Asks for `source`'s PSF again with its reach doubled, up to
    /// [`MAX_REACH_LEVEL`] (its next `track` marks it stale), when `drawn`
    /// is its latest PSF and nothing newer is being computed: the glare is
    /// judged every frame, and a PSF still drawn while its wider successor
    /// computes must not widen it again.
    pub(crate) fn widen(&mut self, source: Entity, drawn: &Arc<GlarePsf>) {
        if let Some(r) = self.sources.get_mut(&source)
            && r.reach_level < MAX_REACH_LEVEL
            && r.inputs.reach_level == r.reach_level
            && r.task.is_none()
            && !r.batched
            && r.psf.as_ref().is_some_and(|p| Arc::ptr_eq(p, drawn))
        {
            r.reach_level += 1;
        }
    }
}

impl SourceRecord {
    /// The key of a PSF started now, `residue` the wipers' deposits at its
    /// glass point.
    pub(crate) fn key(&self, residue: SweepResidue) -> EdgeKey {
        EdgeKey { reach_level: self.inputs.reach_level, sweeps: self.sweeps, residue }
    }

    /// Whether the latest measured edge judges a PSF started at `key`
    /// ([`EdgeKey::judges`]).
    pub(crate) fn edge_judges(&self, key: &EdgeKey) -> bool {
        self.edge.as_ref().is_some_and(|(_, k)| k.judges(key).is_some())
    }

    /// Whether a PSF started at `key` is to bring its edge and peak back:
    /// no measurement judges it, and its reach can still widen (the edge
    /// judges nothing else: at [`MAX_REACH_LEVEL`] a resident PSF reads
    /// nothing back).
    pub(crate) fn measures_edge(&self, key: &EdgeKey) -> bool {
        self.inputs.reach_level < MAX_REACH_LEVEL && !self.edge_judges(key)
    }

    /// Marks it stale when its inputs moved past the tolerances or its
    /// patch was swept.
    fn refresh(&mut self, inputs: PsfInputs, swept: bool, settings: &Windshield) {
        let moved = (self.inputs.glass_uv_m - inputs.glass_uv_m).length()
            > settings.glass_tolerance_pupils * settings.pupil_diameter_m
            || (self.inputs.incidence_rad - inputs.incidence_rad).abs() > settings.incidence_tolerance_rad
            || self.inputs.spectrum != inputs.spectrum
            || self.inputs.settings != inputs.settings
            || self.inputs.reach_level != inputs.reach_level;
        self.sweeps = self.sweeps.wrapping_add(swept as u32);
        if moved || swept {
            self.inputs = inputs;
            self.stale = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(u: f32) -> PsfInputs {
        PsfInputs {
            glass_uv_m: Vec2::new(u, 0.3),
            incidence_rad: 0.5,
            azimuth_rad: 0.0,
            spectrum: SourceSpectrumKind::Halogen,
            settings: Windshield::default().psf_settings(),
            reach_level: 0,
        }
    }

    /// A source that leaves the view while its batch runs and comes back
    /// gets a new record: the old batch's result is not its PSF.
    #[test]
    fn a_batch_result_reaches_only_the_record_it_was_started_for() {
        let mut cache = PsfCache::default();
        let s = Entity::from_raw_u32(3).unwrap();
        let settings = Windshield::default();
        cache.track(s, inputs(0.2), |_| false, &settings);
        let first = cache.sources[&s].generation;
        assert!(cache.awaiting(s, first).is_some());
        cache.sources.clear(); // out of view
        assert!(cache.awaiting(s, first).is_none(), "no record: the result is dropped");
        cache.track(s, inputs(0.9), |_| false, &settings);
        let second = cache.sources[&s].generation;
        assert_ne!(first, second);
        assert!(cache.awaiting(s, first).is_none(), "the old batch's result is not the new record's");
        assert!(cache.awaiting(s, second).is_some());
        // Kept while the source stays: tracking it again keeps its generation.
        cache.track(s, inputs(0.9), |_| false, &settings);
        assert_eq!(cache.sources[&s].generation, second);
    }

    /// A source's PSF brings its edge back while its reach can still widen
    /// (its first at a reach, or after a sweep), never at the widest reach:
    /// there the edge judges nothing, and a GPU PSF reads nothing back.
    #[test]
    fn the_edge_is_measured_only_while_the_reach_can_widen() {
        let mut cache = PsfCache::default();
        let s = Entity::from_raw_u32(5).unwrap();
        let settings = Windshield::default();
        cache.track(s, inputs(0.2), |_| false, &settings);
        for level in 0..=MAX_REACH_LEVEL {
            let r = cache.sources.get_mut(&s).unwrap();
            r.reach_level = level;
            r.inputs.reach_level = level;
            r.edge = None;
            let key = r.key(SweepResidue::default());
            assert_eq!(r.measures_edge(&key), level < MAX_REACH_LEVEL, "reach level {level}");
        }
    }

    /// After a sweep the latest edge judges the next PSF where the sweep
    /// scaled the residue, its brightest sample scaled as the deposit
    /// squared; where the sweep streaked clean glass it is measured again.
    #[test]
    fn a_sweep_that_scales_the_residue_needs_no_new_measurement() {
        let glass = windshield_optics::wiper::WiperSystem::night_after_rain(24301);
        let c = glass.default_patch_center_m();
        let uv = Vec2::new(c[0] as f32, c[1] as f32);
        let mut cache = PsfCache::default();
        let s = Entity::from_raw_u32(7).unwrap();
        let settings = Windshield::default();
        cache.track(s, PsfInputs { glass_uv_m: uv, ..inputs(0.2) }, |_| false, &settings);
        let residue = SweepResidue::at(&glass, uv);
        let r = cache.sources.get_mut(&s).unwrap();
        let measured = r.key(residue);
        assert!(r.measures_edge(&measured), "the first PSF is measured");
        r.edge = Some((MeasuredEdge::Known([0.01, 500.0]), measured));
        r.held = measured;
        assert_eq!(cache.edge_and_peak_sr(s), Some([0.01, 500.0]));
        // The wipers pass: the same deposits, then ones 1.5 times as large.
        let r = cache.sources.get_mut(&s).unwrap();
        r.sweeps += 1;
        let same = r.key(residue);
        assert!(!r.measures_edge(&same), "a sweep that left the deposit as it was");
        let mut scaled = residue;
        scaled.scale_for_test(1.5);
        let later = r.key(scaled);
        assert!(!r.measures_edge(&later), "a sweep that scaled the deposit");
        r.held = later;
        let [edge, peak] = cache.edge_and_peak_sr(s).unwrap();
        assert_eq!(edge, 0.01, "the edge over peak keeps");
        assert!((peak - 500.0 * 2.25).abs() < 1e-2, "the peak scales as the deposit squared: {peak}");
        // A sweep over clean glass: measured again.
        let r = cache.sources.get_mut(&s).unwrap();
        r.edge = Some((MeasuredEdge::Known([0.01, 500.0]), r.key(SweepResidue::default())));
        r.sweeps += 1;
        let streaked = r.key(residue);
        assert!(r.measures_edge(&streaked), "clean glass streaked");
    }

    /// Each warning once; past the limit none, and the set stays bounded
    /// (it grew by one per failing recompute before).
    #[test]
    fn warnings_are_logged_once_and_bounded() {
        let mut cache = PsfCache::default();
        assert_eq!(cache.note_warning("a"), Warning::New);
        assert_eq!(cache.note_warning("a"), Warning::Seen);
        for i in 1..MAX_WARNINGS - 1 {
            assert_eq!(cache.note_warning(&format!("failure {i}")), Warning::New);
        }
        assert_eq!(cache.note_warning("the last one"), Warning::Last);
        for i in 0..1000 {
            assert_eq!(cache.note_warning(&format!("value {i}")), Warning::Seen);
        }
        assert_eq!(cache.warned.len(), MAX_WARNINGS);
    }
}
