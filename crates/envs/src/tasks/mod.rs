//! The four locomotion tasks, Gymnasium v4 semantics (`gymnasium/envs/mujoco/*_v4.py`).

pub mod ant;
pub mod half_cheetah;
pub mod hopper;
pub mod walker2d;

/// `clip(x, lo, hi)` as NumPy does it (NaN stays NaN).
pub(crate) fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    x.clamp(lo, hi)
}
