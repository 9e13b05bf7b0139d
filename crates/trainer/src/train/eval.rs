//! Evaluation: a metrics row closed at an evaluation step, the rollouts on the second core,
//! the row and the policy files written when they are done; and `trainer eval`.

use super::Run;
use crate::error::{Result, TrainError};
use crate::metrics::{LOSS_COLUMNS, Row};
use crate::policy::{self, PolicyFile, Rollouts};
use crate::registry::EnvRegistry;
use envs::Env;
use indicatif::ProgressBar;
use sparsedice_core::Actor;
use std::path::Path;
use std::thread::ScopedJoinHandle;

/// What an evaluation thread hands back: its env, and the evaluated actor's rollouts with the
/// raw actor's when the evaluated one is its average.
pub(super) type EvalOutput = (
    Box<dyn Env>,
    std::result::Result<(Rollouts, Option<Rollouts>), policy::RolloutError>,
);

/// A metrics row waiting for its evaluation (running on the second core).
pub(super) struct PendingEval<'s> {
    pub row: Row,
    pub actor: Actor,
    /// The actor itself when `actor` is its average (kept beside it in `policies/`).
    pub raw_actor: Option<Actor>,
    pub handle: ScopedJoinHandle<'s, EvalOutput>,
}

impl Run {
    /// Close the metrics interval at the current step: a row without its evaluation yet.
    pub(super) fn take_row(&mut self) -> Row {
        let wall = self.wall_s();
        let iv = std::mem::take(&mut self.state.interval);
        let dt = wall - self.state.interval_start_wall_s;
        self.state.interval_start_wall_s = wall;
        let n = iv.updates;
        // Over every update of the interval (BC reports ν's loss as 0).
        let per_update = |col: &str| {
            let k = LOSS_COLUMNS[2..].iter().position(|&c| c == col);
            (n > 0).then(|| k.map_or(0.0, |k| iv.loss_sums[k]) / n as f64)
        };
        Row {
            env_step: self.state.env_step,
            update: self.learner.updates(),
            episodes: self.state.episodes,
            train_return_mean: (iv.train_episodes > 0)
                .then(|| iv.train_return_sum / iv.train_episodes as f64),
            eval: Default::default(),
            eval_raw_return_mean: None,
            nu_loss: per_update("nu_loss"),
            pi_loss: per_update("pi_loss"),
            env_warnings: iv.env_warnings,
            updates_per_s: if dt > 0.0 { n as f64 / dt } else { 0.0 },
            wall_s: wall,
            losses: iv
                .loss_sums
                .iter()
                .zip(&iv.loss_counts)
                .map(|(&sum, &c)| (c > 0).then(|| sum / c as f64))
                .collect(),
        }
    }

    /// Whether the evaluation at `env_step` also goes to `policies/` (`policy_interval`).
    pub(super) fn keeps_policy_at(&self, env_step: u64) -> bool {
        let every = self.cfg.policy_interval;
        every > 0 && env_step.is_multiple_of(every)
    }

    /// Wait for the pending evaluation, write its row and the policy files.
    pub(super) fn finish_eval(
        &mut self,
        p: PendingEval<'_>,
        eval_env: &mut Option<Box<dyn Env>>,
        pb: &ProgressBar,
    ) -> Result<f64> {
        let (env, result) = p
            .handle
            .join()
            .map_err(|_| self.diverged("evaluation thread panicked".into()))?;
        *eval_env = Some(env);
        let (rollouts, raw) = result.map_err(|e| self.diverged(e.to_string()))?;
        let mut row = p.row;
        row.eval = rollouts.summary();
        row.env_warnings += rollouts.warnings;
        if let Some(raw) = raw {
            row.eval_raw_return_mean = Some(raw.summary().return_mean);
            row.env_warnings += raw.warnings;
        }
        if !row.eval.return_mean.is_finite() {
            return Err(self.diverged(format!("evaluation return is {}", row.eval.return_mean)));
        }
        self.metrics.write(&row)?;
        self.losses.write_losses(&row)?;
        let ret = row.eval.return_mean;
        let mut pf = self.policy_file(&p.actor, Some(ret));
        pf.env_step = row.env_step;
        pf.update = row.update;
        if self.state.best_eval_return.is_none_or(|b| ret > b) {
            self.state.best_eval_return = Some(ret);
            pf.save(&self.dir.file("policy_best.json"))?;
        }
        pf.save(&self.dir.file("policy.json"))?;
        if self.keeps_policy_at(row.env_step) {
            let dir = self.dir.file("policies");
            std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
            pf.save(&dir.join(format!("policy-{:08}.json", row.env_step)))?;
            // The actor itself too, so that other averages can be built and evaluated later
            // from the same run (`eval_return_mean` is its own evaluation).
            if let Some(raw) = &p.raw_actor {
                let mut rf = self.policy_file(raw, row.eval_raw_return_mean);
                (rf.env_step, rf.update) = (row.env_step, row.update);
                rf.save(&dir.join(format!("policy-raw-{:08}.json", row.env_step)))?;
            }
        }
        let msg = format!(
            "step {} | eval {:.1} ± {:.1} (len {:.0}) | best {:.1} | {:.0} upd/s",
            row.env_step,
            ret,
            row.eval.return_std,
            row.eval.length_mean,
            self.state.best_eval_return.unwrap_or(ret),
            row.updates_per_s
        );
        if pb.is_hidden() {
            if self.log {
                eprintln!("{msg}");
            }
        } else {
            pb.set_message(format!("eval {ret:.1} | {:.0} upd/s", row.updates_per_s));
            pb.println(msg);
        }
        Ok(ret)
    }
}

/// Roll a saved policy out (`trainer eval`).
pub fn eval_policy(
    policy_path: &Path,
    env_name: Option<&str>,
    episodes: usize,
    seed: u64,
    env_options: &envs::EnvOptions,
    registry: &EnvRegistry,
) -> Result<Rollouts> {
    let pf = PolicyFile::load(policy_path)?;
    let name = env_name.unwrap_or(&pf.env);
    let mut env = registry.make(name, env_options)?;
    if env.obs_dim() != pf.obs_dim || env.act_dim() != pf.act_dim {
        return Err(TrainError::Policy {
            path: policy_path.to_path_buf(),
            message: format!(
                "trained on {} ({}-dim obs, {}-dim actions) but `{name}` has {} and {}",
                pf.env_id,
                pf.obs_dim,
                pf.act_dim,
                env.obs_dim(),
                env.act_dim()
            ),
        });
    }
    policy::evaluate(&pf.actor, env.as_mut(), &pf.normalizer, episodes, seed).map_err(|e| {
        TrainError::Policy {
            path: policy_path.to_path_buf(),
            message: e.to_string(),
        }
    })
}
