#![allow(clippy::needless_range_loop)]
//! Central finite differences (f64, h = 1e-6) of EVERY term's gradient, both networks, at odd
//! sizes, for ValueDICE, SparseDice with and without the sigmoid, shared samples, and BC.
//! The f64 instantiation runs the same generic code as the f32 learner.
//!
//! `dice_nonlinear`'s gradient (softmax weights held constant) is that of `log Σ p e^d`, so
//! that is the function differentiated numerically for it (and for `dice_loss`, `total`).

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use sparsedice_core::BcLoss;
use sparsedice_core::actor::{Actor, ActorCache};
use sparsedice_core::bc::bc_loss_grad;
use sparsedice_core::case::term_coefs;
use sparsedice_core::engine::Engine;
use sparsedice_core::nn::Mlp;
use sparsedice_core::optim::orth_reg;
use sparsedice_core::plan::{Plan, SD_TERM_NAMES, Terms};
use sparsedice_core::shard::Nets;

const S: usize = 5;
const A: usize = 2;
const H: usize = 7;
const B: usize = 5;
const GP_W: f64 = 10.0;
const ORTH_W: f64 = 1e-4;

mod support;

use support::{World, inputs, max_abs_err, nets, normal, world_fd};

fn world(seed: u64) -> World {
    support::world(seed, S, A, H, B)
}

/// Every term's value at the world's parameters (dice_nonlinear as log Σ p e^d).
fn values(w: &World, plan: &Plan) -> Vec<(String, f64)> {
    let mut e = Engine::<f64>::new(plan.clone(), B, 1);
    let nets = nets(w);
    let t: Terms = e.forward(&nets, &inputs(w));
    let lse = e.globals.dice.max + e.globals.dice.z.ln();
    let mut scratch = Vec::new();
    let mut g = Mlp::zeros(w.pi.net.dims, true);
    let orth = orth_reg(&w.pi.net, &mut g, 0.0, &mut scratch);
    let sd = |k: usize| t.sd[k].unwrap_or(0.0);
    let mut v = vec![
        ("dice_nonlinear".to_string(), lse),
        ("dice_linear".to_string(), t.dice_linear),
        ("dice_loss".to_string(), lse - t.dice_linear),
        ("grad_penalty".to_string(), t.grad_penalty),
        ("orth_reg".to_string(), orth),
    ];
    for k in 0..7 {
        if let Some(x) = t.sd[k] {
            v.push((SD_TERM_NAMES[k].to_string(), x));
        }
    }
    if let Some(x) = t.state_slope {
        v.push(("state_slope".to_string(), x));
    }
    let wt = plan.w;
    v.push((
        "nu_total".into(),
        lse - t.dice_linear
            + GP_W * t.grad_penalty
            + plan.state_slope * t.state_slope.unwrap_or(0.0)
            + (0..5).map(|k| wt[k] * sd(k)).sum::<f64>(),
    ));
    v.push((
        "pi_total".into(),
        -(lse - t.dice_linear) + ORTH_W * orth + wt[2] * sd(2) + wt[5] * sd(5) + wt[6] * sd(6),
    ));
    v
}

fn check_config(name: &str, plan: Plan, seed: u64) {
    check_world(name, plan, world(seed));
}

fn check_world(name: &str, plan: Plan, mut w: World) {
    // analytic gradients, one coefficient set at a time
    let mut e = Engine::<f64>::new(plan.clone(), B, 1);
    let mut analytic: Vec<(String, Mlp<f64>)> = Vec::new();
    {
        let nets = nets(&w);
        let inp = inputs(&w);
        let mut terms = e.forward(&nets, &inp);
        for (key, co) in term_coefs(&plan, GP_W, ORTH_W) {
            let mut gn = Mlp::zeros(w.nu.dims, false);
            let mut gp = Mlp::zeros(w.pi.net.dims, true);
            e.backward(&nets, &inp, &co, &mut terms, &mut gn, &mut gp);
            let (net, term) = key
                .split_once('/')
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .expect("key");
            let term = if term == "total" {
                format!("{}_total", &net[5..])
            } else {
                term
            };
            analytic.push((
                format!("{net}/{term}"),
                if net == "grad_nu" { gn } else { gp },
            ));
        }
    }
    let names: Vec<String> = values(&w, &plan).into_iter().map(|(k, _)| k).collect();
    let mut checked = 0;
    for net in ["grad_nu", "grad_pi"] {
        let fd = world_fd(&mut w, net == "grad_nu", 1e-6, names.len(), &mut |w| {
            values(w, &plan)
        });
        for (key, g) in analytic.iter().filter(|(k, _)| k.starts_with(net)) {
            let term = &key[net.len() + 1..];
            let t = names
                .iter()
                .position(|n| n == term)
                .unwrap_or_else(|| panic!("{name}: no value for {key}"));
            let (err, scale) = max_abs_err(&fd[t], &g.data);
            assert!(
                err <= 1e-6 * scale.max(1e-3),
                "{name}: {key}: max |analytic − FD| = {err:.3e} (max |FD| = {scale:.3e})"
            );
            checked += 1;
        }
    }
    // Sanity: the check is not vacuous.
    assert!(checked >= 10, "{name}: only {checked} gradients checked");
    eprintln!("{name}: {checked} gradients match central differences");
}

fn plan(sigmoid: bool, w: [f64; 7], share: bool) -> Plan {
    Plan::new(S, A, H, sigmoid, 0.99, 0.1, w, share)
}

const SD_W: [f64; 7] = [1.0, 0.5, 0.7, 0.3, 0.9, 1.3, 0.6];

#[test]
fn valuedice_terms() {
    check_config("valuedice", plan(false, [0.0; 7], false), 3);
}

#[test]
fn valuedice_with_sigmoid() {
    check_config("valuedice+sigmoid", plan(true, [0.0; 7], false), 4);
}

#[test]
fn sparsedice_terms_sigmoid() {
    check_config("sparsedice", plan(true, SD_W, false), 5);
}

#[test]
fn sparsedice_terms_no_sigmoid_shared_samples() {
    check_config("sparsedice-nosig-shared", plan(false, SD_W, true), 6);
}

#[test]
fn sparsedice_gp_on_logit() {
    // The penalty on the pre-sigmoid logit: its slope no longer depends on σ′(f).
    let mut p = plan(true, SD_W, false);
    p.gp_logit = true;
    let gp = |plan: &Plan| {
        let v = values(&world(7), plan);
        v.into_iter()
            .find(|(k, _)| k == "grad_penalty")
            .map(|(_, x)| x)
    };
    let (on_logit, on_output) = (gp(&p), gp(&plan(true, SD_W, false)));
    assert!(
        on_logit
            .zip(on_output)
            .is_some_and(|(a, b)| (a - b).abs() > 1e-3),
        "the option changes nothing: {on_logit:?} vs {on_output:?}"
    );
    check_config("sparsedice-gp-logit", p, 7);
}

#[test]
fn state_slope_penalty() {
    // ν's slope in the state alone, on σ(f), on the logit, and without the sigmoid.
    for (name, sigmoid, logit, seed) in [
        ("state-slope sigmoid", true, false, 21),
        ("state-slope logit", true, true, 22),
        ("state-slope valuedice", false, false, 23),
    ] {
        let w = if sigmoid { SD_W } else { [0.0; 7] };
        let mut p = plan(sigmoid, w, false);
        p.gp_logit = logit;
        p.state_slope = 3.0;
        let ss = values(&world(seed), &p)
            .into_iter()
            .find(|(k, _)| k == "state_slope")
            .map(|(_, x)| x);
        assert!(
            ss.is_some_and(|x| x > 1e-4),
            "{name}: penalty inactive: {ss:?}"
        );
        check_config(name, p, seed);
    }
}

#[test]
fn disc_ratio_priors() {
    // Expert pairs replaced (λ = 1: their priors 0) or partly replaced (λ = 0.6) by replay pairs
    // weighted by a density ratio; ValueDICE and SparseDice. The priors are data.
    for (name, sigmoid, weight, seed) in [
        ("disc-ratio valuedice λ=1", false, 1.0, 31),
        ("disc-ratio sparsedice λ=1", true, 1.0, 32),
        ("disc-ratio valuedice λ=0.6", false, 0.6, 33),
    ] {
        let w = if sigmoid { SD_W } else { [0.0; 7] };
        let mut wd = world(seed);
        let mut rng = Pcg64::seed_from_u64(seed + 100);
        let logits = normal(&mut rng, B, 1.5);
        let mut prior = vec![0.0; 2 * B];
        let ess = sparsedice_core::ratio::priors(&logits, 0.1, weight, &mut prior);
        assert!(ess < 1.0 && ess > 1.0 / B as f64, "{name}: ess {ess}");
        assert!((prior.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let p = plan(sigmoid, w, false);
        let base = values(&wd, &p);
        wd.prior = Some(prior);
        let with = values(&wd, &p);
        let get = |v: &[(String, f64)], k: &str| v.iter().find(|(n, _)| n == k).map(|x| x.1);
        assert_ne!(
            get(&base, "dice_nonlinear"),
            get(&with, "dice_nonlinear"),
            "{name}: the priors must change the term"
        );
        check_world(name, p, wd);
    }
}

#[test]
fn sparsedice_single_terms() {
    // Each term alone (its own plan: the blocks it needs and nothing else).
    for k in 0..7 {
        let mut w = [0.0; 7];
        w[k] = SD_W[k];
        check_config(
            &format!("sparsedice term {}", k + 1),
            plan(true, w, true),
            10 + k as u64,
        );
    }
}

#[test]
fn bc_gradient() {
    bc_gradient_for(BcLoss::Nll, 7);
    bc_gradient_for(BcLoss::Mse, 8);
}

fn bc_gradient_for(kind: BcLoss, seed: u64) {
    let w = world(seed);
    let a_star: Vec<f64> = w.data[4]
        .iter()
        .enumerate()
        .map(|(i, &x)| if i % 3 == 0 { 1.0 } else { x })
        .collect();
    let loss = |pi: &Actor<f64>| -> (f64, Mlp<f64>) {
        let mut cache = ActorCache::new(B, S, H, A);
        let mut g = Mlp::zeros(pi.net.dims, true);
        let mut scratch = Vec::new();
        let (nll, orth) = bc_loss_grad(
            pi,
            &w.data[0],
            &a_star,
            kind,
            1e-6,
            ORTH_W,
            &mut cache,
            &mut scratch,
            &mut g,
        );
        (nll + ORTH_W * orth, g)
    };
    let (_, g) = loss(&w.pi);
    let mut pi = w.pi.clone();
    let h = 1e-6;
    let mut fd = vec![0.0; g.data.len()];
    for i in 0..fd.len() {
        let x0 = pi.net.data[i];
        pi.net.data[i] = x0 + h;
        let lp = loss(&pi).0;
        pi.net.data[i] = x0 - h;
        let lm = loss(&pi).0;
        pi.net.data[i] = x0;
        fd[i] = (lp - lm) / (2.0 * h);
    }
    let scale = fd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = fd
        .iter()
        .zip(&g.data)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        scale > 1e-3 && err <= 1e-6 * scale,
        "bc {kind:?}: err {err:.3e}, scale {scale:.3e}"
    );
    // The reported loss (orth off) is the specified objective, computed independently.
    let mut cache = ActorCache::new(B, S, H, A);
    let mut g2 = Mlp::zeros(w.pi.net.dims, true);
    let mut scratch = Vec::new();
    let (value, _) = bc_loss_grad(
        &w.pi,
        &w.data[0],
        &a_star,
        kind,
        1e-6,
        0.0,
        &mut cache,
        &mut scratch,
        &mut g2,
    );
    let rows = |i: usize| (&w.data[0][i * S..(i + 1) * S], &a_star[i * A..(i + 1) * A]);
    let (mut o, mut h) = (vec![0.0; 2 * A], Vec::new());
    let per_row = |i: usize| -> f64 {
        let (s, a) = rows(i);
        match kind {
            BcLoss::Mse => {
                w.pi.net.forward_row(s, &mut h, &mut o);
                (0..A).map(|j| (o[j].tanh() - a[j]).powi(2)).sum()
            }
            BcLoss::Nll => -w.pi.log_prob_row(s, a, 1e-6, &mut scratch),
        }
    };
    let want = (0..B).map(per_row).sum::<f64>() / B as f64;
    let tol = if kind == BcLoss::Mse { 1e-12 } else { 1e-10 };
    assert!(
        want.abs() > 1e-3 && (value - want).abs() < tol,
        "bc {kind:?}: loss {value} vs independent {want}"
    );
}

/// Batch norm (statistics frozen within the update, as the learner does): the folded
/// network's gradient, unfolded by the chain rule, equals central differences of ν's loss in
/// the original parameters W, b, γ, β.
fn check_bn(mode: sparsedice_core::BatchNorm, sigmoid: bool, seed: u64) {
    use sparsedice_core::bn;
    let w = world(seed);
    let mut plan = plan(sigmoid, [0.0; 7], false);
    plan.nu_out_bias = mode == sparsedice_core::BatchNorm::Output;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut bnp: Vec<f64> = bn::init_params(mode, H).iter().map(|&x| x as f64).collect();
    for x in &mut bnp {
        *x += 0.2 * rng.sample::<f64, _>(StandardNormal);
    }
    let d = S + A;
    let mut x = vec![0.0; 2 * B * d];
    for (half, (s, a)) in [(&w.data[0], &w.data[4]), (&w.data[2], &w.data[5])]
        .into_iter()
        .enumerate()
    {
        for i in 0..B {
            x[(half * B + i) * d..(half * B + i) * d + S].copy_from_slice(&s[i * S..(i + 1) * S]);
            x[(half * B + i) * d + S..(half * B + i + 1) * d]
                .copy_from_slice(&a[i * A..(i + 1) * A]);
        }
    }
    let mut st = bn::Stats::default();
    bn::stats(&w.nu, &bnp, mode, &x, 2 * B, &mut st);
    let nu_loss = |nu: &Mlp<f64>, bnp: &[f64]| -> (f64, Mlp<f64>) {
        let mut folded = Mlp::zeros(nu.dims, plan.nu_out_bias);
        let mut st = st.clone();
        bn::fold(nu, bnp, mode, &mut st, &mut folded);
        let mut e = Engine::<f64>::new(plan.clone(), B, 1);
        let nets = Nets {
            nu: &folded,
            pi: &w.pi,
            tgt_nu: &w.tgt_nu,
            tgt_pi: &w.tgt_pi,
        };
        let inp = inputs(&w);
        let mut t = e.forward(&nets, &inp);
        let lse = e.globals.dice.max + e.globals.dice.z.ln();
        let co = sparsedice_core::plan::Coefs::losses(&plan, GP_W, ORTH_W);
        let mut gf = Mlp::zeros(nu.dims, plan.nu_out_bias);
        let mut gp = Mlp::zeros(w.pi.net.dims, true);
        e.backward(&nets, &inp, &co, &mut t, &mut gf, &mut gp);
        (lse - t.dice_linear + GP_W * t.grad_penalty, gf)
    };
    let (_, gf) = nu_loss(&w.nu, &bnp);
    let mut g = Mlp::zeros(w.nu.dims, false);
    let mut gbn = vec![0.0; bnp.len()];
    let mut folded = Mlp::zeros(w.nu.dims, plan.nu_out_bias);
    let mut st_an = st.clone();
    bn::fold(&w.nu, &bnp, mode, &mut st_an, &mut folded);
    bn::unfold(&w.nu, mode, &st_an, &gf, &mut g, &mut gbn);
    let h = 1e-6;
    // All parameters in one vector: ν's, then BN's.
    let n_nu = w.nu.data.len();
    let mut all: Vec<f64> = w.nu.data.iter().chain(&bnp).copied().collect();
    let eval = |all: &[f64]| {
        let mut nu = w.nu.clone();
        nu.data.copy_from_slice(&all[..n_nu]);
        nu_loss(&nu, &all[n_nu..]).0
    };
    let analytic: Vec<f64> = g.data.iter().chain(&gbn).copied().collect();
    let (mut err, mut scale) = (0.0f64, 0.0f64);
    for i in 0..all.len() {
        let x0 = all[i];
        all[i] = x0 + h;
        let lp = eval(&all);
        all[i] = x0 - h;
        let lm = eval(&all);
        all[i] = x0;
        let fd = (lp - lm) / (2.0 * h);
        err = err.max((fd - analytic[i]).abs());
        scale = scale.max(fd.abs());
    }
    assert!(
        scale > 1e-3 && err <= 1e-6 * scale,
        "bn {mode:?} sigmoid={sigmoid}: err {err:.3e} scale {scale:.3e}"
    );
    // The BN parameters do get a gradient.
    assert!(gbn.iter().any(|x| x.abs() > 1e-6));
}

#[test]
fn batch_norm_hidden_and_output() {
    use sparsedice_core::BatchNorm;
    check_bn(BatchNorm::Hidden, false, 21);
    check_bn(BatchNorm::Hidden, true, 22);
    check_bn(BatchNorm::Output, false, 23);
    check_bn(BatchNorm::Output, true, 24);
}
