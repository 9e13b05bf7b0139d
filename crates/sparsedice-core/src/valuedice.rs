//! The ValueDICE objective (Kostrikov, Nachum, Tompson 2020), term by term.
//!
//! With ν_E = ν(s*, a*), ν′_E = ν(s*′, a′_E), ν_0 = ν(s*, a0), ν_R = ν(s, a), ν′_R = ν(s′, a′_R)
//! (a′_E, a′_R, a0 *sampled* from π), B rows each:
//!
//! * `d = [ν_E − γ ν′_E ; ν_R − γ ν′_R]` (2B rows), prior `p_i = (1−α)/B` on expert rows,
//!   `α/B` on replay rows;
//! * `w_i = p_i e^{d_i} / Σ_j p_j e^{d_j}`, held **constant** (stop-gradient);
//! * `nonlinear = Σ_i w_i d_i` — its gradient is that of `log Σ_i p_i e^{d_i}`;
//! * `linear = (1−α)·mean((1−γ) ν_0) + α·mean(ν_R − γ ν′_R)`;
//! * `dice_loss = nonlinear − linear`;
//! * gradient penalty on `X = [u⊙[s*,a*] + (1−u)⊙[s,a] ; u⊙[s*′,a′_E] + (1−u)⊙[s′,a′_R]]`
//!   (data: no gradient to π): `GP = mean_i (‖∂ν(X_i)/∂X_i + ε‖₂ − 1)²`, ε = 2⁻²³.
//!
//! `ν_loss = dice_loss + 10·GP` (ν minimises), `π_loss = −dice_loss + orth_reg` (π maximises
//! the DICE objective through the sampled actions; ν held fixed). Both gradients are taken at
//! the same parameters.
//!
//! This file holds the scalar math (values and per-row upstream gradients ∂term/∂ν_i); the
//! stacked forward/backward passes that produce ν_i and consume the upstreams live in
//! [`crate::shard`].

use crate::real::Real;

/// The global quantities of the DICE terms (softmax shift and normaliser included, so that
/// every shard computes the same weights).
#[derive(Clone, Copy, Debug, Default)]
pub struct Dice<T> {
    pub nonlinear: T,
    pub linear: T,
    /// `max_i d_i` and `Z = Σ_i p_i e^{d_i − max}`.
    pub max: T,
    pub z: T,
}

/// `d_i = ν_i − γ ν′_i`.
#[inline]
pub fn diff<T: Real>(nu: T, nu_next: T, gamma: T) -> T {
    nu - gamma * nu_next
}

/// Values over the whole batch (`B` rows per slice, global order). `prior`: per-row priors
/// `[2B]` (expert rows, then replay rows; they sum to 1) in place of ValueDICE's constants
/// `(1−α)/B`, `α/B` (see [`crate::ratio`]); rows with prior 0 drop out.
#[allow(clippy::too_many_arguments)]
pub fn values<T: Real>(
    ne: &[T],
    ne2: &[T],
    n0: &[T],
    nr: &[T],
    nr2: &[T],
    gamma: f64,
    alpha: f64,
    prior: Option<&[T]>,
) -> Dice<T> {
    let b = ne.len();
    let g = T::lit(gamma);
    let (pe, pr) = (T::lit((1.0 - alpha) / b as f64), T::lit(alpha / b as f64));
    let de = || ne.iter().zip(ne2).map(move |(&x, &y)| diff(x, y, g));
    let dr = || nr.iter().zip(nr2).map(move |(&x, &y)| diff(x, y, g));
    let (mut z, mut zd) = (T::lit(0.0), T::lit(0.0));
    let max = match prior {
        None => {
            let max = de()
                .chain(dr())
                .fold(T::lit(f64::NEG_INFINITY), |m, d| m.max(d));
            for (p, d) in de().map(|d| (pe, d)).chain(dr().map(|d| (pr, d))) {
                let e = p * (d - max).exp();
                z += e;
                zd += e * d;
            }
            max
        }
        Some(p) => {
            // Rows with no prior mass cannot set the shift (they could underflow the rest).
            let rows = || de().chain(dr()).zip(p.iter().copied());
            let max = rows()
                .filter(|&(_, p)| p > T::lit(0.0))
                .fold(T::lit(f64::NEG_INFINITY), |m, (d, _)| m.max(d));
            for (d, p) in rows().filter(|&(_, p)| p > T::lit(0.0)) {
                let e = p * (d - max).exp();
                z += e;
                zd += e * d;
            }
            max
        }
    };
    let inv_b = T::lit(1.0 / b as f64);
    let mean0 = n0.iter().fold(T::lit(0.0), |s, &x| s + x) * inv_b;
    let mean_dr = dr().fold(T::lit(0.0), |s, d| s + d) * inv_b;
    let linear = T::lit(1.0 - alpha) * T::lit(1.0 - gamma) * mean0 + T::lit(alpha) * mean_dr;
    Dice {
        nonlinear: zd / z,
        linear,
        max,
        z,
    }
}

/// Adds `c_nl·∂nonlinear/∂ν_i + c_lin·∂linear/∂ν_i` to the upstream of each row of the five
/// blocks (local rows; `b_total` = global B):
/// `∂nl/∂ν_E = w_E`, `∂nl/∂ν′_E = −γ w_E`, `∂nl/∂ν_R = w_R`, `∂nl/∂ν′_R = −γ w_R`;
/// `∂lin/∂ν_0 = (1−α)(1−γ)/B`, `∂lin/∂ν_R = α/B`, `∂lin/∂ν′_R = −αγ/B`.
#[allow(clippy::too_many_arguments)]
pub fn upstream<T: Real>(
    dice: &Dice<T>,
    c_nl: f64,
    c_lin: f64,
    gamma: f64,
    alpha: f64,
    b_total: usize,
    prior: Option<(&[T], usize)>,
    nu: [&[T]; 5],
    up: [&mut [T]; 5],
) {
    let [ne, ne2, _n0, nr, nr2] = nu;
    let [ue, ue2, u0, ur, ur2] = up;
    let g = T::lit(gamma);
    let bt = b_total as f64;
    let (pe, pr) = (T::lit((1.0 - alpha) / bt), T::lit(alpha / bt));
    // Per-row priors (global slice, this shard's first row) or the constants.
    let p_of = |half: usize, i: usize, c: T| match prior {
        Some((p, r0)) => p[half * b_total + r0 + i],
        None => c,
    };
    let cnl = T::lit(c_nl);
    if c_nl != 0.0 {
        for i in 0..ne.len() {
            let p = p_of(0, i, pe);
            if p > T::lit(0.0) {
                let w = p * (diff(ne[i], ne2[i], g) - dice.max).exp() / dice.z;
                ue[i] += cnl * w;
                ue2[i] -= cnl * g * w;
            }
        }
        for i in 0..nr.len() {
            let p = p_of(1, i, pr);
            if p > T::lit(0.0) {
                let w = p * (diff(nr[i], nr2[i], g) - dice.max).exp() / dice.z;
                ur[i] += cnl * w;
                ur2[i] -= cnl * g * w;
            }
        }
    }
    if c_lin != 0.0 {
        let k0 = T::lit(c_lin * (1.0 - alpha) * (1.0 - gamma) / bt);
        let kr = T::lit(c_lin * alpha / bt);
        for x in u0.iter_mut() {
            *x += k0;
        }
        for (x, y) in ur.iter_mut().zip(ur2.iter_mut()) {
            *x += kr;
            *y -= kr * g;
        }
    }
}

#[cfg(feature = "oracle")]
/// The softmax weights `w_i` themselves (for the probe's `inter/dice/weights`).
pub fn weight<T: Real>(dice: &Dice<T>, d: T, prior: f64) -> T {
    T::lit(prior) * (d - dice.max).exp() / dice.z
}

/// `‖c q + ε·1‖₂` for one GP row (`q` = ∂f/∂X, `c` = σ′(f) or 1).
pub fn gp_norm<T: Real>(q: &[T], c: T, eps: f64) -> T {
    let e = T::lit(eps);
    q.iter()
        .fold(T::lit(0.0), |s, &x| {
            let r = c * x + e;
            s + r * r
        })
        .sqrt()
}

/// `GP = mean_i (n_i − 1)²`.
pub fn gp_value<T: Real>(norms: &[T]) -> T {
    let s = norms.iter().fold(T::lit(0.0), |s, &n| {
        s + (n - T::lit(1.0)) * (n - T::lit(1.0))
    });
    s / T::lit(norms.len() as f64)
}

/// Backward of `κ·GP` for one row into `g = c q` (q the unit input gradient):
/// `Γ = κ (2/N)(n − 1)/n · (c q + ε)` = ∂/∂g; writes `∂/∂q = c Γ` into `gq` and returns
/// `∂/∂c = Γ·q` (nonzero path only with the sigmoid).
pub fn gp_row_backward<T: Real>(
    q: &[T],
    c: T,
    norm: T,
    eps: f64,
    kappa: f64,
    n_total: usize,
    gq: &mut [T],
) -> T {
    let s = T::lit(kappa * 2.0 / n_total as f64) * (norm - T::lit(1.0)) / norm;
    let e = T::lit(eps);
    let mut dc = T::lit(0.0);
    for (o, &x) in gq.iter_mut().zip(q) {
        let gamma = s * (c * x + e);
        *o = c * gamma;
        dc += gamma * x;
    }
    dc
}
