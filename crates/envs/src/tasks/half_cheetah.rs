//! HalfCheetah-v4: run forward; never terminates.
//!
//! * obs (17) = `qpos[1..9]` ++ qvel (not clipped)
//! * reward = Δx/dt − 0.1·Σa²
//! * reset noise U(−0.1, 0.1) on qpos, 0.1·N(0, 1) on qvel.

use mujoco_sys::{Data, Model};
use rand_pcg::Pcg64;

use crate::sim::{Task, add_normal, add_uniform};

pub const FRAME_SKIP: usize = 5;

pub struct HalfCheetah;

impl Task for HalfCheetah {
    fn obs_dim(&self, model: &Model) -> usize {
        model.nq() - 1 + model.nv()
    }
    fn observe(&self, data: &Data, out: &mut Vec<f64>) {
        out.extend_from_slice(&data.qpos()[1..]);
        out.extend_from_slice(data.qvel());
    }
    fn position(&self, data: &Data) -> [f64; 2] {
        [data.qpos()[0], 0.0]
    }
    fn healthy(&self, _data: &Data) -> Option<bool> {
        None
    }
    fn ctrl_cost_weight(&self) -> f64 {
        0.1
    }
    fn healthy_reward(&self) -> f64 {
        0.0
    }
    fn reset_noise(&self, rng: &mut Pcg64, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, -0.1, 0.1);
        add_normal(rng, qvel, 0.1);
    }
}
