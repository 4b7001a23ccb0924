//! The pinned worker pools (`threads::pinned_pool`): each worker on a CPU of
//! its own where the process has enough, an ordinary pool otherwise, bad
//! sizes refused by name, and the same PSF bits on any pool.

use windshield_optics::threads::{MAX_THREADS, PoolError, allowed_cpus, current_cpu, pinned_pool};
use windshield_optics::{Field, Grid, HELIUM_D_M, Method, Propagation, Propagator, Psf, masks};

/// Each worker's affinity mask, read on the worker itself.
fn worker_masks(pool: &rayon::ThreadPool) -> Vec<(usize, Vec<usize>, Option<usize>)> {
    let mut masks = pool.broadcast(|ctx| (ctx.index(), allowed_cpus(), current_cpu()));
    masks.sort();
    masks
}

#[test]
fn workers_each_get_their_own_cpu_where_there_are_enough() {
    let cpus = allowed_cpus();
    if cpus.len() < 2 {
        eprintln!("skipped: this process may run on {} CPU(s)", cpus.len());
        return;
    }
    let pool = pinned_pool(2).expect("a pool of two");
    let masks = worker_masks(&pool);
    assert_eq!(masks.len(), 2);
    for (i, (index, mask, now)) in masks.iter().enumerate() {
        assert_eq!(*index, i);
        assert_eq!(mask, &vec![cpus[i]], "worker {i} is pinned to the {i}-th allowed CPU");
        assert_eq!(*now, Some(cpus[i]), "worker {i} runs there");
    }
    // 0 asks for rayon's default count, each worker pinned where the
    // allowed CPUs are enough.
    let all = worker_masks(&pinned_pool(0).expect("the default count"));
    let default = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(all.len(), default);
    if default <= cpus.len() {
        let expected: Vec<Vec<usize>> = cpus[..default].iter().map(|&c| vec![c]).collect();
        assert_eq!(all.into_iter().map(|(_, m, _)| m).collect::<Vec<_>>(), expected);
    }
}

#[test]
fn more_workers_than_cpus_and_single_workers_are_left_unpinned() {
    let cpus = allowed_cpus();
    for threads in [1, cpus.len() + 1] {
        let pool = pinned_pool(threads).expect("a pool");
        let masks = worker_masks(&pool);
        assert_eq!(masks.len(), threads);
        for (_, mask, _) in masks {
            assert_eq!(mask, cpus, "{threads} worker(s) on {} CPU(s): each may run on all", cpus.len());
        }
    }
}

#[test]
fn too_many_threads_are_refused_by_name() {
    let e = pinned_pool(MAX_THREADS + 1).expect_err("refused");
    assert_eq!(e, PoolError::TooManyThreads { threads: MAX_THREADS + 1 });
    let text = e.to_string();
    assert!(text.contains("threads = 1025") && text.contains("between 0") && text.contains("1024"), "{text}");
}

#[test]
fn a_psf_has_the_same_bits_on_a_pinned_pool_as_on_one_thread() {
    let n = 256;
    let (amp, pitch) = masks::default_patch(n);
    let amp: Vec<f32> = amp.iter().map(|&a| a as f32).collect();
    let mask = Field::try_from_amplitude(Grid::try_new(n, pitch).expect("grid"), &amp).expect("mask");
    let prop = Propagation::try_new(HELIUM_D_M, 0.7).expect("propagation");
    let run = |pool: rayon::ThreadPool| {
        pool.install(|| {
            let mut propagator = Propagator::<f32>::new(n).expect("propagator");
            let mut out = Psf::empty(n);
            propagator.psf_into(&mask, prop, Method::Fresnel, &mut out).expect("psf");
            out
        })
    };
    let one = run(pinned_pool(1).expect("one"));
    let two = run(pinned_pool(2).expect("two"));
    assert_eq!(one, two, "the split into ranges does not change a bit");
}
