//! Hopper-v4: hop forward on one leg without falling.
//!
//! * obs (11) = `qpos[1..6]` (height, torso angle, thigh, leg, foot) ++ clip(qvel, −10, 10)
//! * reward = Δx/dt + 1·[healthy or terminate_when_unhealthy] − 1e-3·Σa²
//! * healthy ⇔ all(−100 < s < 100) for s = (`qpos[2..]`, qvel) (unclipped), `qpos[1]` > 0.7 and
//!   −0.2 < `qpos[2]` < 0.2 (all strict)
//! * reset noise U(−0.005, 0.005) on every qpos, then every qvel.

use mujoco_sys::{Data, Model};
use rand_pcg::Pcg64;

use super::clip;
use crate::sim::{Task, add_uniform};

pub const FRAME_SKIP: usize = 4;

pub struct Hopper;

/// Hopper's state window: every entry of (qpos[2..], qvel) strictly inside (−100, 100).
fn healthy_state(data: &Data) -> bool {
    let state = data.qpos()[2..].iter().chain(data.qvel());
    state.into_iter().all(|&s| -100.0 < s && s < 100.0)
}

impl Task for Hopper {
    fn obs_dim(&self, model: &Model) -> usize {
        model.nq() - 1 + model.nv()
    }
    fn observe(&self, data: &Data, out: &mut Vec<f64>) {
        out.extend_from_slice(&data.qpos()[1..]);
        out.extend(data.qvel().iter().map(|&v| clip(v, -10.0, 10.0)));
    }
    fn position(&self, data: &Data) -> [f64; 2] {
        [data.qpos()[0], 0.0]
    }
    fn healthy(&self, data: &Data) -> Option<bool> {
        let q = data.qpos();
        let (z, angle) = (q[1], q[2]);
        let healthy_z = 0.7 < z && z < f64::INFINITY;
        let healthy_angle = -0.2 < angle && angle < 0.2;
        Some(healthy_state(data) && healthy_z && healthy_angle)
    }
    fn ctrl_cost_weight(&self) -> f64 {
        1e-3
    }
    fn healthy_reward(&self) -> f64 {
        1.0
    }
    fn reset_noise(&self, rng: &mut Pcg64, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, -5e-3, 5e-3);
        add_uniform(rng, qvel, -5e-3, 5e-3);
    }
}
