//! Worker pools for the transforms: a rayon pool whose workers each keep a
//! CPU of their own.
//!
//! Why pin. A propagator splits each pass into one range per worker, so a
//! pass is only as fast as the slower worker's start. When a pool has been
//! idle (its workers asleep, as between one frame's PSF and the next, or
//! between a benchmark's contenders), the worker that picks up the call
//! wakes the second with its share, and Linux places a thread woken by a
//! busy thread on the waker's own CPU when it judges the caches shared
//! (wake-affine placement). The second worker then queues behind the first
//! until the scheduler moves it, and on a two-core KVM guest (AMD EPYC,
//! 2026-12-17) that took 2.2–2.4 ms (median of 50, after 5–20 ms idle):
//! longer than half of a 1024² PSF's pass, so the first worker often did
//! both halves and two threads ran a PSF 1.03–1.07× faster than one. With each
//! worker pinned to its own CPU the second share started after 0.03–0.07
//! ms in the same test. Back-to-back calls never showed it: the workers
//! were still spinning when the next call came.
//!
//! Pinning is only done where it cannot crowd workers: with at most as many
//! workers as CPUs the process may run on, worker `i` gets the `i`-th of
//! them. More workers than CPUs, or a platform without thread affinity,
//! gives an ordinary pool. The price: a pinned worker cannot leave a CPU
//! that other work keeps busy, so on a loaded machine an ordinary pool
//! (`rayon::ThreadPoolBuilder`) may do better.

/// Why a pool could not be made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PoolError {
    /// `threads` above [`MAX_THREADS`].
    TooManyThreads { threads: usize },
    /// rayon refused the pool (the operating system's message).
    Build(String),
}

impl std::fmt::Display for PoolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoolError::TooManyThreads { threads } => {
                write!(f, "threads = {threads} is invalid: must be between 0 (all CPUs) and {MAX_THREADS}")
            }
            PoolError::Build(e) => write!(f, "the worker pool could not be made: {e}"),
        }
    }
}

impl std::error::Error for PoolError {}

/// The most workers a pool takes.
pub const MAX_THREADS: usize = 1024;

/// The CPUs this process may run on, in ascending order (its affinity
/// mask); empty where the platform does not say.
pub fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: `set` is a plain bit set that sched_getaffinity fills for
        // the calling thread (pid 0) within the size it is given.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
                return Vec::new();
            }
            (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
        }
    }
    #[cfg(not(target_os = "linux"))]
    Vec::new()
}

/// A pool of `threads` workers (0: rayon's default, one per CPU available
/// to the process), worker `i` pinned
/// to the `i`-th allowed CPU where there are at least as many CPUs as
/// workers (see the module docs); otherwise an ordinary rayon pool. A
/// worker whose pinning the system refuses runs unpinned.
pub fn pinned_pool(threads: usize) -> Result<rayon::ThreadPool, PoolError> {
    builder(threads)?.build().map_err(|e| PoolError::Build(e.to_string()))
}

/// Makes rayon's global pool as [`pinned_pool`] makes its own: for an
/// application whose CPU work (the plugin's CPU PSFs among it) runs on the
/// global pool. Call it before anything uses that pool; an error if
/// something already has (rayon builds the global pool once).
pub fn pin_global_pool(threads: usize) -> Result<(), PoolError> {
    builder(threads)?.build_global().map_err(|e| PoolError::Build(e.to_string()))
}

fn builder(threads: usize) -> Result<rayon::ThreadPoolBuilder, PoolError> {
    if threads > MAX_THREADS {
        return Err(PoolError::TooManyThreads { threads });
    }
    let cpus = allowed_cpus();
    // 0 is rayon's own default, std's available parallelism (which heeds
    // the affinity mask and a container's CPU quota); not
    // rayon::current_num_threads(), which would build the global pool.
    let workers = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()).min(MAX_THREADS),
        t => t,
    };
    let builder = rayon::ThreadPoolBuilder::new().num_threads(workers);
    Ok(if workers >= 2 && workers <= cpus.len() {
        builder.start_handler(move |i| {
            pin_current_thread(cpus[i]);
        })
    } else {
        builder
    })
}

/// Pins the calling thread to `cpu`; false where the system refused.
pub fn pin_current_thread(cpu: usize) -> bool {
    #[cfg(target_os = "linux")]
    {
        if cpu >= libc::CPU_SETSIZE as usize {
            return false;
        }
        // SAFETY: as in `allowed_cpus`; the set names one CPU below
        // CPU_SETSIZE (checked above).
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpu;
        false
    }
}

/// The CPU the calling thread runs on now, where the platform says.
pub fn current_cpu() -> Option<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sched_getcpu takes no arguments and returns −1 on failure.
        let cpu = unsafe { libc::sched_getcpu() };
        usize::try_from(cpu).ok()
    }
    #[cfg(not(target_os = "linux"))]
    None
}
