//! PSFs on the GPU: the adapter's capabilities checked once (and again if
//! the render device is recreated), and a context the PSF jobs share to
//! run the WGSL Fresnel/far-field transform ([`crate::gpu::GpuPsf`]) on
//! Bevy's own device and queue, from the async compute pool. Where the
//! adapter cannot, a `warn!` and the CPU path.

use crate::gpu::{GlareBaker, GpuKernels, GpuMultiScale, GpuPsf, GpuResidue, MAX_N, MAX_WORKGROUP_N, ParamStage};
use bevy::prelude::*;
use bevy::render::renderer::{RenderAdapter, RenderAdapterInfo, RenderDevice, RenderQueue};
use std::sync::{Arc, Mutex};

/// What the capability check found (a resource of the main world, present
/// once a render device exists).
#[derive(Resource, Clone, Debug, PartialEq, Eq)]
pub struct GpuPsfSupport {
    /// The adapter's name.
    pub adapter: String,
    /// Whether it is a software rasteriser (then `Auto` keeps the CPU).
    pub software: bool,
    /// Why PSFs cannot run on it, if they cannot.
    pub missing: Option<String>,
}

/// The spectral XYZ sum at N = [`MAX_N`]: 16 bytes a sample.
const LARGEST_BINDING_BYTES: u64 = (MAX_N * MAX_N * 16) as u64;

/// Bytes of the residue pass's uniform array (its patches' parameters).
const RESIDUE_UNIFORM_BYTES: u64 = crate::gpu::residue::BATCH_BYTES as u64;

/// The limits the GPU PSFs need (src/gpu/fft.wgsl, src/gpu/psf.rs): two
/// N-point complex f32 rows in workgroup memory at N = [`MAX_WORKGROUP_N`],
/// 256 invocations per workgroup, and the largest buffer they bind whole:
/// the spectral far field's XYZ sum, one `vec4<f32>` per sample at
/// N = [`MAX_N`] (64 MiB at 2048²; a batch's complex field stays at or
/// below 32 MiB there: one field a batch at 2048²); and the most storage
/// buffers one pass binds, the multi-scale foreshortening's six (its
/// batch's uniforms, statistics, the glass grid, the view, X Y Z, R G B);
/// and the residue pass's uniform block of a dispatch's patches (26 688
/// bytes).
pub fn check_limits(limits: &wgpu::Limits, compute_shaders: bool) -> Result<(), String> {
    if !compute_shaders {
        return Err("the adapter has no compute shaders".into());
    }
    let need = [
        (
            "max_compute_workgroup_storage_size",
            limits.max_compute_workgroup_storage_size as u64,
            (2 * MAX_WORKGROUP_N * 8) as u64,
        ),
        ("max_compute_invocations_per_workgroup", limits.max_compute_invocations_per_workgroup as u64, 256),
        ("max_storage_buffer_binding_size", limits.max_storage_buffer_binding_size, LARGEST_BINDING_BYTES),
        ("max_buffer_size", limits.max_buffer_size, LARGEST_BINDING_BYTES),
        ("max_storage_buffers_per_shader_stage", limits.max_storage_buffers_per_shader_stage as u64, 6),
        // The residue's uniform array of a dispatch's patches.
        ("max_uniform_buffer_binding_size", limits.max_uniform_buffer_binding_size as u64, RESIDUE_UNIFORM_BYTES),
    ];
    for (name, have, want) in need {
        if have < want {
            return Err(format!("{name} is {have}, the GPU PSFs need {want}"));
        }
    }
    Ok(())
}

/// PSFs one GPU plan of side `n` batches: 16 MiB of complex f32 data (with
/// the mask, intensity and readback buffers, 48 MiB of device memory), at
/// most 16: 16 at 256², 8 at 512², 2 at 1024², 1 at 2048².
pub(crate) fn psf_batch(n: usize) -> usize {
    ((16 << 20) / (n * n * 8).max(1)).clamp(1, 16)
}

/// Planned sizes kept at once. A plan holds its batch's device buffers (48
/// MiB); an app that switches presets keeps the sizes it used last, not one
/// plan per size it ever used.
pub(crate) const MAX_GPU_PLANS: usize = 2;

/// The most recently used plans, by side: the least recently used goes when
/// a new size comes (a job still running on it keeps it until it is done).
pub(crate) struct PlanCache<P> {
    /// Least recently used first.
    plans: Vec<(usize, Arc<Mutex<P>>)>,
}

impl<P> Default for PlanCache<P> {
    fn default() -> Self {
        Self { plans: Vec::new() }
    }
}

impl<P> PlanCache<P> {
    /// The plan of side `n`, made by `make` if it is not kept.
    pub(crate) fn get_or_make(
        &mut self,
        n: usize,
        make: impl FnOnce() -> Result<P, String>,
    ) -> Result<Arc<Mutex<P>>, String> {
        if let Some(i) = self.plans.iter().position(|(k, _)| *k == n) {
            let entry = self.plans.remove(i);
            let plan = entry.1.clone();
            self.plans.push(entry);
            return Ok(plan);
        }
        let plan = Arc::new(Mutex::new(make()?));
        if self.plans.len() >= MAX_GPU_PLANS {
            self.plans.remove(0);
        }
        self.plans.push((n, plan.clone()));
        Ok(plan)
    }

    /// The sides kept, least recently used first.
    pub(crate) fn sides(&self) -> Vec<usize> {
        self.plans.iter().map(|(n, _)| *n).collect()
    }
}

/// The device's kernels, its queue and the planned [`GpuPsf`]s, shared by
/// jobs.
pub(crate) struct GpuContext {
    kernels: GpuKernels,
    queue: wgpu::Queue,
    plans: Mutex<PlanCache<GpuPsf>>,
    /// The wiper state on the device and its patch buffers (made on the
    /// first mask made there). Locked inside a plan's lock, never around one.
    residue: Mutex<Option<GpuResidue>>,
    /// Σ p² of the inscribed 2×2-supersampled disc per side, for the
    /// transmitted fraction of masks that never reach the CPU.
    disc_sums: Mutex<Vec<(usize, f64)>>,
    /// The bake of GPU PSFs into their atlas slots (made on first use).
    baker: Mutex<Option<GlareBaker>>,
    /// The multi-scale PSF's buffers (made on first use). Locked around
    /// the residue's lock, never inside it.
    multiscale: Mutex<Option<GpuMultiScale>>,
    /// The staging buffers of a submission's uniforms, kept from one
    /// submission to the next. Locked inside every other lock but the
    /// baker's.
    stage: Mutex<Option<ParamStage>>,
    /// Set by [`GpuPsfContext::fail_next_gpu_job`]: the next scoped job
    /// makes one invalid call (tests of the fallback).
    fail_next: std::sync::atomic::AtomicBool,
}

impl GpuContext {
    /// The N×N plan (made on first use), or why there is none.
    pub(crate) fn plan(&self, n: usize) -> Result<(Arc<Mutex<GpuPsf>>, &wgpu::Queue), String> {
        let mut plans = self.plans.lock().map_err(|_| "GPU plan cache poisoned".to_string())?;
        // A plan whose buffers could not be made (out of memory, a limit)
        // is not kept: wgpu reports it through the scope, not the call.
        let plan = plans.get_or_make(n, || {
            self.scoped(|| {
                let mut plan = GpuPsf::new_batched(&self.kernels, n, psf_batch(n))?;
                // Each pass timed where the device has timestamp queries
                // (Bevy asks for every feature the adapter has).
                plan.enable_timestamps(&self.queue);
                Ok(plan)
            })
        })?;
        Ok((plan, &self.queue))
    }

    /// Runs `work` on the N×N plan, locked, inside [`GpuContext::scoped`].
    pub(crate) fn with_plan<R>(
        &self,
        n: usize,
        work: impl FnOnce(&GpuPsf, &wgpu::Queue) -> Result<R, String>,
    ) -> Result<R, String> {
        self.scoped(|| {
            let (plan, queue) = self.plan(n)?;
            let plan = plan.lock().map_err(|_| "GPU plan poisoned".to_string())?;
            work(&plan, queue)
        })
    }

    /// The device the kernels run on.
    pub(crate) fn device(&self) -> &wgpu::Device {
        self.kernels.device()
    }

    /// Runs `work` on the device's [`GpuResidue`] (made on first use).
    pub(crate) fn with_residue<R>(&self, work: impl FnOnce(&mut GpuResidue) -> R) -> Result<R, String> {
        let mut residue = self.residue.lock().map_err(|_| "GPU residue poisoned".to_string())?;
        Ok(work(residue.get_or_insert_with(|| GpuResidue::new(&self.kernels))))
    }

    /// Runs `work` on the device's glare baker.
    pub(crate) fn with_baker<R>(&self, work: impl FnOnce(&mut GlareBaker) -> R) -> Result<R, String> {
        let mut baker = self.baker.lock().map_err(|_| "GPU glare baker poisoned".to_string())?;
        Ok(work(baker.get_or_insert_with(|| GlareBaker::new(&self.kernels))))
    }

    /// Runs `work` with the device's [`ParamStage`] (made on first use),
    /// empty: what an earlier `work` staged and did not submit is dropped.
    pub(crate) fn with_stage<R>(&self, work: impl FnOnce(&mut ParamStage) -> R) -> Result<R, String> {
        let mut stage = self.stage.lock().map_err(|_| "GPU parameter stage poisoned".to_string())?;
        let stage = stage.get_or_insert_with(|| ParamStage::new(&self.kernels));
        stage.clear();
        Ok(work(stage))
    }

    /// Runs `work` on the device's [`GpuMultiScale`] and [`GpuResidue`]
    /// (made on first use).
    pub(crate) fn with_multiscale<R>(
        &self,
        work: impl FnOnce(&mut GpuMultiScale, &mut GpuResidue, &wgpu::Queue) -> R,
    ) -> Result<R, String> {
        let mut multiscale = self.multiscale.lock().map_err(|_| "GPU multi-scale PSF poisoned".to_string())?;
        let multiscale = multiscale.get_or_insert_with(|| GpuMultiScale::new(&self.kernels));
        self.with_residue(|residue| work(multiscale, residue, &self.queue))
    }

    /// Σ p² over `masks::disc(n, n, 2)`, computed once per side.
    pub(crate) fn disc_sum(&self, n: usize) -> f64 {
        let mut sums = self.disc_sums.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, s)) = sums.iter().find(|(k, _)| *k == n) {
            return *s;
        }
        let sum = windshield_optics::masks::disc(n, n as f64, 2).iter().map(|p| p * p).sum();
        if sums.len() >= MAX_GPU_PLANS {
            sums.remove(0);
        }
        sums.push((n, sum));
        sum
    }

    /// Runs `work` with the device's out-of-memory and validation errors
    /// captured (wgpu error scopes, on this thread): such an error becomes
    /// `Err`, so that the job falls back to the CPU with a warning, instead
    /// of reaching the device's uncaptured-error handler, which ends the app.
    pub(crate) fn scoped<R>(&self, work: impl FnOnce() -> Result<R, String>) -> Result<R, String> {
        let device = self.kernels.device();
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        if self.fail_next.swap(false, std::sync::atomic::Ordering::Relaxed) {
            // An injected fault: a buffer one byte over the device's limit.
            let _ = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("windshield:psf:injected_fault"),
                size: device.limits().max_buffer_size.saturating_add(1),
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            });
        }
        let result = work();
        // Popped in reverse order of their pushing; on native wgpu the
        // futures are ready at once.
        let validation = bevy::tasks::block_on(validation.pop());
        let oom = bevy::tasks::block_on(oom.pop());
        match validation.or(oom) {
            Some(e) => Err(format!("the GPU reported an error: {e}")),
            None => result,
        }
    }
}

impl GpuPsfContext {
    /// The PSF sides with a GPU plan kept now (at most two).
    pub fn planned_sides(&self) -> Vec<usize> {
        self.0.plans.lock().map(|p| p.sides()).unwrap_or_default()
    }

    /// Makes the next GPU PSF job fail inside its error scope (an invalid
    /// buffer request), to test that it ends in one warning and CPU PSFs.
    #[cfg(feature = "test-utils")]
    pub fn fail_next_gpu_job(&self) {
        self.0.fail_next.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// The device the PSF jobs use, present when the check passed (remove it to
/// keep every PSF on the CPU).
#[derive(Resource, Clone)]
pub struct GpuPsfContext(pub(crate) Arc<GpuContext>);

/// Checks the render device whenever it appears or is replaced.
pub(crate) fn detect_gpu(
    mut commands: Commands,
    device: Option<Res<RenderDevice>>,
    queue: Option<Res<RenderQueue>>,
    adapter: Option<Res<RenderAdapter>>,
    info: Option<Res<RenderAdapterInfo>>,
    work: Res<crate::stats::PluginWork>,
) {
    let _span = work.span();
    let (Some(device), Some(queue), Some(adapter), Some(info)) = (device, queue, adapter, info) else { return };
    if !device.is_changed() {
        return;
    }
    let compute = adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS);
    let missing = check_limits(&device.limits(), compute).err();
    let software = info.device_type == wgpu::DeviceType::Cpu;
    if let Some(why) = &missing {
        warn!("windshield diffraction: PSFs stay on the CPU, the GPU ({}) cannot run them: {why}", info.name);
        commands.remove_resource::<GpuPsfContext>();
    } else {
        let device = device.wgpu_device().clone();
        let queue: wgpu::Queue = (****queue).clone();
        let kernels = GpuKernels::new(&device);
        commands.insert_resource(GpuPsfContext(Arc::new(GpuContext {
            kernels,
            queue,
            plans: Mutex::default(),
            residue: Mutex::default(),
            disc_sums: Mutex::default(),
            baker: Mutex::default(),
            multiscale: Mutex::default(),
            stage: Mutex::default(),
            fail_next: Default::default(),
        })));
    }
    commands.insert_resource(GpuPsfSupport { adapter: info.name.clone(), software, missing });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_capabilities_are_named() {
        let good = wgpu::Limits::default();
        assert_eq!(check_limits(&good, true), Ok(()));
        assert!(check_limits(&good, false).unwrap_err().contains("compute shaders"));
        let small = wgpu::Limits { max_compute_workgroup_storage_size: 8192, ..good.clone() };
        assert!(check_limits(&small, true).unwrap_err().contains("max_compute_workgroup_storage_size is 8192"));
        // The spectral path binds 64 MiB at 2048²: a device that allows only
        // the 32 MiB of one complex field is refused, by name.
        let mib32 = wgpu::Limits { max_storage_buffer_binding_size: 32 << 20, ..good.clone() };
        let e = check_limits(&mib32, true).unwrap_err();
        assert!(e.contains("max_storage_buffer_binding_size is 33554432") && e.contains("67108864"), "{e}");
        let small_buffers = wgpu::Limits { max_buffer_size: 48 << 20, ..good.clone() };
        assert!(check_limits(&small_buffers, true).unwrap_err().contains("max_buffer_size"));
        let five = wgpu::Limits { max_storage_buffers_per_shader_stage: 5, ..good.clone() };
        let e = check_limits(&five, true).unwrap_err();
        assert!(e.contains("max_storage_buffers_per_shader_stage is 5, the GPU PSFs need 6"), "{e}");
        let uniform16k = wgpu::Limits { max_uniform_buffer_binding_size: 16 << 10, ..good.clone() };
        let e = check_limits(&uniform16k, true).unwrap_err();
        assert!(e.contains("max_uniform_buffer_binding_size is 16384, the GPU PSFs need 26688"), "{e}");
        let webgl = wgpu::Limits::downlevel_webgl2_defaults();
        assert!(check_limits(&webgl, true).is_err(), "WebGL2 limits cannot run the FFT");
    }

    /// Sizes used in turn keep the two latest plans; a kept one is reused,
    /// not remade; a failed make keeps nothing; a plan still held by a job
    /// outlives its eviction.
    #[test]
    fn the_plan_cache_keeps_the_two_latest_sizes() {
        let mut cache = PlanCache::<usize>::default();
        let mut made = 0;
        let get = |cache: &mut PlanCache<usize>, n: usize, made: &mut usize| {
            cache.get_or_make(n, || {
                *made += 1;
                Ok(n)
            })
        };
        let held = get(&mut cache, 256, &mut made).unwrap();
        get(&mut cache, 512, &mut made).unwrap();
        get(&mut cache, 256, &mut made).unwrap();
        assert_eq!(made, 2, "a kept plan is reused");
        get(&mut cache, 1024, &mut made).unwrap();
        assert_eq!(cache.sides(), vec![256, 1024], "512, used least recently, went");
        for n in [64, 128, 256, 512, 1024, 2048, 64, 128] {
            get(&mut cache, n, &mut made).unwrap();
            assert!(cache.sides().len() <= MAX_GPU_PLANS);
        }
        assert_eq!(*held.lock().unwrap(), 256, "a job's plan lives while it is held");
        assert!(cache.get_or_make(4096, || Err("too large".into())).is_err());
        assert_eq!(cache.sides(), vec![64, 128], "a failed plan keeps nothing");
    }
}
