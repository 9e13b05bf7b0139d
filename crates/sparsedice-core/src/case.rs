//! The reference oracle's case format (`../shared/ref/README.md`): load a `*.case.npz`, run
//! one update with every random draw taken from the case, and produce our values under the
//! reference's key names (`term/*`, `nu_loss`, `pi_loss`, `grad_nu/*`, `grad_pi/*`, `inter/*`).

use std::collections::BTreeMap;
use std::path::Path;

use crate::actor::Actor;
use crate::engine::Engine;
use crate::error::CoreError;
use crate::nn::{Mlp, PARAM_NAMES};
use crate::npz::{self, Array};
use crate::plan::{Coefs, Plan, SAMPLE_NAMES, SAMPLES, SD_TERM_NAMES, Term};
use crate::real::Real;
use crate::shard::{Inputs, Nets};

pub const SD_WEIGHT_KEYS: [&str; 7] = [
    "w_expert_contrastive",
    "w_rb_contrastive",
    "w_rb_expert",
    "w_expert_mean",
    "w_bellman",
    "w_bc",
    "w_self_imitation",
];
const SCALARS: [&str; 8] = [
    "gamma",
    "alpha",
    "gp_weight",
    "orth_weight",
    "nu_sigmoid",
    "gp_eps",
    "log_std_min",
    "log_std_max",
];

pub struct Case {
    pub path: String,
    pub arrays: BTreeMap<String, Array>,
    pub obs: usize,
    pub act: usize,
    pub hidden: usize,
    pub batch: usize,
}

impl Case {
    pub fn load(path: &Path) -> Result<Case, CoreError> {
        let arrays = npz::read(path)?;
        let p = path.display().to_string();
        let bad = |why: String| CoreError::Npz {
            path: p.clone(),
            why,
        };
        let dims2 = |k: &str| npz::dims2(&arrays, k, &p);
        let (batch, obs) = dims2("expert_s")?;
        let (_, act) = dims2("expert_a")?;
        let (_, hidden) = dims2("nu_W0")?;
        let d = obs + act;
        let mut want: Vec<(String, Vec<usize>)> = Vec::new();
        for pre in ["nu_", "tgt_nu_"] {
            for (k, s) in [
                ("W0", vec![d, hidden]),
                ("b0", vec![hidden]),
                ("W1", vec![hidden, hidden]),
                ("b1", vec![hidden]),
                ("W2", vec![hidden, 1]),
            ] {
                want.push((format!("{pre}{k}"), s));
            }
        }
        for pre in ["pi_", "tgt_pi_"] {
            for (k, s) in [
                ("W0", vec![obs, hidden]),
                ("b0", vec![hidden]),
                ("W1", vec![hidden, hidden]),
                ("b1", vec![hidden]),
                ("W2", vec![hidden, 2 * act]),
                ("b2", vec![2 * act]),
            ] {
                want.push((format!("{pre}{k}"), s));
            }
        }
        for k in ["expert_s", "expert_s2", "rb_s", "rb_s2"] {
            want.push((k.into(), vec![batch, obs]));
        }
        for k in ["expert_a", "rb_a", "contrast_expert_a", "uniform_a"] {
            want.push((k.into(), vec![batch, act]));
        }
        for k in SAMPLE_NAMES.iter().chain(&["rb_tgt"]) {
            want.push((format!("eps_{k}"), vec![batch, act]));
        }
        want.push(("gp_u".into(), vec![batch, 1]));
        for k in SCALARS.iter().chain(&SD_WEIGHT_KEYS) {
            want.push((k.to_string(), vec![]));
        }
        for (k, shape) in want {
            match arrays.get(&k) {
                None => return Err(bad(format!("missing key '{k}' (expected shape {shape:?})"))),
                Some(a) if a.shape != shape => {
                    return Err(bad(format!(
                        "key '{k}' has shape {:?}, expected {shape:?}",
                        a.shape
                    )));
                }
                Some(a) if a.data.iter().any(|x| !x.is_finite()) => {
                    return Err(bad(format!("key '{k}' has non-finite values")));
                }
                _ => {}
            }
        }
        Ok(Case {
            path: p,
            arrays,
            obs,
            act,
            hidden,
            batch,
        })
    }

    pub fn get(&self, k: &str) -> &[f64] {
        &self.arrays[k].data
    }
    pub fn scalar(&self, k: &str) -> f64 {
        self.arrays[k].data[0]
    }
    fn cast<T: Real>(&self, k: &str) -> Vec<T> {
        self.get(k).iter().map(|&x| T::lit(x)).collect()
    }

    pub fn nu<T: Real>(&self, prefix: &str) -> Mlp<T> {
        let mut m = Mlp::zeros([self.obs + self.act, self.hidden, self.hidden, 1], false);
        for (i, name) in PARAM_NAMES[..5].iter().enumerate() {
            let src = self.cast::<T>(&format!("{prefix}{name}"));
            m.tensor_mut(i).copy_from_slice(&src);
        }
        m
    }

    pub fn actor<T: Real>(&self, prefix: &str) -> Actor<T> {
        let mut m = Mlp::zeros([self.obs, self.hidden, self.hidden, 2 * self.act], true);
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            let src = self.cast::<T>(&format!("{prefix}{name}"));
            m.tensor_mut(i).copy_from_slice(&src);
        }
        Actor {
            net: m,
            act_dim: self.act,
            log_std_min: self.scalar("log_std_min"),
            log_std_max: self.scalar("log_std_max"),
        }
    }

    pub fn plan(&self, share: bool) -> Plan {
        let w = SD_WEIGHT_KEYS.map(|k| self.scalar(k));
        let mut p = Plan::new(
            self.obs,
            self.act,
            self.hidden,
            self.scalar("nu_sigmoid") != 0.0,
            self.scalar("gamma"),
            self.scalar("alpha"),
            w,
            share,
        );
        p.gp_eps = self.scalar("gp_eps");
        p
    }
}

/// The case's data and noise, converted to `T` (owned; borrow with [`CaseData::inputs`]).
pub struct CaseData<T> {
    pub arrays: BTreeMap<&'static str, Vec<T>>,
}

const DATA_KEYS: [&str; 18] = [
    "expert_s",
    "expert_a",
    "expert_s2",
    "rb_s",
    "rb_a",
    "rb_s2",
    "contrast_expert_a",
    "uniform_a",
    "gp_u",
    "eps_next_expert",
    "eps_next_rb",
    "eps_init",
    "eps_rb_expert",
    "eps_bellman",
    "eps_bc",
    "eps_self",
    "eps_rb_tgt",
    "gamma",
];

impl<T: Real> CaseData<T> {
    pub fn new(case: &Case) -> Self {
        CaseData {
            arrays: DATA_KEYS.iter().map(|&k| (k, case.cast::<T>(k))).collect(),
        }
    }
    pub fn inputs(&self) -> Inputs<'_, T> {
        let g = |k: &str| &self.arrays[k][..];
        Inputs {
            expert_s: g("expert_s"),
            expert_a: g("expert_a"),
            expert_s2: g("expert_s2"),
            rb_s: g("rb_s"),
            rb_a: g("rb_a"),
            rb_s2: g("rb_s2"),
            contrast_a: g("contrast_expert_a"),
            uniform_a: g("uniform_a"),
            gp_u: g("gp_u"),
            prior: None,
            eps: SAMPLES.map(|s| g(DATA_KEYS[9 + s as usize])),
            eps_tgt: g("eps_rb_tgt"),
        }
    }
}

/// The four networks of a case, converted to `T`.
pub struct CaseNets<T> {
    pub nu: Mlp<T>,
    pub pi: Actor<T>,
    pub tgt_nu: Mlp<T>,
    pub tgt_pi: Actor<T>,
}

impl<T: Real> CaseNets<T> {
    pub fn new(case: &Case) -> Self {
        CaseNets {
            nu: case.nu("nu_"),
            pi: case.actor("pi_"),
            tgt_nu: case.nu("tgt_nu_"),
            tgt_pi: case.actor("tgt_pi_"),
        }
    }
    pub fn nets(&self) -> Nets<'_, T> {
        Nets {
            nu: &self.nu,
            pi: &self.pi,
            tgt_nu: &self.tgt_nu,
            tgt_pi: &self.tgt_pi,
        }
    }
}

/// The gradient-coefficient sets the reference reports: `(key prefix, coefficients)`.
pub fn term_coefs(plan: &Plan, gp_weight: f64, orth_weight: f64) -> Vec<(String, Coefs)> {
    let one = Coefs::default;
    let mut v: Vec<(String, Coefs)> = vec![
        (
            "grad_nu/dice_nonlinear".into(),
            Coefs {
                nu_nonlinear: 1.0,
                ..one()
            },
        ),
        (
            "grad_nu/dice_linear".into(),
            Coefs {
                nu_linear: 1.0,
                ..one()
            },
        ),
        (
            "grad_nu/dice_loss".into(),
            Coefs {
                nu_nonlinear: 1.0,
                nu_linear: -1.0,
                ..one()
            },
        ),
        (
            "grad_nu/grad_penalty".into(),
            Coefs {
                nu_gp: 1.0,
                ..one()
            },
        ),
        (
            "grad_pi/dice_nonlinear".into(),
            Coefs {
                pi_nonlinear: 1.0,
                ..one()
            },
        ),
        (
            "grad_pi/dice_linear".into(),
            Coefs {
                pi_linear: 1.0,
                ..one()
            },
        ),
        (
            "grad_pi/dice_loss".into(),
            Coefs {
                pi_nonlinear: 1.0,
                pi_linear: -1.0,
                ..one()
            },
        ),
        (
            "grad_pi/orth_reg".into(),
            Coefs {
                pi_orth: 1.0,
                ..one()
            },
        ),
    ];
    // Terms 1–5 enter ν's loss.
    for t in &Term::ALL[..5] {
        if plan.on(*t) {
            let mut c = one();
            c.nu_sd[*t as usize] = 1.0;
            v.push((format!("grad_nu/{}", t.name()), c));
        }
    }
    for t in [Term::RbExpert, Term::Bc, Term::SelfImitation] {
        if plan.on(t) {
            let mut c = one();
            match t {
                Term::RbExpert => c.pi_rb_expert = 1.0,
                Term::Bc => c.pi_bc = 1.0,
                _ => c.pi_self = 1.0,
            }
            v.push((format!("grad_pi/{}", t.name()), c));
        }
    }
    if plan.state_slope != 0.0 {
        v.push((
            "grad_nu/state_slope".into(),
            Coefs {
                nu_ss: 1.0,
                ..one()
            },
        ));
    }
    let tot = Coefs::losses(plan, gp_weight, orth_weight);
    v.push(("grad_nu/total".into(), tot));
    v.push(("grad_pi/total".into(), tot));
    v
}

fn mlp_arrays<T: Real>(out: &mut BTreeMap<String, Array>, prefix: &str, net: &str, g: &Mlp<T>) {
    let d = g.dims;
    for i in 0..g.n_tensors() {
        let shape = if i % 2 == 0 {
            vec![d[i / 2], d[i / 2 + 1]]
        } else {
            vec![d[i / 2 + 1]]
        };
        let data = g.tensor(i).iter().map(|x| x.as_f64()).collect();
        out.insert(
            format!("{prefix}/{net}_{}", PARAM_NAMES[i]),
            Array::new(&shape, data),
        );
    }
}

/// Runs the case with `threads` shards; returns every reference key.
pub fn run_case<T: Real>(case: &Case, share: bool, threads: usize) -> BTreeMap<String, Array> {
    let plan = case.plan(share);
    let data = CaseData::<T>::new(case);
    let nets = CaseNets::<T>::new(case);
    let inp = data.inputs();
    let mut engine = Engine::<T>::new(plan.clone(), case.batch, threads);
    let mut terms = engine.forward(&nets.nets(), &inp);
    let mut out = BTreeMap::new();
    let mut g_nu = Mlp::<T>::zeros(nets.nu.dims, false);
    let mut g_pi = Mlp::<T>::zeros(nets.pi.net.dims, true);
    let (gp_w, orth_w) = (case.scalar("gp_weight"), case.scalar("orth_weight"));
    for (key, co) in term_coefs(&plan, gp_w, orth_w) {
        engine.backward(&nets.nets(), &inp, &co, &mut terms, &mut g_nu, &mut g_pi);
        if key.starts_with("grad_nu/") {
            mlp_arrays(&mut out, &key, "nu", &g_nu);
        } else {
            mlp_arrays(&mut out, &key, "pi", &g_pi);
        }
    }
    // `terms` now holds the totals of the last (total) coefficient set.
    let sc = |x: f64| Array::scalar(x);
    out.insert("term/dice_nonlinear".into(), sc(terms.dice_nonlinear));
    out.insert("term/dice_linear".into(), sc(terms.dice_linear));
    out.insert("term/dice_loss".into(), sc(terms.dice_loss));
    out.insert("term/grad_penalty".into(), sc(terms.grad_penalty));
    out.insert("term/orth_reg".into(), sc(terms.orth_reg));
    for (k, v) in terms.sd.iter().enumerate() {
        if let Some(v) = v {
            out.insert(format!("term/{}", SD_TERM_NAMES[k]), sc(*v));
        }
    }
    out.insert("nu_loss".into(), sc(terms.nu_loss));
    out.insert("pi_loss".into(), sc(terms.pi_loss));
    intermediates(case, &plan, &engine, &mut out);
    out
}

fn intermediates<T: Real>(
    case: &Case,
    plan: &Plan,
    engine: &Engine<T>,
    out: &mut BTreeMap<String, Array>,
) {
    let (bt, a, d) = (case.batch, case.act, plan.d());
    let col = |v: &[T]| Array::new(&[v.len(), 1], v.iter().map(|x| x.as_f64()).collect());
    // Actor samples (current π) and π_t's.
    // (name, actions, μ, log σ)
    type SampleArrays = (String, Vec<f64>, Vec<f64>, Vec<f64>);
    let mut samples: Vec<SampleArrays> = Vec::new();
    for smp in SAMPLES {
        let Some(k) = plan.block_of[smp as usize] else {
            continue;
        };
        let (mut act, mut mu, mut ls) = (vec![0.0; bt * a], vec![0.0; bt * a], vec![0.0; bt * a]);
        for sh in &engine.shards {
            let b = sh.b;
            for i in 0..b {
                let (src, dst) = ((k * b + i) * a, (sh.r0 + i) * a);
                for j in 0..a {
                    act[dst + j] = sh.pi.a[src + j].as_f64();
                    ls[dst + j] = sh.pi.log_std[src + j].as_f64();
                    mu[dst + j] = sh.pi.out[(k * b + i) * 2 * a + j].as_f64();
                }
            }
        }
        samples.push((SAMPLE_NAMES[smp as usize].to_string(), act, mu, ls));
    }
    if plan.tgt_pi {
        let (mut act, mut mu, mut ls) = (vec![0.0; bt * a], vec![0.0; bt * a], vec![0.0; bt * a]);
        for sh in &engine.shards {
            for i in 0..sh.b {
                for j in 0..a {
                    act[(sh.r0 + i) * a + j] = sh.tpi.a[i * a + j].as_f64();
                    ls[(sh.r0 + i) * a + j] = sh.tpi.log_std[i * a + j].as_f64();
                    mu[(sh.r0 + i) * a + j] = sh.tpi.out[i * 2 * a + j].as_f64();
                }
            }
        }
        samples.push(("rb_tgt".into(), act, mu, ls));
    }
    for (name, act, mu, ls) in samples {
        out.insert(format!("inter/act/{name}"), Array::new(&[bt, a], act));
        out.insert(format!("inter/mu/{name}"), Array::new(&[bt, a], mu));
        out.insert(format!("inter/log_std/{name}"), Array::new(&[bt, a], ls));
    }
    let nb = plan.nu;
    for (name, k) in [
        ("expert", nb.e),
        ("next_expert", nb.next_e),
        ("init", nb.init),
        ("rb", nb.r),
        ("next_rb", nb.next_r),
    ] {
        out.insert(format!("inter/nu/{name}"), col(engine.nu_values(k)));
    }
    let g = T::lit(plan.gamma);
    let mut diff = Vec::with_capacity(2 * bt);
    for (k, k2) in [(nb.e, nb.next_e), (nb.r, nb.next_r)] {
        for (&x, &y) in engine.nu_values(k).iter().zip(engine.nu_values(k2)) {
            diff.push(crate::valuedice::diff(x, y, g));
        }
    }
    let dice = engine.globals.dice;
    let w: Vec<T> = diff
        .iter()
        .enumerate()
        .map(|(i, &dd)| {
            let prior = if i < bt {
                (1.0 - plan.alpha) / bt as f64
            } else {
                plan.alpha / bt as f64
            };
            crate::valuedice::weight(&dice, dd, prior)
        })
        .collect();
    out.insert("inter/dice/diff".into(), col(&diff));
    out.insert("inter/dice/weights".into(), col(&w));
    // GP: X, g = c q, norms, in global order (expert-side half first).
    let (mut xs, mut gs) = (vec![0.0; 2 * bt * d], vec![0.0; 2 * bt * d]);
    for sh in &engine.shards {
        let b = sh.b;
        for half in 0..2 {
            for i in 0..b {
                let (src, dst) = (half * b + i, half * bt + sh.r0 + i);
                let row = nb.gp * b + src;
                for j in 0..d {
                    xs[dst * d + j] = sh.x[row * d + j].as_f64();
                    gs[dst * d + j] = (sh.c[row] * sh.gq_unit[src * d + j]).as_f64();
                }
            }
        }
    }
    out.insert("inter/gp/X".into(), Array::new(&[2 * bt, d], xs));
    out.insert("inter/gp/g".into(), Array::new(&[2 * bt, d], gs));
    out.insert("inter/gp/norm".into(), col(engine.gp_norms()));
    // SparseDice
    let tb = plan.tgt;
    if let Some(k) = tb.e {
        out.insert("inter/nu_tgt/expert".into(), col(engine.tgt_values(k)));
        out.insert(
            "inter/mu_D".into(),
            Array::scalar(engine.globals.mu_d.as_f64()),
        );
    }
    if let Some(k) = nb.ce {
        out.insert("inter/nu/contrast_expert".into(), col(engine.nu_values(k)));
    }
    if let Some(k) = nb.cr {
        out.insert("inter/nu/contrast_rb".into(), col(engine.nu_values(k)));
    }
    if let Some(k) = tb.r {
        out.insert("inter/nu_tgt/rb_tgt".into(), col(engine.tgt_values(k)));
    }
    if let Some(k) = nb.re {
        out.insert("inter/nu/rb_expert".into(), col(engine.nu_values(k)));
    }
    if let Some(k) = tb.next {
        let t = engine.tgt_values(k);
        out.insert("inter/nu_tgt/bellman_next".into(), col(t));
        let mu = engine.globals.mu_d;
        let target: Vec<T> = t
            .iter()
            .map(|&x| crate::sparsedice::bellman_target(mu, x, plan.gamma))
            .collect();
        out.insert("inter/bellman/target".into(), col(&target));
    }
}

/// Compares `ours` with `reference` key by key like `ref_update.py compare`: every reference
/// key must exist with the same shape, and `|ours − ref| ≤ atol + rtol·|ref|`. Returns one
/// line per key `(key, max_abs_err, max_rel_err, ok)`.
pub fn compare(
    ours: &BTreeMap<String, Array>,
    reference: &BTreeMap<String, Array>,
    rtol: f64,
    atol: f64,
) -> Result<Vec<(String, f64, f64, bool)>, String> {
    let mut rows = Vec::new();
    for (k, r) in reference {
        let o = ours
            .get(k)
            .ok_or_else(|| format!("missing key '{k}' (shape {:?} in ref)", r.shape))?;
        if o.shape != r.shape {
            return Err(format!(
                "key '{k}' has shape {:?}, ref has {:?}",
                o.shape, r.shape
            ));
        }
        let (mut mabs, mut mrel, mut ok) = (0.0f64, 0.0f64, true);
        for (&x, &y) in o.data.iter().zip(&r.data) {
            let e = (x - y).abs();
            ok &= x.is_finite() && e <= atol + rtol * y.abs();
            mabs = mabs.max(e);
            if y.abs() > atol {
                mrel = mrel.max(e / y.abs());
            }
        }
        rows.push((k.clone(), mabs, mrel, ok));
    }
    Ok(rows)
}
