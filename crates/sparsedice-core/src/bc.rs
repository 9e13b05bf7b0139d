//! Behaviour cloning: maximum likelihood of the expert actions under the tanh-Gaussian actor,
//! `loss = −mean_i log π(a*_i | s*_i) + orth·R(π)`.
//!
//! With `u = atanh(clamp(a*, −1 + c, 1 − c))` (expert actions are often exactly ±1) and
//! `z = (u − μ)/σ`: `log π = Σ_j [−½ z² − log σ − ½ log 2π − log(1 − a²)]`, so
//! `∂(−log π)/∂μ = −z/σ`, `∂(−log π)/∂log σ = 1 − z²`; the tanh correction does not depend
//! on the parameters.
//!
//! With [`BcLoss::Mse`]: `loss = mean_i ‖tanh μ_i − a*_i‖² + orth·R(π)` (the mode action, as a
//! deterministic regressor; no clamp needed), `∂/∂μ = 2(tanh μ − a*)(1 − tanh² μ)`, and log σ
//! gets no gradient.

use crate::actor::{Actor, ActorCache};
use crate::config::BcLoss;
use crate::nn::Mlp;
use crate::optim::orth_reg;
use crate::real::Real;

/// Returns `(mean BC loss, orth_reg)` and writes `∂loss/∂θ` into `grad`.
#[allow(clippy::too_many_arguments)]
pub fn bc_loss_grad<T: Real>(
    actor: &Actor<T>,
    expert_s: &[T],
    expert_a: &[T],
    kind: BcLoss,
    clip: f64,
    orth_weight: f64,
    cache: &mut ActorCache<T>,
    scratch: &mut Vec<T>,
    grad: &mut Mlp<T>,
) -> (T, T) {
    let a_dim = actor.act_dim;
    let n = cache.n;
    cache.s.copy_from_slice(&expert_s[..n * actor.obs_dim()]);
    cache.eps.fill(T::lit(0.0));
    cache.forward(actor);
    grad.data.fill(T::lit(0.0));
    let bound = T::lit(1.0 - clip);
    let half_range = T::lit(0.5 * (actor.log_std_max - actor.log_std_min));
    let inv_n = T::lit(1.0 / n as f64);
    let log_2pi_half = T::lit(0.5 * (2.0 * std::f64::consts::PI).ln());
    let one = T::lit(1.0);
    let mut nll = T::lit(0.0);
    if kind == BcLoss::Mse {
        let two = T::lit(2.0);
        let mut sq = T::lit(0.0);
        for i in 0..n {
            for j in 0..a_dim {
                let m = cache.out[i * 2 * a_dim + j].tanh();
                let r = m - expert_a[i * a_dim + j];
                sq += r * r;
                cache.dout[i * 2 * a_dim + j] = two * r * (one - m * m) * inv_n;
                cache.dout[i * 2 * a_dim + a_dim + j] = T::lit(0.0);
            }
        }
        cache.backward_trunk(actor, grad);
        let orth = orth_reg(&actor.net, grad, T::lit(orth_weight), scratch);
        return (sq * inv_n, orth);
    }
    for i in 0..n {
        for j in 0..a_dim {
            let a = expert_a[i * a_dim + j].max(-bound).min(bound);
            let u = a.atanh();
            let mu = cache.out[i * 2 * a_dim + j];
            let r = cache.out[i * 2 * a_dim + a_dim + j];
            let ls = cache.log_std[i * a_dim + j];
            let sigma = ls.exp();
            let z = (u - mu) / sigma;
            nll += T::lit(0.5) * z * z + ls + log_2pi_half + (one - a * a).ln();
            let tr = r.tanh();
            cache.dout[i * 2 * a_dim + j] = -z / sigma * inv_n;
            cache.dout[i * 2 * a_dim + a_dim + j] =
                (one - z * z) * inv_n * half_range * (one - tr * tr);
        }
    }
    cache.backward_trunk(actor, grad);
    let orth = orth_reg(&actor.net, grad, T::lit(orth_weight), scratch);
    (nll * inv_n, orth)
}
