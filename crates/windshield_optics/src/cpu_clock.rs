//! The CPU time of the calling thread, for cost counters that must count
//! work and not waiting: a thread blocked on a GPU readback or on another
//! thread's task spends no CPU time. Linux reads
//! `clock_gettime(CLOCK_THREAD_CPUTIME_ID)` (POSIX.1-2008); elsewhere the
//! span falls back to wall-clock time, which counts waits too.

use std::time::Instant;

/// The calling thread's CPU time so far, seconds, where the system keeps it.
pub fn thread_cpu_time_s() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `t` is a valid, writable timespec for the call's duration.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        if rc == 0 {
            return Some(t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9);
        }
    }
    None
}

/// A span of work on one thread: its CPU time where the system keeps it,
/// else its wall-clock time. Read it on the thread that started it.
#[derive(Debug, Clone, Copy)]
pub struct CpuSpan {
    cpu_start_s: Option<f64>,
    wall_start: Instant,
}

impl CpuSpan {
    /// Starts a span now.
    pub fn start() -> Self {
        Self { cpu_start_s: thread_cpu_time_s(), wall_start: Instant::now() }
    }

    /// Seconds of the thread's CPU time since [`CpuSpan::start`] (wall-clock
    /// seconds where the system keeps no thread clock).
    pub fn elapsed_s(&self) -> f64 {
        match (self.cpu_start_s, thread_cpu_time_s()) {
            (Some(a), Some(b)) => (b - a).max(0.0),
            _ => self.wall_start.elapsed().as_secs_f64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_thread_spends_cpu_time_and_a_sleeping_one_almost_none() {
        let span = CpuSpan::start();
        let mut x = 0u64;
        let until = Instant::now() + std::time::Duration::from_millis(30);
        while Instant::now() < until {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        let busy = span.elapsed_s();
        assert!(busy > 0.005, "30 ms of spinning counted {busy} s");
        let span = CpuSpan::start();
        std::thread::sleep(std::time::Duration::from_millis(30));
        let slept = span.elapsed_s();
        if thread_cpu_time_s().is_some() {
            assert!(slept < 0.01, "30 ms of sleep counted {slept} s of CPU");
        }
    }
}
