//! `threads::pin_global_pool`: rayon's global pool made with a CPU per
//! worker (a binary of its own: the global pool is built once a process).

use windshield_optics::threads::{PoolError, allowed_cpus, pin_global_pool};

#[test]
fn the_global_pool_gets_a_cpu_per_worker_once() {
    let cpus = allowed_cpus();
    pin_global_pool(0).expect("the first build of the global pool");
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(rayon::current_num_threads(), workers);
    let mut masks = rayon::broadcast(|ctx| (ctx.index(), allowed_cpus()));
    masks.sort();
    for (i, mask) in masks {
        let expected = if workers >= 2 && workers <= cpus.len() { vec![cpus[i]] } else { cpus.clone() };
        assert_eq!(mask, expected, "global worker {i}");
    }
    // rayon builds its global pool once: a second call says so.
    assert!(matches!(pin_global_pool(0), Err(PoolError::Build(_))));
}
