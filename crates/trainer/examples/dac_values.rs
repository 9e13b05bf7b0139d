//! Diagnostic: what a DAC run's discriminator pays and its critics promise, by kind of row.
//!
//! `cargo run --release -p trainer --example dac_values -- RUN_DIR`
//!
//! From the run's checkpoint: the mean logit D(s, a) (the reference reward), the mean of the
//! two critics' min Q(s, a), and their range, over the replay buffer's rows split into live
//! steps, terminal steps (s′ absorbing) and absorbing rows, and over the kept expert examples
//! with the expert's actions. With a reward r per step, a critic at its fixed point holds
//! about r / (1 − γ); a Q far above what any reward the discriminator pays can sum to has
//! diverged.
use std::path::PathBuf;
use trainer::action_error::visit_steps;
use trainer::expert::select;
use trainer::{Checkpoint, Config, EnvRegistry, PolicyFile};

#[derive(Default)]
struct Acc {
    n: usize,
    logit: f64,
    q: f64,
    q_min: f64,
    q_max: f64,
}

impl Acc {
    fn add(&mut self, logit: f32, q: f32) {
        let q = f64::from(q);
        if self.n == 0 {
            (self.q_min, self.q_max) = (q, q);
        }
        self.n += 1;
        self.logit += f64::from(logit);
        self.q += q;
        self.q_min = self.q_min.min(q);
        self.q_max = self.q_max.max(q);
    }
    fn print(&self, name: &str) {
        if self.n == 0 {
            return;
        }
        let m = self.n as f64;
        println!(
            "  {name:<22} {:>8}   {:>8.3}   {:>9.1}   [{:.1}, {:.1}]",
            self.n,
            self.logit / m,
            self.q / m,
            self.q_min,
            self.q_max
        );
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir: PathBuf = std::env::args()
        .nth(1)
        .ok_or("usage: dac_values RUN_DIR")?
        .into();
    let cfg = Config::load(&dir.join("config.yaml"))?;
    let env = EnvRegistry::builtin().make(&cfg.env, &cfg.env_options)?;
    let ck = Checkpoint::load(&dir.join("checkpoint.bin"))?;
    let pf = PolicyFile::load(&dir.join("policy.json"))?;
    let dac = ck.learner.dac().ok_or("not a DAC run")?;
    let ad = pf.act_dim;
    let ln = ck.learner.hp().dac_params().critic_layer_norm;
    let value = |s: &[f32], a: &[f32]| -> (f32, f32) {
        let q = dac.q_min(s, a, ad, ln).map_or(f32::NAN, |q| q[0]);
        (dac.logit(s, a, ad)[0], q)
    };
    let flag = |s: &[f32]| s.last().is_some_and(|&f| f == 1.0);
    // Live steps, terminal steps, absorbing rows; then the absorbing state with π's action.
    let mut acc: [Acc; 4] = Default::default();
    let mut a_pi = vec![0.0f32; ad];
    for i in 0..ck.replay.len() {
        let (s, a, s2) = ck.replay.row(i);
        let (l, q) = value(s, a);
        let k = if flag(s) {
            2
        } else if flag(s2) {
            1
        } else {
            0
        };
        acc[k].add(l, q);
        if k == 2 && acc[3].n == 0 {
            pf.actor.mode(s, &mut a_pi);
            let (l, q) = value(s, &a_pi);
            acc[3].add(l, q);
        }
    }
    // Normalized inputs far outside the examples' range: dims whose examples are (near)
    // constant get scale 1 / (std + 1e-3), up to 1000.
    let od1 = pf.obs_dim + 1;
    let mut worst = vec![0.0f32; od1];
    for i in 0..ck.replay.len() {
        for (w, &x) in worst.iter_mut().zip(ck.replay.row(i).0) {
            *w = w.max(x.abs());
        }
    }
    let wide: Vec<usize> = (0..od1).filter(|&j| worst[j] > 10.0).collect();
    println!(
        "  replay states: {} of {od1} dims reach |x| > 10 after normalization (max {:.0}): {wide:?}",
        wide.len(),
        worst.iter().fold(0.0f32, |m, &x| m.max(x))
    );
    let sel = select(&cfg, env.as_ref())?;
    let mut expert = Acc::default();
    let mut x = vec![0.0f32; pf.obs_dim + 1 + ad];
    visit_steps(&sel, env.as_ref(), &pf.normalizer, |step| {
        if step.part == 0 {
            let (s, a) = x.split_at_mut(pf.obs_dim + 1);
            s.copy_from_slice(step.obs);
            for (o, &v) in a.iter_mut().zip(step.action) {
                *o = v as f32;
            }
            let (l, q) = value(s, a);
            expert.add(l, q);
        }
        Ok(())
    })?;
    let gamma = ck.learner.hp().gamma;
    println!(
        "{} (update {}, γ {gamma}, α {:.3})",
        dir.display(),
        ck.learner.updates(),
        dac.alpha()
    );
    println!("  rows                      count   D logit      min Q   Q range");
    let names = [
        "replay, live",
        "replay, terminal",
        "replay, absorbing",
        "absorbing, π's action",
    ];
    for (name, a) in names.into_iter().zip(&acc) {
        a.print(name);
    }
    expert.print("expert, kept (a*)");
    Ok(())
}
