//! How closely a saved policy's mode actions match the expert's on the demonstrations, in three
//! parts: the examples the run trained on, the dropped steps of the same trajectories, and the
//! file's other trajectories. The gap between the first and the other two is the overfitting
//! that sparse demonstrations invite (paper §3); returns alone do not show where it comes from.
//!
//! Error of one state: `‖tanh μ(s) − a*‖²`, summed over action dimensions, in the learner's
//! [−1, 1] action space; each part reports the mean over its states.

use crate::config::Config;
use crate::error::{Result, TrainError};
use crate::expert::{Selected, encode_obs, select};
use crate::policy::{PolicyFile, action_affine};
use crate::registry::EnvRegistry;
use demos::Normalizer;
use envs::Env;
use serde::Serialize;
use std::collections::HashSet;
use std::path::Path;

/// One part of the demonstrations.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartError {
    /// `kept`, `dropped` (same trajectories) or `other` (trajectories the run did not use).
    pub part: &'static str,
    pub states: usize,
    /// Mean squared action error (summed over dimensions); NaN when the part is empty
    /// (`null` in JSON, `–` in the text table).
    pub mse: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ActionError {
    pub env_step: u64,
    pub eval_return_mean: Option<f64>,
    pub parts: Vec<PartError>,
}

impl ActionError {
    pub fn part(&self, name: &str) -> Option<&PartError> {
        self.parts.iter().find(|p| p.part == name)
    }
}

/// The names of `Partition::part`'s indices.
pub const PART_NAMES: [&str; 3] = ["kept", "dropped", "other"];

/// Which part of a run's demonstration file each step is: 0 kept (an example the learner was
/// given), 1 dropped (a step of a chosen trajectory the sampler left out), 2 other (a
/// trajectory the run did not choose).
struct Partition {
    kept: HashSet<(usize, usize)>,
    /// File trajectory → its position among the chosen ones.
    chosen_pos: Vec<Option<usize>>,
}

impl Partition {
    fn new(sel: &Selected) -> Self {
        Partition {
            kept: sel.set.origin().iter().copied().collect(),
            chosen_pos: (0..sel.all.len())
                .map(|i| sel.chosen_idx.iter().position(|&c| c == i))
                .collect(),
        }
    }

    fn part(&self, traj: usize, t: usize) -> usize {
        match self.chosen_pos.get(traj).copied().flatten() {
            Some(c) if self.kept.contains(&(c, t)) => 0,
            Some(_) => 1,
            None => 2,
        }
    }
}

/// One step of the demonstration file, as the learner sees it.
pub struct DemoStep<'a> {
    /// Trajectory index in the file, and step.
    pub traj: usize,
    pub t: usize,
    /// Index into [`PART_NAMES`].
    pub part: usize,
    /// The normalized observation with its absorbing indicator (the policy's input).
    pub obs: &'a [f32],
    /// The expert's action mapped into [−1, 1] (the policy's output space).
    pub action: &'a [f64],
}

/// Calls `f` on every step of every trajectory of the run's demonstration file, with its
/// part (kept, dropped, other) under the run's own selection.
pub fn visit_steps(
    sel: &Selected,
    env: &dyn Env,
    norm: &Normalizer,
    mut f: impl FnMut(&DemoStep<'_>) -> Result<()>,
) -> Result<()> {
    let partition = Partition::new(sel);
    let (center, half) = action_affine(env);
    let mut raw = vec![0.0f64; env.obs_dim()];
    let mut obs = vec![0.0f32; env.obs_dim() + 1];
    let mut action = vec![0.0f64; env.act_dim()];
    for (i, traj) in sel.all.iter().enumerate() {
        for t in 0..traj.len() {
            for (r, &x) in raw.iter_mut().zip(traj.state(t)) {
                *r = f64::from(x);
            }
            encode_obs(&raw, norm, &mut obs)?;
            for (((o, &a), &c), &h) in action
                .iter_mut()
                .zip(traj.action(t))
                .zip(&center)
                .zip(&half)
            {
                *o = (f64::from(a) - c) / h;
            }
            f(&DemoStep {
                traj: i,
                t,
                part: partition.part(i, t),
                obs: &obs,
                action: &action,
            })?;
        }
    }
    Ok(())
}

/// The action error of `policy` on the demonstrations of the run in `run_dir` (its
/// `config.yaml` says which file, trajectories and sampler; paths in it are relative to the
/// working directory, as when the run was started).
pub fn action_error(run_dir: &Path, policy: &Path, registry: &EnvRegistry) -> Result<ActionError> {
    let cfg = Config::load(&run_dir.join("config.yaml"))?;
    let env = registry.make(&cfg.env, &cfg.env_options)?;
    let pf = PolicyFile::load(policy)?;
    if pf.obs_dim != env.obs_dim() || pf.act_dim != env.act_dim() {
        return Err(TrainError::Policy {
            path: policy.to_path_buf(),
            message: format!(
                "{}-dim obs and {}-dim actions, but the run's env `{}` has {} and {}",
                pf.obs_dim,
                pf.act_dim,
                cfg.env,
                env.obs_dim(),
                env.act_dim()
            ),
        });
    }
    let sel = select(&cfg, env.as_ref())?;
    let mut act = vec![0.0f32; pf.act_dim];
    // [kept, dropped, other]: (sum of errors, states)
    let mut acc = [(0.0f64, 0usize); 3];
    visit_steps(&sel, env.as_ref(), &pf.normalizer, |step| {
        pf.actor.mode(step.obs, &mut act);
        let err: f64 = act
            .iter()
            .zip(step.action)
            .map(|(&u, &target)| (f64::from(u) - target).powi(2))
            .sum();
        if !err.is_finite() {
            return Err(TrainError::Policy {
                path: policy.to_path_buf(),
                message: format!(
                    "non-finite action at step {} of trajectory {}",
                    step.t, step.traj
                ),
            });
        }
        acc[step.part].0 += err;
        acc[step.part].1 += 1;
        Ok(())
    })?;
    let parts = PART_NAMES
        .into_iter()
        .zip(acc)
        .map(|(part, (sum, n))| PartError {
            part,
            states: n,
            mse: if n == 0 { f64::NAN } else { sum / n as f64 },
        })
        .collect();
    Ok(ActionError {
        env_step: pf.env_step,
        eval_return_mean: pf.eval_return_mean,
        parts,
    })
}
