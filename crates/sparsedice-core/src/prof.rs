//! Cheap wall-clock accounting of the update's phases (for `updatebench`), and a count of
//! the GEMM floating-point operations.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

pub const PHASES: [&str; 12] = [
    "noise+inputs",
    "actor fwd",
    "nu fwd",
    "nu unit bwd (δ2, δ1, ∂f/∂x)",
    "target fwd",
    "reductions (terms)",
    "upstreams",
    "actor bwd",
    "orth reg",
    "gp 2nd order",
    "nu param grads",
    "sum shards + adam + polyak",
];

/// Seconds spent per phase (shard 0's view for the parallel phases).
#[derive(Clone, Debug, Default)]
pub struct Prof {
    pub secs: [f64; PHASES.len()],
}

impl Prof {
    /// Adds the time since `*t` to phase `i` and restarts the clock.
    #[inline]
    pub fn lap(&mut self, i: usize, t: &mut Instant) {
        let now = Instant::now();
        self.secs[i] += (now - *t).as_secs_f64();
        *t = now;
    }
}

static FLOPS: AtomicU64 = AtomicU64::new(0);

#[inline]
pub fn count_flops(n: u64) {
    FLOPS.fetch_add(n, Ordering::Relaxed);
}

/// GEMM flops (2·m·n·k per product) since the process started, all threads.
pub fn flops() -> u64 {
    FLOPS.load(Ordering::Relaxed)
}
