//! Cheap wall-clock accounting of the update's phases (for `updatebench`), and a count of
//! the GEMM floating-point operations.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The phases of one update that the profiler times, in update order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    NoiseInputs = 0,
    ActorFwd = 1,
    NuFwd = 2,
    NuUnitBwd = 3,
    TargetFwd = 4,
    Reductions = 5,
    Upstreams = 6,
    ActorBwd = 7,
    OrthReg = 8,
    Gp2ndOrder = 9,
    NuParamGrads = 10,
    ReduceAdamPolyak = 11,
    DacBackup = 12,
    DacDisc = 13,
    DacReward = 14,
    DacCritic = 15,
    DacActor = 16,
    DacAdamPolyak = 17,
}

/// [`Phase`]s' labels, by `phase as usize`.
pub const PHASES: [&str; 18] = [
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
    "dac: state backup",
    "dac: disc loss, GP, grads",
    "dac: rewards (disc fwd)",
    "dac: critic loss, grads",
    "dac: actor loss, grads",
    "dac: adam + polyak + checks",
];

/// Seconds and GEMM flops spent per phase (shard 0's view for the parallel phases).
#[derive(Clone, Debug, Default)]
pub struct Prof {
    pub secs: [f64; PHASES.len()],
    /// Exact with one thread (the flop counter is process-wide).
    pub flops: [u64; PHASES.len()],
}

/// A running lap clock.
pub struct Clock {
    t: Instant,
    f: u64,
}

impl Clock {
    pub fn start() -> Self {
        Clock {
            t: Instant::now(),
            f: flops(),
        }
    }
}

impl Prof {
    /// Adds the time and flops since the clock's last lap to `phase`.
    #[inline]
    pub fn lap(&mut self, phase: Phase, c: &mut Clock) {
        let i = phase as usize;
        let (now, f) = (Instant::now(), flops());
        self.secs[i] += (now - c.t).as_secs_f64();
        self.flops[i] += f - c.f;
        c.t = now;
        c.f = f;
    }

    pub fn add(&mut self, other: &Prof) {
        for i in 0..PHASES.len() {
            self.secs[i] += other.secs[i];
            self.flops[i] += other.flops[i];
        }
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
