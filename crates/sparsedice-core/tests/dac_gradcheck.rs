#![allow(clippy::needless_range_loop)]
//! Central finite differences (f64, h = 1e-6) of every DAC gradient at odd sizes: the
//! discriminator's GAN loss plus its gradient penalty (a double backprop through tanh layers),
//! both critics' TD loss, the actor's loss through the min of two critics and the tanh-Gaussian's
//! log-density, and the temperature's gradient in log α. The f64 instantiation runs the same
//! generic code as the f32 learner.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use sparsedice_core::actor::Actor;
use sparsedice_core::dac::{
    DiscObjective, DiscWork, SacWork, actor_bc_grad, actor_loss_grad, critic_loss_grad,
    disc_loss_grad, log1m_tanh2, softplus,
};
use sparsedice_core::nn::Mlp;

mod support;

use support::{central_diff, noisy_mlp, normal};

const S: usize = 5; // absorbing flag included (last column)
const A: usize = 2;
const H: usize = 7;
const B: usize = 5;
const H_STEP: f64 = 1e-6;

fn actor(rng: &mut Pcg64) -> Actor<f64> {
    Actor {
        net: noisy_mlp(rng, [S, H, H, 2 * A], 0.1),
        act_dim: A,
        log_std_min: -5.0,
        log_std_max: 2.0,
    }
}

/// States with the absorbing flag: row 1 absorbing (zeros, flag 1), the others 0.
fn states(rng: &mut Pcg64) -> Vec<f64> {
    let mut s = normal(rng, B * S, 1.0);
    for i in 0..B {
        s[i * S + S - 1] = 0.0;
    }
    for k in 0..S {
        s[S + k] = 0.0;
    }
    s[S + S - 1] = 1.0;
    s
}

fn actions(rng: &mut Pcg64) -> Vec<f64> {
    (0..B * A).map(|_| rng.random_range(-0.99..0.99)).collect()
}

/// Max relative error between an analytic gradient and central differences of `f`.
fn compare(name: &str, params: &mut [f64], analytic: &[f64], f: &mut dyn FnMut(&[f64]) -> f64) {
    let fd = central_diff(params, H_STEP, f);
    let mut worst = 0.0f64;
    let mut norm = 0.0f64;
    for i in 0..fd.len() {
        let err = (fd[i] - analytic[i]).abs() / (1e-6 + fd[i].abs().max(analytic[i].abs()));
        worst = worst.max(err);
        norm += analytic[i].abs();
    }
    assert!(
        norm > 1e-8,
        "{name}: the gradient is zero, nothing was checked"
    );
    assert!(worst < 1e-5, "{name}: max relative error {worst:e}");
}

#[test]
fn stable_helpers_match_their_definitions() {
    for &x in &[-30.0f64, -3.0, -0.2, 0.0, 0.7, 4.0, 30.0] {
        assert!(
            (softplus(x) - (1.0 + x.exp()).ln()).abs() < 1e-12,
            "softplus({x})"
        );
        let t = x.tanh();
        if x.abs() < 10.0 {
            assert!(
                (log1m_tanh2(x) - (1.0 - t * t).ln()).abs() < 1e-9,
                "log1m_tanh2({x})"
            );
        }
    }
    // Saturated tanh: still finite.
    assert!(log1m_tanh2(50.0f64).is_finite());
}

#[test]
fn discriminator_gan_loss_and_gradient_penalty() {
    let mut rng = Pcg64::seed_from_u64(11);
    let d0 = S + A;
    let disc = noisy_mlp(&mut rng, [d0, H, H + 2, 1], 0.3);
    let xe = normal(&mut rng, B * d0, 1.0);
    let xp = normal(&mut rng, B * d0, 1.0);
    let u: Vec<f64> = (0..B).map(|_| rng.random::<f64>()).collect();
    // The state slope alone, the penalty alone, both (S of the S + A columns are the state).
    for (gp_w, slope_w) in [(0.0, 0.0), (10.0, 0.0), (0.0, 3.0), (10.0, 3.0)] {
        let pen = DiscObjective {
            gp_weight: gp_w,
            state_slope_weight: slope_w,
            state_dims: S,
            pu_prior: 0.0,
        };
        let mut work = DiscWork::default();
        let mut grad = Mlp::zeros(disc.dims, true);
        let l = disc_loss_grad(&disc, &xe, &xp, &u, pen, &mut work, &mut grad);
        assert!(l.gp > 1e-3, "the penalty is active");
        assert!(l.state_slope > 1e-3, "D has a state slope");
        // state_slope is the state columns' share of ‖∇ₓD‖², read back from the work buffers.
        let (_, g) = work.gp_rows(B, d0);
        let want: f64 = g
            .chunks_exact(d0)
            .map(|r| r[..S].iter().map(|x| x * x).sum::<f64>())
            .sum::<f64>()
            / B as f64;
        assert!((l.state_slope - want).abs() < 1e-12 * want.max(1.0));
        let mut p = disc.data.clone();
        let mut f = |p: &[f64]| {
            let mut m = disc.clone();
            m.data.copy_from_slice(p);
            let mut g = Mlp::zeros(m.dims, true);
            let l = disc_loss_grad(&m, &xe, &xp, &u, pen, &mut DiscWork::default(), &mut g);
            l.gan + gp_w * l.gp + slope_w * l.state_slope
        };
        compare(
            &format!("disc (gp weight {gp_w}, state slope weight {slope_w})"),
            &mut p,
            &grad.data,
            &mut f,
        );
    }
}

/// The positive-unlabeled loss (`pu_prior` η > 0) on both sides of its clip: its value against
/// the definition on D's logits, and its step (with the penalties) by central differences of
/// the loss, or below the clip of the negated negative risk.
#[test]
fn discriminator_positive_unlabeled_loss() {
    let d0 = S + A;
    let sp = |z: f64| (1.0 + z.exp()).ln();
    let (mut seen_active, mut seen_clipped) = (false, false);
    for seed in 0..40u64 {
        let mut rng = Pcg64::seed_from_u64(100 + seed);
        let disc = noisy_mlp(&mut rng, [d0, H, H + 2, 1], 0.5);
        let xe = normal(&mut rng, B * d0, 1.5);
        let xp = normal(&mut rng, B * d0, 1.5);
        let u: Vec<f64> = (0..B).map(|_| rng.random::<f64>()).collect();
        let pen = DiscObjective {
            gp_weight: 10.0,
            state_slope_weight: 3.0,
            state_dims: S,
            pu_prior: 0.7,
        };
        let mut work = DiscWork::default();
        let mut grad = Mlp::zeros(disc.dims, true);
        let l = disc_loss_grad(&disc, &xe, &xp, &u, pen, &mut work, &mut grad);
        let (ze, zp) = work.logits(B);
        let pos = 0.7 * ze.iter().map(|&z| sp(-z)).sum::<f64>() / B as f64;
        let neg = (zp.iter().map(|&z| sp(z)).sum::<f64>()
            - 0.7 * ze.iter().map(|&z| sp(z)).sum::<f64>())
            / B as f64;
        assert!((l.pu_negative_risk - neg).abs() < 1e-12, "seed {seed}");
        assert!((l.gan - (pos + neg.max(0.0))).abs() < 1e-12, "seed {seed}");
        // Away from the kink only: a difference step must not cross it.
        if neg.abs() < 1e-3 || (neg > 0.0 && seen_active) || (neg < 0.0 && seen_clipped) {
            continue;
        }
        let mut p = disc.data.clone();
        let mut f = |p: &[f64]| {
            let mut m = disc.clone();
            m.data.copy_from_slice(p);
            let mut g = Mlp::zeros(m.dims, true);
            let l = disc_loss_grad(&m, &xe, &xp, &u, pen, &mut DiscWork::default(), &mut g);
            // Below 0 the step ascends on the negative risk alone (nnPU).
            let data = if l.pu_negative_risk >= 0.0 {
                l.gan
            } else {
                -l.pu_negative_risk
            };
            data + 10.0 * l.gp + 3.0 * l.state_slope
        };
        let regime = if neg > 0.0 { "active" } else { "clipped" };
        compare(
            &format!("disc, positive-unlabeled ({regime}, seed {seed})"),
            &mut p,
            &grad.data,
            &mut f,
        );
        seen_active |= neg > 0.0;
        seen_clipped |= neg < 0.0;
    }
    assert!(
        seen_active && seen_clipped,
        "both sides of the clip checked: active {seen_active}, clipped {seen_clipped}"
    );
}

#[test]
fn critics_td_loss() {
    critics_td_loss_with(false);
}

/// The critics with `dac.critic_layer_norm`: LN before each hidden ReLU, the targets too.
#[test]
fn critics_td_loss_with_layer_norm() {
    critics_td_loss_with(true);
}

fn critics_td_loss_with(ln: bool) {
    let mut rng = Pcg64::seed_from_u64(12);
    let d0 = S + A;
    let q = [
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.2),
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.2),
    ];
    let tq = [
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.2),
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.2),
    ];
    let pi = actor(&mut rng);
    let (s, s2, a) = (states(&mut rng), states(&mut rng), actions(&mut rng));
    let r = normal(&mut rng, B, 1.0);
    let eps = normal(&mut rng, B * A, 1.0);
    let alpha = 0.3;
    let mut grads = [Mlp::zeros(q[0].dims, true), Mlp::zeros(q[1].dims, true)];
    let mut work = SacWork {
        layer_norm: ln,
        ..Default::default()
    };
    critic_loss_grad(
        &q, &tq, &pi, &s, &a, &s2, &r, &eps, 0.99, alpha, &mut work, &mut grads,
    );
    for k in 0..2 {
        let mut p = q[k].data.clone();
        let mut f = |p: &[f64]| {
            let mut qq = q.clone();
            qq[k].data.copy_from_slice(p);
            let mut g = [Mlp::zeros(q[0].dims, true), Mlp::zeros(q[1].dims, true)];
            critic_loss_grad(
                &qq,
                &tq,
                &pi,
                &s,
                &a,
                &s2,
                &r,
                &eps,
                0.99,
                alpha,
                &mut SacWork {
                    layer_norm: ln,
                    ..Default::default()
                },
                &mut g,
            )
            .loss
        };
        compare(
            &format!("critic {} (layer norm {ln})", k + 1),
            &mut p,
            &grads[k].data,
            &mut f,
        );
    }
}

#[test]
fn actor_loss_through_min_q_and_log_density_and_temperature() {
    actor_loss_with(false);
}

/// ∂Q/∂a through layer-normalized critics (`dac.critic_layer_norm`).
#[test]
fn actor_loss_through_layer_normalized_critics() {
    actor_loss_with(true);
}

fn actor_loss_with(ln: bool) {
    let mut rng = Pcg64::seed_from_u64(13);
    let d0 = S + A;
    let q = [
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.3),
        noisy_mlp(&mut rng, [d0, H, H, 1], 0.3),
    ];
    let pi = actor(&mut rng);
    let s = states(&mut rng);
    let eps = normal(&mut rng, B * A, 1.0);
    let (alpha, target, orth) = (0.2, -(A as f64), 1e-2);
    let mut grad = Mlp::zeros(pi.net.dims, true);
    let mut work = SacWork {
        layer_norm: ln,
        ..Default::default()
    };
    let l = actor_loss_grad(&pi, &q, &s, &eps, alpha, target, orth, &mut work, &mut grad);
    assert!(l.orth_reg > 0.0);
    let mut p = pi.net.data.clone();
    let mut f = |p: &[f64]| {
        let mut a = pi.clone();
        a.net.data.copy_from_slice(p);
        let mut g = Mlp::zeros(a.net.dims, true);
        actor_loss_grad(
            &a,
            &q,
            &s,
            &eps,
            alpha,
            target,
            orth,
            &mut SacWork {
                layer_norm: ln,
                ..Default::default()
            },
            &mut g,
        )
        .loss
    };
    compare(
        &format!("actor (layer norm {ln})"),
        &mut p,
        &grad.data,
        &mut f,
    );

    // The absorbing row carries no actor loss: changing its noise changes nothing.
    let mut eps2 = eps.clone();
    eps2[A] += 1.0;
    let mut g2 = Mlp::zeros(pi.net.dims, true);
    let l2 = actor_loss_grad(
        &pi,
        &q,
        &s,
        &eps2,
        alpha,
        target,
        orth,
        &mut SacWork {
            layer_norm: ln,
            ..Default::default()
        },
        &mut g2,
    );
    assert_eq!(l.loss, l2.loss);

    // L_α as a function of log α; its derivative is L_α itself.
    let mut la = vec![alpha.ln()];
    let mut fa = |p: &[f64]| {
        let mut g = Mlp::zeros(pi.net.dims, true);
        actor_loss_grad(
            &pi,
            &q,
            &s,
            &eps,
            p[0].exp(),
            target,
            orth,
            &mut SacWork {
                layer_norm: ln,
                ..Default::default()
            },
            &mut g,
        )
        .alpha_loss
    };
    compare("log alpha", &mut la, &[l.alpha_loss], &mut fa);
}

#[test]
fn actor_expert_imitation_term() {
    let mut rng = Pcg64::seed_from_u64(14);
    let pi = actor(&mut rng);
    let s = states(&mut rng);
    let a = actions(&mut rng);
    let w = 2.5;
    let mut grad = Mlp::zeros(pi.net.dims, true);
    let v = actor_bc_grad(&pi, &s, &a, w, &mut None, &mut grad);
    assert!(v > 0.0);
    let mut p = pi.net.data.clone();
    let mut f = |p: &[f64]| {
        let mut x = pi.clone();
        x.net.data.copy_from_slice(p);
        let mut g = Mlp::zeros(x.net.dims, true);
        w * actor_bc_grad(&x, &s, &a, w, &mut None, &mut g)
    };
    compare("actor bc", &mut p, &grad.data, &mut f);
    // It adds to what is there (the actor's own loss gradient comes first).
    let mut twice = grad.clone();
    actor_bc_grad(&pi, &s, &a, w, &mut None, &mut twice);
    for (x, y) in twice.data.iter().zip(&grad.data) {
        assert!((x - 2.0 * y).abs() <= 1e-12 * (1.0 + y.abs()));
    }
}
