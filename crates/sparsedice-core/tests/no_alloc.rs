//! After the first update (which builds the buffers), a one-thread update allocates nothing.

mod support;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use sparsedice_core::{Algo, BatchNorm, HyperParams};
use support::*;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn steady_state_update_does_not_allocate() {
    for (algo, bn) in [
        (Algo::ValueDice, BatchNorm::None),
        (Algo::SparseDice, BatchNorm::None),
        (Algo::SparseDice, BatchNorm::Hidden),
        (Algo::Bc, BatchNorm::None),
    ] {
        let hp = HyperParams {
            batch_norm: bn,
            ..hp()
        };
        let mut l = learner(algo, &hp, 1);
        let d = Data::new(0);
        let batch = d.batch();
        l.update(&batch).expect("first update");
        let before = ALLOCS.load(Ordering::Relaxed);
        for _ in 0..3 {
            l.update(&batch).expect("update");
        }
        let n = ALLOCS.load(Ordering::Relaxed) - before;
        assert_eq!(n, 0, "{algo:?} {bn:?}: {n} allocations in 3 updates");
    }
}
