//! A dense expert trajectory that can only exist in a valid state.

use crate::DemoError;
use crate::env_name::{UnknownEnv, known};

/// How a trajectory ended.
///
/// Termination (the env said the episode is over: fell, unhealthy) is kept apart from truncation
/// by the time limit, because only a terminated trajectory gets an absorbing state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    Terminated,
    Truncated,
}

/// What the file must match: the env's name (for messages) and dimensions, and the time limit
/// used to recover terminations (a trajectory shorter than the limit ended by termination).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    pub name: String,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub max_episode_steps: usize,
}

impl EnvSpec {
    pub fn new(name: &str, obs_dim: usize, act_dim: usize, max_episode_steps: usize) -> Self {
        Self {
            name: name.to_string(),
            obs_dim,
            act_dim,
            max_episode_steps,
        }
    }

    /// The spec of one of the four ValueDICE envs (any name [`crate::canonical_name`] takes:
    /// "Hopper", "hopper", "Hopper-v2", ...), with the 1000-step limit.
    pub fn known(name: &str) -> Result<Self, UnknownEnv> {
        let (n, s, a) = known(name)?;
        Ok(Self::new(n, s, a, 1000))
    }
}

/// T ≥ 1 transitions (s_t, a_t, s'_t) of one expert episode, row-major f32.
///
/// Each step keeps its own next state, so a step stays a valid transition after its neighbours
/// are subsampled away. Built only through [`Trajectory::new`], which checks shapes and finiteness.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    obs_dim: usize,
    act_dim: usize,
    states: Vec<f32>,
    actions: Vec<f32>,
    next_states: Vec<f32>,
    end: End,
}

impl Trajectory {
    /// `states` and `next_states` are [T, obs_dim], `actions` [T, act_dim], row-major.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        states: Vec<f32>,
        actions: Vec<f32>,
        next_states: Vec<f32>,
        end: End,
    ) -> Result<Self, DemoError> {
        let bad = |m: String| Err(DemoError::Trajectory(m));
        if obs_dim == 0 || act_dim == 0 {
            return bad(format!(
                "dimensions must be ≥ 1 (obs {obs_dim}, act {act_dim})"
            ));
        }
        if states.is_empty() {
            return bad("a trajectory needs at least one step".into());
        }
        if !states.len().is_multiple_of(obs_dim) {
            return bad(format!(
                "states has {} values, not a multiple of obs_dim {obs_dim}",
                states.len()
            ));
        }
        let t = states.len() / obs_dim;
        if next_states.len() != t * obs_dim {
            return bad(format!(
                "next_states has {} values, expected {t}×{obs_dim}",
                next_states.len()
            ));
        }
        if actions.len() != t * act_dim {
            return bad(format!(
                "actions has {} values, expected {t}×{act_dim}",
                actions.len()
            ));
        }
        for (name, v, d) in [
            ("states", &states, obs_dim),
            ("actions", &actions, act_dim),
            ("next_states", &next_states, obs_dim),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return bad(format!(
                    "{name} has a non-finite value ({}) at step {}, column {}",
                    v[i],
                    i / d,
                    i % d
                ));
            }
        }
        Ok(Self {
            obs_dim,
            act_dim,
            states,
            actions,
            next_states,
            end,
        })
    }

    /// Number of steps T (≥ 1).
    pub fn len(&self) -> usize {
        self.states.len() / self.obs_dim
    }
    /// Always false: a trajectory has at least one step. (For clippy's `len_without_is_empty`.)
    pub fn is_empty(&self) -> bool {
        false
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    pub fn end(&self) -> End {
        self.end
    }
    /// [T, obs_dim] row-major.
    pub fn states(&self) -> &[f32] {
        &self.states
    }
    /// [T, act_dim] row-major.
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }
    /// [T, obs_dim] row-major.
    pub fn next_states(&self) -> &[f32] {
        &self.next_states
    }
    /// Row t of `states`. Like slice indexing, panics if t ≥ len().
    pub fn state(&self, t: usize) -> &[f32] {
        &self.states[t * self.obs_dim..(t + 1) * self.obs_dim]
    }
    pub fn action(&self, t: usize) -> &[f32] {
        &self.actions[t * self.act_dim..(t + 1) * self.act_dim]
    }
    pub fn next_state(&self, t: usize) -> &[f32] {
        &self.next_states[t * self.obs_dim..(t + 1) * self.obs_dim]
    }
    /// True for the last step of a terminated trajectory: its next state is terminal and
    /// becomes the absorbing state in training data.
    pub fn is_terminal_step(&self, t: usize) -> bool {
        self.end == End::Terminated && t + 1 == self.len()
    }
}
