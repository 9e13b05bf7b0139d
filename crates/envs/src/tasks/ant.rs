//! Ant-v4: walk forward on four legs without flipping or jumping.
//!
//! * obs = `qpos[2..15]` (13: height, quaternion w x y z, 8 joints) ++ qvel (14) — 27 dims — and,
//!   with contact forces (the default here, the v2 layout the expert data uses),
//!   ++ clip(cfrc_ext, −1, 1) of all 14 bodies, world included (84) — 111 dims.
//! * reward = Δx_torso/dt + 1·[healthy or terminate_when_unhealthy] − 0.5·Σa²
//!   (− 5e-4·Σ clip(cfrc_ext, −1, 1)² with contact forces). x_torso is the torso's `xpos`, read
//!   straight after stepping (from the last forward evaluation inside `mj_step`).
//! * healthy ⇔ all of (qpos, qvel) finite and 0.2 ≤ `qpos[2]` ≤ 1.0 (inclusive)
//! * reset noise U(−0.1, 0.1) on all 15 qpos (quaternion included; `mj_forward` normalises it),
//!   0.1·N(0, 1) on qvel.

use mujoco_sys::{Data, Model};
use rand_pcg::Pcg64;

use super::clip;
use crate::numpy;
use crate::sim::{Task, add_normal, add_uniform};

pub const FRAME_SKIP: usize = 5;
const CONTACT_COST_WEIGHT: f64 = 5e-4;

pub struct Ant {
    torso: usize,
    contact_forces: bool,
    /// Scratch for the clipped, squared contact forces.
    squares: Vec<f64>,
}

impl Ant {
    /// `contact_forces`: Gymnasium's `use_contact_forces`.
    pub fn new(model: &Model, contact_forces: bool) -> Option<Ant> {
        Some(Ant {
            torso: model.body_id("torso")?,
            contact_forces,
            squares: Vec::with_capacity(6 * model.nbody()),
        })
    }

    fn clipped_forces(data: &Data) -> impl Iterator<Item = f64> + '_ {
        data.cfrc_ext()
            .iter()
            .flatten()
            .map(|&f| clip(f, -1.0, 1.0))
    }
}

impl Task for Ant {
    fn obs_dim(&self, model: &Model) -> usize {
        let base = model.nq() - 2 + model.nv();
        if self.contact_forces {
            base + 6 * model.nbody()
        } else {
            base
        }
    }
    fn observe(&self, data: &Data, out: &mut Vec<f64>) {
        out.extend_from_slice(&data.qpos()[2..]);
        out.extend_from_slice(data.qvel());
        if self.contact_forces {
            out.extend(Self::clipped_forces(data));
        }
    }
    fn position(&self, data: &Data) -> [f64; 2] {
        let p = data.xpos()[self.torso];
        [p[0], p[1]]
    }
    fn healthy(&self, data: &Data) -> Option<bool> {
        let finite = data.qpos().iter().chain(data.qvel()).all(|s| s.is_finite());
        let z = data.qpos()[2];
        Some(finite && (0.2..=1.0).contains(&z))
    }
    fn ctrl_cost_weight(&self) -> f64 {
        0.5
    }
    fn healthy_reward(&self) -> f64 {
        1.0
    }
    fn needs_contact_forces(&self) -> bool {
        self.contact_forces
    }
    fn contact_cost(&mut self, data: &Data) -> f64 {
        if !self.contact_forces {
            return 0.0;
        }
        self.squares.clear();
        self.squares
            .extend(Self::clipped_forces(data).map(|f| f * f));
        CONTACT_COST_WEIGHT * numpy::sum(&self.squares)
    }
    fn reset_noise(&self, rng: &mut Pcg64, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, -0.1, 0.1);
        add_normal(rng, qvel, 0.1);
    }
}
