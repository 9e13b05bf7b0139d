//! Diagnostic: what a run's ν says about the expert's own steps.
//!
//! `cargo run --release -p trainer --example nu_gap -- RUN_DIR`
//!
//! For every step of the demonstration file, ν(s, a*) with the expert's action and
//! ν(s, π(s)) with the policy's mode action, averaged over the run's kept examples, the
//! dropped steps of its trajectories, and the other trajectories. A ν that is low on the kept
//! steps and high on the dropped ones *with the expert's actions* has learned which states
//! are examples, not which actions are the expert's: its action-gradient says little there.
//!
//! For a DAC run the same table holds the discriminator's logit D(s, a) (its reward): high
//! where it believes the pair is the expert's.
use std::path::PathBuf;
use trainer::action_error::{PART_NAMES, visit_steps};
use trainer::expert::select;
use trainer::{Checkpoint, Config, EnvRegistry, PolicyFile};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir: PathBuf = std::env::args()
        .nth(1)
        .ok_or("usage: nu_gap RUN_DIR")?
        .into();
    let cfg = Config::load(&dir.join("config.yaml"))?;
    let env = EnvRegistry::builtin().make(&cfg.env, &cfg.env_options)?;
    let ck = Checkpoint::load(&dir.join("checkpoint.bin"))?;
    let pf = PolicyFile::load(&dir.join("policy.json"))?;
    let learner = &ck.learner;
    let sigmoid = learner.hp().sigmoid(learner.algo());
    let nu = learner.nu();
    let sel = select(&cfg, env.as_ref())?;
    let od = pf.obs_dim;
    let mut x = vec![0.0f32; od + 1 + pf.act_dim];
    let (mut scratch, mut out) = (Vec::new(), [0.0f32; 1]);
    let dac = learner.dac();
    let act_dim = pf.act_dim;
    let mut value = |x: &[f32]| {
        if let Some(d) = dac {
            let (s, a) = x.split_at(x.len() - act_dim);
            return f64::from(d.logit(s, a, act_dim)[0]);
        }
        nu.forward_row(x, &mut scratch, &mut out);
        let f = f64::from(out[0]);
        if sigmoid { 1.0 / (1.0 + (-f).exp()) } else { f }
    };
    // [kept, dropped, other] × (Σ ν(s,a*), Σ ν(s,π), n)
    let mut acc = [(0.0f64, 0.0f64, 0usize); 3];
    visit_steps(&sel, env.as_ref(), &pf.normalizer, |step| {
        let (s, a) = x.split_at_mut(od + 1);
        s.copy_from_slice(step.obs);
        for (o, &v) in a.iter_mut().zip(step.action) {
            *o = v as f32;
        }
        let v_exp = value(&x);
        let (s, a) = x.split_at_mut(od + 1);
        pf.actor.mode(s, a);
        let v_pi = value(&x);
        let k = &mut acc[step.part];
        k.0 += v_exp;
        k.1 += v_pi;
        k.2 += 1;
        Ok(())
    })?;
    let what = if dac.is_some() {
        "dac): mean discriminator logit".to_string()
    } else {
        format!("sigmoid {sigmoid}): mean ν")
    };
    println!("{} (update {}, {what}", dir.display(), learner.updates());
    let f = if dac.is_some() { "D" } else { "ν" };
    println!("  part      states   {f}(s, a*)   {f}(s, π(s))");
    for (name, (se, sp, n)) in PART_NAMES.into_iter().zip(acc) {
        if n > 0 {
            let m = n as f64;
            println!("  {name:<8} {n:>7}   {:>8.4}   {:>8.4}", se / m, sp / m);
        }
    }
    Ok(())
}
