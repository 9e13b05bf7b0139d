//! Deterministic evaluation and the exported policy file (`policy.json`): the actor, the
//! observation normalizer and the env it was trained on — all a rollout needs.

use crate::error::{Result, TrainError};
use crate::expert::encode_obs;
use crate::metrics::EvalSummary;
use demos::Normalizer;
use envs::Env;
use serde::{Deserialize, Serialize};
use sparsedice_core::Actor;
use std::path::Path;

pub const POLICY_FORMAT: u32 = 1;

#[derive(Clone, Serialize, Deserialize)]
pub struct PolicyFile {
    pub format: u32,
    /// The config's env name and the env's own id.
    pub env: String,
    pub env_id: String,
    /// Raw observation dim (the actor sees obs_dim + 1: the absorbing indicator).
    pub obs_dim: usize,
    pub act_dim: usize,
    pub algo: String,
    pub env_step: u64,
    pub update: u64,
    pub eval_return_mean: Option<f64>,
    /// In the file as `normalizer_shift` and `normalizer_scale`.
    #[serde(flatten, with = "prefix_normalizer")]
    pub normalizer: Normalizer,
    pub actor: Actor,
}

serde_with::with_prefix!(prefix_normalizer "normalizer_");

impl PolicyFile {
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string(self).map_err(|e| TrainError::Policy {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        crate::atomic::write(path, text.as_bytes())
    }

    pub fn load(path: &Path) -> Result<PolicyFile> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        PolicyFile::from_json(&text, path)
    }

    /// Parse and check a policy file's text (`path` only names it in errors): the format
    /// version, the normalizer's length and the actor's shapes (`obs_dim + 1 → H → H →
    /// 2·act_dim`), so that a file that loads can be rolled out without panicking.
    pub fn from_json(text: &str, path: &Path) -> Result<PolicyFile> {
        let p: PolicyFile = serde_json::from_str(text).map_err(|e| TrainError::Policy {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if p.format != POLICY_FORMAT {
            return Err(TrainError::Policy {
                path: path.to_path_buf(),
                message: format!("format {} (this trainer reads {POLICY_FORMAT})", p.format),
            });
        }
        if p.normalizer.shift.len() != p.obs_dim || p.normalizer.scale.len() != p.obs_dim {
            return Err(TrainError::Policy {
                path: path.to_path_buf(),
                message: format!(
                    "normalizer has {} entries, obs_dim is {}",
                    p.normalizer.shift.len(),
                    p.obs_dim
                ),
            });
        }
        let obs_in = p.obs_dim.checked_add(1).unwrap_or(0);
        p.actor
            .check_shape("actor", obs_in, p.act_dim, None)
            .map_err(|e| TrainError::Policy {
                path: path.to_path_buf(),
                message: format!(
                    "{e} (obs_dim {} + the absorbing indicator, act_dim {}); the file is \
                     corrupt or was edited by hand: use an intact copy",
                    p.obs_dim, p.act_dim
                ),
            })?;
        Ok(p)
    }
}

/// The uniform weight average of saved policies of one run (an average over a window of
/// `policies/` snapshots, as in stochastic weight averaging). See [`weighted_average`].
pub fn average(policies: &[(&Path, PolicyFile)]) -> Result<PolicyFile> {
    weighted_average(policies, &vec![1.0; policies.len()])
}

/// The weighted average `Σ wᵢ θᵢ / Σ wᵢ` of the actor weights of saved policies of one run
/// (e.g. geometric weights over `policy-raw-*` snapshots, which approximate a slower Polyak
/// average after the fact). The weights must be finite, non-negative, one per policy, with a
/// positive sum. The policies must share the env, the normalizer and the actor's shapes; the
/// result takes the last one's env step and update, and no evaluation return. Sums run in
/// f64, in the order given.
pub fn weighted_average(policies: &[(&Path, PolicyFile)], weights: &[f64]) -> Result<PolicyFile> {
    let bad = |message: String| TrainError::Policy {
        path: "<average>".into(),
        message,
    };
    let Some(((first_path, first), _)) = policies.split_first() else {
        return Err(bad("no policy files to average".into()));
    };
    if weights.len() != policies.len() {
        return Err(bad(format!(
            "{} weights for {} policy files: give one weight per file",
            weights.len(),
            policies.len()
        )));
    }
    if let Some((i, w)) = weights
        .iter()
        .enumerate()
        .find(|(_, w)| !w.is_finite() || **w < 0.0)
    {
        return Err(bad(format!(
            "weight {} (for {}) is {w}: weights must be finite and non-negative",
            i + 1,
            policies[i].0.display()
        )));
    }
    if weights.iter().sum::<f64>() <= 0.0 {
        return Err(bad(
            "the weights sum to 0: at least one must be positive".into()
        ));
    }
    for (path, p) in policies {
        let (pa, fa) = (&p.actor, &first.actor);
        let differs = [
            (p.env_id != first.env_id, "env"),
            (p.algo != first.algo, "algo"),
            (p.normalizer != first.normalizer, "observation normalizer"),
            (
                pa.net.dims != fa.net.dims || pa.net.out_bias != fa.net.out_bias,
                "actor network",
            ),
            (
                pa.act_dim != fa.act_dim
                    || pa.log_std_min != fa.log_std_min
                    || pa.log_std_max != fa.log_std_max,
                "actor's action head",
            ),
        ];
        if let Some((_, what)) = differs.iter().find(|(d, _)| *d) {
            return Err(TrainError::Policy {
                path: path.to_path_buf(),
                message: format!(
                    "its {what} differs from {}'s: only snapshots of one run can be averaged",
                    first_path.display()
                ),
            });
        }
    }
    let vectors: Vec<&[f32]> = policies
        .iter()
        .map(|(_, p)| &p.actor.net.data[..])
        .collect();
    let mut out = policies[policies.len() - 1].1.clone();
    out.eval_return_mean = None;
    out.actor.net.data =
        sparsedice_core::actor::weighted_mean(&vectors, weights).map_err(|e| bad(e.to_string()))?;
    Ok(out)
}

/// Result of rolling a policy out.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollouts {
    pub returns: Vec<f64>,
    pub lengths: Vec<usize>,
    pub warnings: u64,
}

impl Rollouts {
    pub fn summary(&self) -> EvalSummary {
        EvalSummary::from_episodes(&self.returns, &self.lengths)
    }
}

/// Why a rollout stopped early.
#[derive(Debug)]
pub enum RolloutError {
    /// The actor produced a non-finite action (a diverged learner).
    NonFinite { episode: usize, step: usize },
    Env {
        episode: usize,
        step: usize,
        source: envs::EnvError,
    },
    /// The env's observation does not fit the normalizer.
    Obs {
        episode: usize,
        step: usize,
        message: String,
    },
}

impl std::fmt::Display for RolloutError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            RolloutError::NonFinite { episode, step } => {
                write!(
                    f,
                    "non-finite action in evaluation episode {episode}, step {step}"
                )
            }
            RolloutError::Env {
                episode,
                step,
                source,
            } => {
                write!(
                    f,
                    "env error in evaluation episode {episode}, step {step}: {source}"
                )
            }
            RolloutError::Obs {
                episode,
                step,
                message,
            } => {
                write!(f, "evaluation episode {episode}, step {step}: {message}")
            }
        }
    }
}

/// `episodes` episodes with the deterministic mode action tanh(μ) and the env's true
/// reward. The env is reseeded with `seed` before the first episode, so every evaluation of a
/// run starts from the same initial states (comparable across training steps).
pub fn evaluate(
    actor: &Actor,
    env: &mut dyn Env,
    norm: &Normalizer,
    episodes: usize,
    seed: u64,
) -> std::result::Result<Rollouts, RolloutError> {
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let (center, half) = action_affine(env);
    let mut obs = vec![0.0f32; od + 1];
    let mut act = vec![0.0f32; ad];
    let mut env_act = vec![0.0f64; ad];
    let mut out = Rollouts {
        // Not `episodes` itself: a count from the command line is no allocation size.
        returns: Vec::with_capacity(episodes.min(1024)),
        lengths: Vec::with_capacity(episodes.min(1024)),
        warnings: 0,
    };
    let mut step = envs::Step::default();
    for episode in 0..episodes {
        let raw = env.reset(if episode == 0 { Some(seed) } else { None });
        let obs_err = |step: usize, e: TrainError| RolloutError::Obs {
            episode,
            step,
            message: e.to_string(),
        };
        encode_obs(&raw, norm, &mut obs).map_err(|e| obs_err(0, e))?;
        let (mut ret, mut len) = (0.0, 0usize);
        loop {
            actor.mode(&obs, &mut act);
            if act.iter().any(|x| !x.is_finite()) {
                return Err(RolloutError::NonFinite { episode, step: len });
            }
            to_env_action(&act, &center, &half, &mut env_act);
            env.step_into(&env_act, &mut step)
                .map_err(|source| RolloutError::Env {
                    episode,
                    step: len,
                    source,
                })?;
            ret += step.reward;
            len += 1;
            out.warnings += u64::from(step.warnings);
            if step.terminated || step.truncated || len >= env.max_episode_steps() {
                break;
            }
            encode_obs(&step.obs, norm, &mut obs).map_err(|e| obs_err(len, e))?;
        }
        out.returns.push(ret);
        out.lengths.push(len);
    }
    Ok(out)
}

/// The affine map from the learner's [-1, 1] actions to the env's box: a = center + half·u.
/// Written as center + half·u (not low + (u+1)·(high-low)/2) so that a [-1, 1] box is an
/// exact identity.
pub fn action_affine(env: &dyn Env) -> (Vec<f64>, Vec<f64>) {
    let (lo, hi) = (env.action_low(), env.action_high());
    let center = lo.iter().zip(hi).map(|(l, h)| (h + l) / 2.0).collect();
    let half = lo.iter().zip(hi).map(|(l, h)| (h - l) / 2.0).collect();
    (center, half)
}

pub fn to_env_action(u: &[f32], center: &[f64], half: &[f64], out: &mut [f64]) {
    for i in 0..u.len() {
        out[i] = center[i] + half[i] * u[i] as f64;
    }
}
