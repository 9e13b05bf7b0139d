//! The `gymref-trajectory/1` file format of the Gym oracle in `../shared/gymref`, and a replay of
//! such a file through our envs (for the parity test and the `replay` binary).

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use thiserror::Error;

use crate::env::{EnvError, RewardComponents, Step};
use crate::registry::{EnvOptions, make};
use demos::canonical_name;

pub const SCHEMA: &str = "gymref-trajectory/1";

#[derive(Debug, Error)]
pub enum TrajectoryError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("{path}: {source}")]
    Env { path: String, source: EnvError },
}

/// JSON floats: numbers, or the strings "NaN", "Infinity", "-Infinity" for non-finite values.
mod jf {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Num {
        N(f64),
        S(String),
    }

    fn from_num<E: serde::de::Error>(n: Num) -> Result<f64, E> {
        match n {
            Num::N(x) => Ok(x),
            Num::S(s) => match s.as_str() {
                "NaN" => Ok(f64::NAN),
                "Infinity" => Ok(f64::INFINITY),
                "-Infinity" => Ok(f64::NEG_INFINITY),
                other => Err(E::custom(format!(
                    "expected a number, got the string {other:?}"
                ))),
            },
        }
    }

    #[derive(Serialize)]
    #[serde(untagged)]
    enum Out<'a> {
        N(f64),
        S(&'a str),
    }

    fn to_out(x: f64) -> Out<'static> {
        if x.is_finite() {
            Out::N(x)
        } else if x.is_nan() {
            Out::S("NaN")
        } else if x > 0.0 {
            Out::S("Infinity")
        } else {
            Out::S("-Infinity")
        }
    }

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        to_out(*x).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        from_num(Num::deserialize(d)?)
    }

    pub mod vec {
        use super::*;
        pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(v.iter().map(|&x| to_out(x)))
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
            Vec::<Num>::deserialize(d)?
                .into_iter()
                .map(from_num)
                .collect()
        }
    }

    pub mod opt_vec {
        use super::*;
        pub fn serialize<S: Serializer>(v: &Option<Vec<f64>>, s: S) -> Result<S::Ok, S::Error> {
            match v {
                Some(v) => vec::serialize(v, s),
                None => s.serialize_none(),
            }
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<f64>>, D::Error> {
            Option::<Vec<Num>>::deserialize(d)?
                .map(|v| v.into_iter().map(from_num).collect())
                .transpose()
        }
    }

    pub mod vec2 {
        use super::*;
        pub fn serialize<S: Serializer>(v: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(
                v.iter()
                    .map(|r| r.iter().map(|&x| to_out(x)).collect::<Vec<_>>()),
            )
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
            Vec::<Vec<Num>>::deserialize(d)?
                .into_iter()
                .map(|r| r.into_iter().map(from_num).collect())
                .collect()
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reset {
    /// The state written before the reset's `mj_forward` (replays start from it).
    #[serde(default, with = "jf::opt_vec", skip_serializing_if = "Option::is_none")]
    pub qpos_init: Option<Vec<f64>>,
    #[serde(default, with = "jf::opt_vec", skip_serializing_if = "Option::is_none")]
    pub qvel_init: Option<Vec<f64>>,
    #[serde(with = "jf::vec")]
    pub qpos: Vec<f64>,
    #[serde(with = "jf::vec")]
    pub qvel: Vec<f64>,
    #[serde(with = "jf::vec")]
    pub obs: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepRecord {
    #[serde(with = "jf::vec")]
    pub obs: Vec<f64>,
    #[serde(with = "jf")]
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    #[serde(with = "jf::vec")]
    pub qpos: Vec<f64>,
    #[serde(with = "jf::vec")]
    pub qvel: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_components: Option<RewardComponents>,
    /// MuJoCo warnings raised in this step (ours only; the oracle does not write it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warnings: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
}

/// A `gymref-trajectory/1` file. Unknown top-level fields are ignored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Trajectory {
    pub schema: String,
    #[serde(default)]
    pub producer: String,
    pub env_id: String,
    #[serde(default)]
    pub env_kwargs: Map<String, Value>,
    #[serde(default)]
    pub seed: Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_dtype: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_skip: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestep: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nq: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nv: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nu: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_dim: Option<usize>,
    pub reset: Reset,
    #[serde(with = "jf::vec2")]
    pub actions: Vec<Vec<f64>>,
    pub steps: Vec<StepRecord>,
}

impl Trajectory {
    /// Reads and parses a file (floats parsed exactly: serde_json's `float_roundtrip`).
    pub fn read(path: &std::path::Path) -> Result<Trajectory, TrajectoryError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
            path: shown.clone(),
            source,
        })?;
        let t: Trajectory =
            serde_json::from_str(&text).map_err(|source| TrajectoryError::Json {
                path: shown.clone(),
                source,
            })?;
        if t.schema != SCHEMA {
            return Err(TrajectoryError::Invalid {
                path: shown,
                reason: format!("schema is {:?}, expected {SCHEMA:?}", t.schema),
            });
        }
        Ok(t)
    }

    /// Writes the file as JSON (shortest round-trip floats).
    pub fn write(&self, path: &std::path::Path) -> Result<(), TrajectoryError> {
        let shown = path.display().to_string();
        let text = serde_json::to_string(self).map_err(|source| TrajectoryError::Json {
            path: shown.clone(),
            source,
        })?;
        std::fs::write(path, text).map_err(|source| TrajectoryError::Io {
            path: shown,
            source,
        })
    }
}

/// Our env name and options for a trajectory's `env_id` and `env_kwargs` (Gymnasium defaults:
/// Ant without contact forces unless `use_contact_forces` is true).
pub fn env_for(t: &Trajectory) -> Result<(&'static str, EnvOptions), String> {
    let (base, version) = t
        .env_id
        .rsplit_once('-')
        .ok_or_else(|| format!("env_id {:?} has no version", t.env_id))?;
    if version != "v4" {
        return Err(format!("env_id {:?}: only v4 is implemented", t.env_id));
    }
    let base = canonical_name(base).map_err(|e| e.to_string())?;
    let mut opts = EnvOptions {
        ant_contact_forces: false,
        terminate_when_unhealthy: true,
    };
    for (k, v) in &t.env_kwargs {
        let flag = v
            .as_bool()
            .ok_or_else(|| format!("env_kwargs.{k} must be a boolean"))?;
        match (base, k.as_str()) {
            ("Ant", "use_contact_forces") => opts.ant_contact_forces = flag,
            ("Hopper" | "Walker2d" | "Ant", "terminate_when_unhealthy") => {
                opts.terminate_when_unhealthy = flag
            }
            _ => return Err(format!("env_kwargs.{k} is not supported for {base}")),
        }
    }
    Ok((base, opts))
}

/// Replays `t`'s actions in our env from its reset state (`qpos_init`/`qvel_init` when present,
/// else the post-reset `qpos`/`qvel`) and returns our trajectory in the same schema.
///
/// * If `t` has steps, exactly that many actions are replayed (so an oracle run with
///   `--ignore-done` is followed past termination); without steps, the replay stops after the
///   first step that terminates or truncates, as Gymnasium's users do.
/// * `action_dtype: "float32"` rounds each action to f32 first, as the oracle does. The physics
///   is then identical; the ctrl cost is not: Gymnasium squares and sums float32 actions in
///   float32, our envs work in f64 (about 1e-8 relative in the ctrl cost).
pub fn replay(t: &Trajectory, path: &str) -> Result<Trajectory, TrajectoryError> {
    let invalid = |reason: String| TrajectoryError::Invalid {
        path: path.to_string(),
        reason,
    };
    let env_err = |source: EnvError| TrajectoryError::Env {
        path: path.to_string(),
        source,
    };
    let (base, opts) = env_for(t).map_err(invalid)?;
    let f32_actions = match t.action_dtype.as_deref() {
        None | Some("float64") => false,
        Some("float32") => true,
        Some(other) => {
            return Err(invalid(format!(
                "action_dtype {other:?} is not float64 or float32"
            )));
        }
    };
    let mut env = make(base, &opts).map_err(env_err)?;
    let qpos0 = t.reset.qpos_init.as_ref().unwrap_or(&t.reset.qpos);
    let qvel0 = t.reset.qvel_init.as_ref().unwrap_or(&t.reset.qvel);
    let obs = env.reset_to_state(qpos0, qvel0).map_err(env_err)?;
    let mut out = t.clone();
    out.producer = format!(
        "sparsedice envs {} (Rust, libmujoco {})",
        env!("CARGO_PKG_VERSION"),
        mujoco_sys::library_version()
    );
    out.reset = Reset {
        qpos_init: Some(qpos0.clone()),
        qvel_init: Some(qvel0.clone()),
        qpos: env.qpos(),
        qvel: env.qvel(),
        obs,
        info: None,
    };
    out.obs_dim = Some(env.obs_dim());
    let follow_steps = !t.steps.is_empty();
    let n = if follow_steps {
        t.steps.len().min(t.actions.len())
    } else {
        t.actions.len()
    };
    out.steps = Vec::with_capacity(n);
    let mut step = Step::default();
    let mut action = Vec::new();
    for a in &t.actions[..n] {
        action.clear();
        action.extend(
            a.iter()
                .map(|&x| if f32_actions { f64::from(x as f32) } else { x }),
        );
        env.step_into(&action, &mut step).map_err(env_err)?;
        out.steps.push(StepRecord {
            obs: step.obs.clone(),
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
            qpos: env.qpos(),
            qvel: env.qvel(),
            reward_components: Some(step.components),
            warnings: Some(step.warnings),
            info: None,
        });
        if !follow_steps && (step.terminated || step.truncated) {
            break;
        }
    }
    out.actions.truncate(out.steps.len());
    Ok(out)
}
