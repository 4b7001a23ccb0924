//! A PSF per frame must not allocate: after a first call has sized the
//! buffers, `Propagator::psf_into` makes no heap allocation (counted by a
//! global allocator that wraps the system one), on one thread and on two.
//! Only the threads doing the work count (the calling thread and the
//! pool's: the test harness's own threads allocate when they please), and
//! every pool thread has run a job before the count starts: a thread still
//! starting up allocates its own bookkeeping, and a pool's workers stop
//! counting before it is dropped: a thread that exits allocates too.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use windshield_optics::{AmplitudeMask, Field, Grid, Method, Propagation, Propagator, Psf, masks};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations count (const-initialised: reading
    /// it never allocates).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The allocations of 5 calls of `psf` after one that sizes its buffers.
fn steady_allocations(mut psf: impl FnMut()) -> usize {
    psf();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..5 {
        psf();
    }
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn psf_into_does_not_allocate_in_steady_state() {
    let n = 256;
    let (amp, pitch) = masks::default_patch(n);
    let mask = Field::<f64>::try_from_amplitude(Grid::try_new(n, pitch).unwrap(), &amp).unwrap().cast::<f32>();
    let real = AmplitudeMask::from_real_field(&mask).expect("an amplitude mask");
    let prop = Propagation::try_new(550e-9, 0.7).unwrap();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.broadcast(|_| COUNTED.with(|c| c.set(true)));
        COUNTED.with(|c| c.set(true));
        pool.install(|| {
            let mut p = Propagator::<f32>::new(n).unwrap();
            let mut out = Psf::empty(n);
            let start = ALLOCATIONS.load(Ordering::Relaxed);
            p.psf_into(&mask, prop, Method::Fresnel, &mut out).unwrap();
            assert!(ALLOCATIONS.load(Ordering::Relaxed) > start, "the counter sees the first call size its buffers");
            for method in [Method::Fresnel, Method::Fraunhofer] {
                let made = steady_allocations(|| _ = p.psf_into(&mask, prop, method, &mut out).unwrap());
                assert_eq!(made, 0, "{threads} thread(s), {method:?}: {made} allocations in 5 PSFs");
                // The real mask's row pass, in the same buffers.
                let made = steady_allocations(|| _ = p.amplitude_psf_into(&real, prop, method, &mut out).unwrap());
                assert_eq!(made, 0, "{threads} thread(s), {method:?}, amplitude mask: {made} allocations in 5 PSFs");
            }
        });
        // A dropped pool's workers exit later, on their own time, and a
        // thread's exit frees and allocates (crossbeam-epoch's thread
        // handle hands its garbage bag to the global queue): under load that
        // fell inside the next pool's count, as one allocation that was not
        // the transform's. The workers stop counting before the pool goes.
        pool.broadcast(|_| COUNTED.with(|c| c.set(false)));
        COUNTED.with(|c| c.set(false));
    }
}
