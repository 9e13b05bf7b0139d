//! The env step's hot path (`step_into`) does not allocate: counted with a global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use envs::{ENV_NAMES, EnvOptions, Step, make};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised thread-local Cell,
// which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn step_into_does_not_allocate() {
    for name in ENV_NAMES {
        // No terminations, so no resets inside the measured loop.
        let opts = EnvOptions {
            terminate_when_unhealthy: false,
            ..EnvOptions::default()
        };
        let mut env = make(name, &opts).unwrap();
        env.reset(Some(1));
        let dim = env.act_dim();
        let actions: Vec<Vec<f64>> = (0..101)
            .map(|k| {
                (0..dim)
                    .map(|i| ((k * 7 + i * 3) as f64 * 0.37).sin())
                    .collect()
            })
            .collect();
        let mut step = Step::default();
        env.step_into(&actions[0], &mut step).unwrap(); // sizes the obs buffer once
        let before = allocations();
        for a in &actions[1..] {
            env.step_into(a, &mut step).unwrap();
        }
        let during = allocations() - before;
        assert_eq!(during, 0, "{name}: {during} allocations in 100 steps");
        assert_eq!(step.obs.len(), env.obs_dim());
        // The counter works: the allocating path is seen.
        let before = allocations();
        let s = env.step(&actions[1]).unwrap();
        assert!(allocations() > before && s.obs.len() == env.obs_dim());
    }
}
