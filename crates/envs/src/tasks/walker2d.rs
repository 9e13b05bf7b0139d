//! Walker2d-v4: walk forward on two legs without falling.
//!
//! * obs (17) = `qpos[1..9]` ++ clip(qvel, −10, 10)
//! * reward = Δx/dt + 1·[healthy or terminate_when_unhealthy] − 1e-3·Σa²
//! * healthy ⇔ 0.8 < `qpos[1]` < 2.0 and −1 < `qpos[2]` < 1 (strict)
//! * reset noise U(−0.005, 0.005) on every qpos, then every qvel.

use mujoco_sys::{Data, Model};
use rand_pcg::Pcg64;

use super::clip;
use crate::sim::{Task, add_uniform};

pub const FRAME_SKIP: usize = 4;

pub struct Walker2d;

impl Task for Walker2d {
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
        Some(0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0)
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
