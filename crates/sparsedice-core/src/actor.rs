//! The tanh-squashed Gaussian policy.
//!
//! Trunk `o = MLP(s) ∈ R^{2A}`, `μ = o[:A]`, `r = o[A:]`,
//! `log σ = LMIN + ½(LMAX − LMIN)(tanh r + 1)` (so log σ ∈ (LMIN, LMAX) smoothly),
//! sample `a = tanh(μ + σ ⊙ ε)` with `ε ~ N(0, I)` (reparameterised), mode `tanh(μ)`,
//! `log π(a|s) = Σ_j [log N(u_j; μ_j, σ_j) − log(1 − tanh²(u_j))]`, `u = atanh(a)`.

use std::cell::RefCell;

use serde::{Deserialize, Serialize};

use crate::error::CoreError;
use crate::nn::{Mlp, mlp_backward};
use crate::real::Real;

/// The weighted mean of weight vectors of one length, summed in f64 in the order given and
/// rounded once to f32. `trainer average` and `actor_avg_window` share it, so an average built
/// from a run's saved snapshots is the one the run evaluates, bit for bit.
pub fn weighted_mean(vectors: &[&[f32]], weights: &[f64]) -> Result<Vec<f32>, CoreError> {
    let bad = |why: String| CoreError::Shape {
        what: "weighted mean".into(),
        why,
    };
    let Some(first) = vectors.first() else {
        return Err(bad("no vectors".into()));
    };
    if weights.len() != vectors.len() {
        return Err(bad(format!(
            "{} weights for {} vectors",
            weights.len(),
            vectors.len()
        )));
    }
    if let Some(v) = vectors.iter().find(|v| v.len() != first.len()) {
        return Err(bad(format!("lengths {} and {}", first.len(), v.len())));
    }
    let total: f64 = weights.iter().sum();
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) || total <= 0.0 {
        return Err(bad(format!(
            "weights {weights:?}: finite, non-negative, not all 0"
        )));
    }
    let mut sum = vec![0.0f64; first.len()];
    for (v, &w) in vectors.iter().zip(weights) {
        for (s, &x) in sum.iter_mut().zip(v.iter()) {
            *s += w * f64::from(x);
        }
    }
    Ok(sum.into_iter().map(|s| (s / total) as f32).collect())
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Actor<T = f32> {
    pub net: Mlp<T>,
    pub act_dim: usize,
    pub log_std_min: f64,
    pub log_std_max: f64,
}

thread_local! {
    static SCRATCH: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

impl<T: Real> Actor<T> {
    pub fn obs_dim(&self) -> usize {
        self.net.dims[0]
    }

    /// Checks a deserialized actor (policy file, checkpoint) before it is run: a trunk
    /// `obs_dim → H → H → 2·act_dim` with output bias, `act_dim` matching, parameters of the
    /// right count, and a log-std range `log_std_min < log_std_max` (both finite). `hidden`
    /// None accepts any width in `1..=MAX_HIDDEN` (a policy file does not record it).
    pub fn check_shape(
        &self,
        what: &str,
        obs_dim: usize,
        act_dim: usize,
        hidden: Option<usize>,
    ) -> Result<(), crate::CoreError> {
        let bad = |why: String| {
            Err(crate::CoreError::Shape {
                what: what.to_string(),
                why,
            })
        };
        if self.act_dim != act_dim {
            return bad(format!("act_dim {}, expected {act_dim}", self.act_dim));
        }
        let h = hidden.unwrap_or(self.net.dims[1]);
        if h == 0 || h > crate::MAX_HIDDEN {
            return bad(format!(
                "hidden width {h} is outside 1..={}",
                crate::MAX_HIDDEN
            ));
        }
        let Some(out) = act_dim.checked_mul(2) else {
            return bad(format!("act_dim {act_dim} overflows"));
        };
        self.net
            .check_shape(&format!("{what} network"), [obs_dim, h, h, out], true)?;
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return bad(format!(
                "log-std range [{}, {}] is not a finite interval",
                self.log_std_min, self.log_std_max
            ));
        }
        Ok(())
    }

    /// `log σ` from the raw trunk output `r`.
    #[inline]
    pub fn log_std(&self, r: T) -> T {
        let (lo, hi) = (T::lit(self.log_std_min), T::lit(self.log_std_max));
        lo + T::lit(0.5) * (hi - lo) * (r.tanh() + T::lit(1.0))
    }

    /// `log π(a|s)` for one row; `a` is clamped into `[−1 + clip, 1 − clip]` first (expert
    /// actions are often exactly ±1, where atanh is infinite).
    pub fn log_prob_row(&self, obs: &[T], act: &[T], clip: f64, scratch: &mut Vec<T>) -> T {
        let a_dim = self.act_dim;
        let mut o = vec![T::lit(0.0); 2 * a_dim];
        self.net.forward_row(obs, scratch, &mut o);
        let bound = T::lit(1.0 - clip);
        let mut lp = T::lit(0.0);
        for j in 0..a_dim {
            let a = act[j].max(-bound).min(bound);
            let u = a.atanh();
            let ls = self.log_std(o[a_dim + j]);
            let z = (u - o[j]) / ls.exp();
            lp += T::lit(-0.5) * z * z
                - ls
                - T::lit(0.5 * (2.0 * std::f64::consts::PI).ln())
                - (T::lit(1.0) - a * a).ln();
        }
        lp
    }
}

impl Actor<f32> {
    /// Deterministic action `tanh(μ(s))` for one observation row.
    pub fn mode(&self, obs: &[f32], out: &mut [f32]) {
        self.row(obs, None, out);
    }

    /// Reparameterised sample `tanh(μ + σ ⊙ noise)` for one row (`noise` ~ N(0, I), length A).
    pub fn sample(&self, obs: &[f32], noise: &[f32], out: &mut [f32]) {
        self.row(obs, Some(noise), out);
    }

    /// `log π(act|obs)` with the tanh correction (actions clamped into (−1, 1) by 1e-6).
    pub fn log_prob(&self, obs: &[f32], act: &[f32]) -> f32 {
        SCRATCH.with(|s| {
            let s = &mut s.borrow_mut().0;
            self.log_prob_row(obs, act, 1e-6, s)
        })
    }

    fn row(&self, obs: &[f32], noise: Option<&[f32]>, out: &mut [f32]) {
        let a_dim = self.act_dim;
        SCRATCH.with(|s| {
            let (h, o) = &mut *s.borrow_mut();
            o.resize(2 * a_dim, 0.0);
            self.net.forward_row(obs, h, o);
            for j in 0..a_dim {
                let pre = match noise {
                    None => o[j],
                    Some(e) => o[j] + self.log_std(o[a_dim + j]).exp() * e[j],
                };
                out[j] = pre.tanh();
            }
        });
    }
}

/// Activations of the actor on a stack of `n` rows (kept for the backward pass).
#[derive(Clone, Debug, Default)]
pub struct ActorCache<T> {
    pub n: usize,
    pub s: Vec<T>,
    pub h1: Vec<T>,
    pub h2: Vec<T>,
    /// Raw trunk output `[n, 2A]` = (μ | r).
    pub out: Vec<T>,
    pub log_std: Vec<T>,
    pub eps: Vec<T>,
    pub a: Vec<T>,
    // backward buffers
    pub da: Vec<T>,
    pub dout: Vec<T>,
    pub dz2: Vec<T>,
    pub dz1: Vec<T>,
}

impl<T: Real> ActorCache<T> {
    pub fn new(n: usize, s_dim: usize, h: usize, a_dim: usize) -> Self {
        let z = T::lit(0.0);
        ActorCache {
            n,
            s: vec![z; n * s_dim],
            h1: vec![z; n * h],
            h2: vec![z; n * h],
            out: vec![z; n * 2 * a_dim],
            log_std: vec![z; n * a_dim],
            eps: vec![z; n * a_dim],
            a: vec![z; n * a_dim],
            da: vec![z; n * a_dim],
            dout: vec![z; n * 2 * a_dim],
            dz2: vec![z; n * h],
            dz1: vec![z; n * h],
        }
    }

    /// Forward on the rows already written to `self.s` and `self.eps`.
    pub fn forward(&mut self, actor: &Actor<T>) {
        let n = self.n;
        let a_dim = actor.act_dim;
        actor
            .net
            .forward(&self.s, n, &mut self.h1, &mut self.h2, &mut self.out);
        for i in 0..n {
            let o = &self.out[i * 2 * a_dim..(i + 1) * 2 * a_dim];
            for j in 0..a_dim {
                let ls = actor.log_std(o[a_dim + j]);
                self.log_std[i * a_dim + j] = ls;
                self.a[i * a_dim + j] = (o[j] + ls.exp() * self.eps[i * a_dim + j]).tanh();
            }
        }
    }

    /// Backward from `self.da` (∂loss/∂a, `[n, A]`) through the squashing and the trunk,
    /// accumulating into `grad` (same layout as the actor's net).
    ///
    /// `a = tanh(p)`, `p = μ + e^{ls} ε`: `∂p = ∂a (1 − a²)`, `∂μ = ∂p`,
    /// `∂ls = ∂p ε e^{ls}`, `∂r = ∂ls · ½(LMAX − LMIN)(1 − tanh² r)`.
    pub fn backward(&mut self, actor: &Actor<T>, grad: &mut Mlp<T>) {
        let n = self.n;
        let a_dim = actor.act_dim;
        let half_range = T::lit(0.5 * (actor.log_std_max - actor.log_std_min));
        let one = T::lit(1.0);
        for i in 0..n {
            for j in 0..a_dim {
                let k = i * a_dim + j;
                let a = self.a[k];
                let dp = self.da[k] * (one - a * a);
                let tr = self.out[i * 2 * a_dim + a_dim + j].tanh();
                self.dout[i * 2 * a_dim + j] = dp;
                self.dout[i * 2 * a_dim + a_dim + j] =
                    dp * self.eps[k] * self.log_std[k].exp() * half_range * (one - tr * tr);
            }
        }
        self.backward_trunk(actor, grad);
    }

    /// Backward through the trunk from `self.dout` (∂loss/∂(μ | r)).
    pub fn backward_trunk(&mut self, actor: &Actor<T>, grad: &mut Mlp<T>) {
        mlp_backward(
            &actor.net,
            grad,
            self.n,
            &self.s,
            &self.h1,
            &self.h2,
            &self.dout,
            &mut self.dz2,
            &mut self.dz1,
        );
    }
}
