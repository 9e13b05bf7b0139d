//! The kept expert examples and their conversion into learner-ready arrays: normalization by
//! expert statistics and absorbing states (ValueDICE's training loop).

use serde::{Deserialize, Serialize};

use crate::{DemoError, Selection, Trajectory};

/// The kept expert examples (s, a, s'), row-major f32, with where each came from.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpertSet {
    obs_dim: usize,
    act_dim: usize,
    states: Vec<f32>,
    actions: Vec<f32>,
    next_states: Vec<f32>,
    /// The example is the last step of a terminated trajectory (its s' is terminal).
    terminal: Vec<bool>,
    /// (trajectory index, step) of every example.
    origin: Vec<(usize, usize)>,
    /// Steps in the source trajectories (dense size).
    available: usize,
    /// Number of source trajectories.
    sources: usize,
}

impl ExpertSet {
    /// The examples `sel` keeps from `trajs` (all trajectories must share dimensions).
    pub fn from_selection(trajs: &[Trajectory], sel: &Selection) -> Result<Self, DemoError> {
        let first = trajs
            .first()
            .ok_or_else(|| DemoError::Sampler("no trajectories to subsample".into()))?;
        let (s, a) = (first.obs_dim(), first.act_dim());
        if sel.steps.len() != trajs.len() {
            return Err(DemoError::Sampler(format!(
                "selection covers {} trajectories, there are {}",
                sel.steps.len(),
                trajs.len()
            )));
        }
        let n = sel.kept();
        let mut set = ExpertSet {
            obs_dim: s,
            act_dim: a,
            states: Vec::with_capacity(n * s),
            actions: Vec::with_capacity(n * a),
            next_states: Vec::with_capacity(n * s),
            terminal: Vec::with_capacity(n),
            origin: Vec::with_capacity(n),
            available: trajs.iter().map(Trajectory::len).sum(),
            sources: trajs.len(),
        };
        for (i, (t, steps)) in trajs.iter().zip(&sel.steps).enumerate() {
            if t.obs_dim() != s || t.act_dim() != a {
                return Err(DemoError::Trajectory(format!(
                    "trajectory {i} has dims {}/{}, trajectory 0 has {s}/{a}",
                    t.obs_dim(),
                    t.act_dim()
                )));
            }
            for &j in steps {
                if j >= t.len() {
                    return Err(DemoError::Sampler(format!(
                        "selection keeps step {j} of trajectory {i}, which has {} steps",
                        t.len()
                    )));
                }
                set.states.extend_from_slice(t.state(j));
                set.actions.extend_from_slice(t.action(j));
                set.next_states.extend_from_slice(t.next_state(j));
                set.terminal.push(t.is_terminal_step(j));
                set.origin.push((i, j));
            }
        }
        Ok(set)
    }

    /// Number of kept examples.
    pub fn len(&self) -> usize {
        self.origin.len()
    }
    pub fn is_empty(&self) -> bool {
        self.origin.is_empty()
    }
    /// One line for logs: "kept 500 of 10000 examples (5.00%) from 10 of 10 trajectories, 0 terminal".
    pub fn summary(&self) -> String {
        let mut from: Vec<usize> = self.origin.iter().map(|o| o.0).collect();
        from.dedup();
        format!(
            "kept {} of {} examples ({:.2}%) from {} of {} trajectories, {} terminal",
            self.len(),
            self.available,
            100.0 * self.len() as f64 / self.available.max(1) as f64,
            from.len(),
            self.sources,
            self.terminal.iter().filter(|&&t| t).count()
        )
    }

    /// Number of steps in the source trajectories.
    pub fn available(&self) -> usize {
        self.available
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// (trajectory index, step) of every kept example, in order.
    pub fn origin(&self) -> &[(usize, usize)] {
        &self.origin
    }
    /// Kept examples whose next state is terminal.
    pub fn terminal(&self) -> &[bool] {
        &self.terminal
    }
    pub fn states(&self) -> &[f32] {
        &self.states
    }
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }
    pub fn next_states(&self) -> &[f32] {
        &self.next_states
    }

    /// Normalization from the kept examples' states (see [`Normalizer::from_states`]).
    ///
    /// The reference computes it over every state of the chosen dense trajectories; with sparse
    /// demonstrations we use only what is kept, since that is all the data the learner is given.
    pub fn normalizer(&self) -> Result<Normalizer, DemoError> {
        Normalizer::from_states(&self.states, self.obs_dim)
    }

    /// Learner-ready arrays: states normalized with `norm`, an absorbing indicator column
    /// appended (width S + 1), and for every kept terminal step its next state replaced by the
    /// absorbing state plus one absorbing → absorbing transition with a zero action, inserted
    /// right after it. Time-limit ends are not absorbing.
    pub fn to_training(&self, norm: &Normalizer) -> Result<ExpertArrays, DemoError> {
        let (s, a) = (self.obs_dim, self.act_dim);
        if norm.obs_dim() != s {
            return Err(DemoError::Sampler(format!(
                "normalizer is for {}-dim states, the examples have {s}",
                norm.obs_dim()
            )));
        }
        let w = s + 1;
        let n = self.len();
        let extra = self.terminal.iter().filter(|&&t| t).count();
        let rows = n + extra;
        let mut out = ExpertArrays {
            obs_dim: w,
            act_dim: a,
            len: rows,
            states: vec![0.0; rows * w],
            actions: vec![0.0; rows * a],
            next_states: vec![0.0; rows * w],
            initial_states: vec![0.0; n * w],
            action_pool: self.actions.clone(),
            absorbing_rows: extra,
        };
        let mut r = 0;
        for i in 0..n {
            let row = r * w..(r + 1) * w;
            norm.normalize_into(
                &self.states[i * s..(i + 1) * s],
                &mut out.states[row.clone()],
            );
            out.initial_states[i * w..(i + 1) * w].copy_from_slice(&out.states[row.clone()]);
            out.actions[r * a..(r + 1) * a].copy_from_slice(&self.actions[i * a..(i + 1) * a]);
            if self.terminal[i] {
                Normalizer::write_absorbing(&mut out.next_states[row]);
                r += 1;
                let row = r * w..(r + 1) * w;
                Normalizer::write_absorbing(&mut out.states[row.clone()]);
                Normalizer::write_absorbing(&mut out.next_states[row]);
                // actions of this row stay zero
            } else {
                norm.normalize_into(
                    &self.next_states[i * s..(i + 1) * s],
                    &mut out.next_states[row],
                );
            }
            r += 1;
        }
        Ok(out)
    }
}

/// Expert data ready for the learner. All arrays row-major f32; `obs_dim` = S + 1 (the last
/// column is the absorbing indicator: 0 for real states, 1 for the absorbing state).
#[derive(Clone, Debug, PartialEq)]
pub struct ExpertArrays {
    /// S + 1.
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Rows in `states`/`actions`/`next_states`: kept examples + absorbing transitions.
    pub len: usize,
    /// [len, S + 1]
    pub states: Vec<f32>,
    /// [len, A]; zero on absorbing → absorbing rows.
    pub actions: Vec<f32>,
    /// [len, S + 1]
    pub next_states: Vec<f32>,
    /// [kept, S + 1]: the kept examples' states (no absorbing rows). The reference uses the
    /// expert batch's states as initial states; these are the same rows minus the absorbing ones.
    pub initial_states: Vec<f32>,
    /// [kept, A]: the kept expert actions, to draw contrastive negatives ã from.
    pub action_pool: Vec<f32>,
    /// How many absorbing → absorbing rows were added.
    pub absorbing_rows: usize,
}

/// Every state of `trajs`, row after row ([Σ T_i, obs_dim]): the rows of the dense statistics.
pub fn stacked_states(trajs: &[Trajectory]) -> Result<Vec<f32>, DemoError> {
    let first = trajs
        .first()
        .ok_or_else(|| DemoError::Sampler("no trajectories for statistics".into()))?;
    if let Some(i) = trajs.iter().position(|t| t.obs_dim() != first.obs_dim()) {
        return Err(DemoError::Trajectory(format!(
            "trajectory {i} has {}-dim states, trajectory 0 has {}",
            trajs[i].obs_dim(),
            first.obs_dim()
        )));
    }
    Ok(trajs
        .iter()
        .flat_map(|t| t.states().iter().copied())
        .collect())
}

/// Per-dimension affine state normalization x' = (x + shift) · scale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub shift: Vec<f32>,
    pub scale: Vec<f32>,
}

impl Normalizer {
    /// Added to the standard deviation before inverting (ValueDICE's value).
    pub const STD_EPS: f64 = 1e-3;

    /// shift = −mean, scale = 1 / (std + 1e-3) per dimension over the rows of `states`
    /// ([N, obs_dim]; population std, as numpy's default), accumulated in f64.
    pub fn from_states(states: &[f32], obs_dim: usize) -> Result<Self, DemoError> {
        if obs_dim == 0 || states.is_empty() || !states.len().is_multiple_of(obs_dim) {
            return Err(DemoError::Sampler(format!(
                "cannot compute statistics of {} values as {obs_dim}-dim states",
                states.len()
            )));
        }
        let n = (states.len() / obs_dim) as f64;
        let mut mean = vec![0.0f64; obs_dim];
        for row in states.chunks_exact(obs_dim) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0f64; obs_dim];
        for row in states.chunks_exact(obs_dim) {
            for ((v, &m), &x) in var.iter_mut().zip(&mean).zip(row) {
                let d = f64::from(x) - m;
                *v += d * d;
            }
        }
        Ok(Self {
            shift: mean.iter().map(|&m| (-m) as f32).collect(),
            scale: var
                .iter()
                .map(|&v| (1.0 / ((v / n).sqrt() + Self::STD_EPS)) as f32)
                .collect(),
        })
    }

    /// The reference's statistics: over every state of the given (dense) trajectories.
    pub fn from_trajectories(trajs: &[Trajectory]) -> Result<Self, DemoError> {
        let states = stacked_states(trajs)?;
        Self::from_states(&states, trajs[0].obs_dim())
    }

    /// Counts every standard deviation below `floor` as `floor`: scale ≤ 1 / (floor + 1e-3).
    /// A dimension the examples barely vary in (Ant's contact forces, constant 0 in most
    /// bodies of the expert's file) otherwise gets scale up to 1000, and a policy state that
    /// leaves it normalizes to hundreds. `floor` ≤ 0 changes nothing.
    pub fn floor_std(&mut self, floor: f64) {
        if floor > 0.0 {
            let cap = (1.0 / (floor + Self::STD_EPS)) as f32;
            self.scale.iter_mut().for_each(|s| *s = s.min(cap));
        }
    }

    /// Sets shift and scale to 0 in every dimension that takes one value over all rows of
    /// `states` ([N, obs_dim], the rows the statistics came from), so that it normalizes to 0
    /// for every state, the policy's included. Such a dimension tells the learner nothing about
    /// the expert except that it never moves; kept, any state where it moves (Ant's contact
    /// forces of the bodies other than the feet, 0 in every example) is told apart from the
    /// expert's by that dimension alone. Returns the dropped dimensions, ascending.
    pub fn drop_constant(&mut self, states: &[f32]) -> Result<Vec<usize>, DemoError> {
        let od = self.obs_dim();
        if od == 0 || states.is_empty() || !states.len().is_multiple_of(od) {
            return Err(DemoError::Sampler(format!(
                "cannot find constant dimensions of {} values as {od}-dim states",
                states.len()
            )));
        }
        let first = &states[..od];
        let dropped: Vec<usize> = (0..od)
            .filter(|&d| states.chunks_exact(od).all(|row| row[d] == first[d]))
            .collect();
        for &d in &dropped {
            self.shift[d] = 0.0;
            self.scale[d] = 0.0;
        }
        Ok(dropped)
    }

    /// The dimensions [`Normalizer::drop_constant`] mapped to 0 (scale 0; no other scale is),
    /// ascending.
    pub fn zeroed_dims(&self) -> Vec<usize> {
        (0..self.obs_dim())
            .filter(|&d| self.scale[d] == 0.0)
            .collect()
    }

    /// shift 0, scale 1.
    pub fn identity(obs_dim: usize) -> Self {
        Self {
            shift: vec![0.0; obs_dim],
            scale: vec![1.0; obs_dim],
        }
    }

    /// S (without the indicator).
    pub fn obs_dim(&self) -> usize {
        self.shift.len()
    }

    /// (x + shift) · scale into `out[..S]`, indicator 0 in `out[S]` if `out` has room for it.
    fn normalize_into(&self, x: &[f32], out: &mut [f32]) {
        for (((o, &x), &sh), &sc) in out.iter_mut().zip(x).zip(&self.shift).zip(&self.scale) {
            *o = affine(f64::from(x), sh, sc);
        }
        if let Some(flag) = out.get_mut(self.obs_dim()) {
            *flag = 0.0;
        }
    }

    /// An env observation as the learner sees it: normalized, indicator 0 appended.
    /// `out` must have S + 1 entries. No allocation (called on every env step).
    ///
    /// Computed in f64 and rounded once, like the expert states, so an observation equal to an
    /// expert state normalizes to exactly the same row.
    pub fn observe(&self, obs: &[f64], out: &mut [f32]) -> Result<(), DemoError> {
        let s = self.obs_dim();
        if obs.len() != s || out.len() != s + 1 {
            return Err(DemoError::Sampler(format!(
                "observe: normalizer is {s}-dim, got an observation of {} and an output of {} (need {})",
                obs.len(),
                out.len(),
                s + 1
            )));
        }
        for (((o, &x), &sh), &sc) in out.iter_mut().zip(obs).zip(&self.shift).zip(&self.scale) {
            *o = affine(x, sh, sc);
        }
        out[s] = 0.0;
        Ok(())
    }

    /// The absorbing state of width `obs_dim` (indicator included).
    pub fn absorbing_state(obs_dim: usize) -> Vec<f32> {
        let mut v = vec![0.0; obs_dim];
        Self::write_absorbing(&mut v);
        v
    }

    /// The absorbing state: zeros, indicator 1 (the last entry).
    pub fn write_absorbing(out: &mut [f32]) {
        out.fill(0.0);
        if let Some(last) = out.last_mut() {
            *last = 1.0;
        }
    }
}

fn affine(x: f64, shift: f32, scale: f32) -> f32 {
    ((x + f64::from(shift)) * f64::from(scale)) as f32
}
