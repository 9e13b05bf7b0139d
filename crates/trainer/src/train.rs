//! The training loop (spec: valuedice.md "Training loop"):
//!
//! ```text
//! eval at step 0
//! repeat until max_env_steps:
//!     a = uniform[-1,1]                       while t < random_steps
//!       = clip(tanh(μ(s)) + N(0, σ²), -1, 1)  afterwards (σ = action_noise)
//!       ~ π(·|s)                              instead, for DAC (`exploration`)
//!     s' = env.step(a); termination -> s' = absorbing, plus `absorbing_per_episode`
//!          absorbing->absorbing transitions (bounded by the steps left in the episode)
//!     replay <- (s, a, s')
//!     t >= start_training: `updates_per_step` learner updates on (expert batch, replay batch;
//!          DAC also a SAC batch drawn from expert ∪ replay)
//!     every eval_interval steps: evaluate on the second core, one metrics row
//!     every checkpoint_interval steps, on SIGINT/SIGTERM: checkpoint
//! ```
//! `bc` runs the same schedule without touching the env or the replay buffer.

use crate::checkpoint::{Checkpoint, CheckpointRef, LoopState};
use crate::config::{Config, Exploration};
use crate::error::{Result, TrainError, is_out_of_space};
use crate::expert::{self, BatchBuffers, ExpertData, encode_obs};
use crate::failpoint;
use crate::lock::{self, RunLock};
use crate::metrics::{LOSS_COLUMNS, MetricsWriter, Row};
use crate::policy::{self, PolicyFile, Rollouts};
use crate::registry::EnvRegistry;
use crate::replay::{ReplayBuffer, absorbing_state};
use crate::rundir::{self, RunDir};
use crate::signals;
use envs::Env;
use indicatif::{ProgressBar, ProgressStyle};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde_json::json;
use sparsedice_core::{Actor, Algo, Learner};
use std::path::{Path, PathBuf};
use std::thread::ScopedJoinHandle;
use std::time::Instant;

/// How a `train` call is driven (not part of the config: none of it changes the results).
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// The config file (its stem names the default run directory).
    pub config_path: Option<PathBuf>,
    /// Overrides the config's run directory.
    pub run_dir: Option<PathBuf>,
    /// Show the progress bar (stderr).
    pub progress: bool,
    /// Without the bar: one line per evaluation on stderr.
    pub log: bool,
    /// Install SIGINT/SIGTERM handlers.
    pub handle_signals: bool,
    /// Test hook: behave as if interrupted once this many env steps are done.
    pub stop_after_env_steps: Option<u64>,
    /// Test hook: poison the expert batch of this update with NaN (exercises divergence).
    pub inject_nan_at_update: Option<u64>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Completed {
        run_dir: PathBuf,
        final_return: f64,
        best_return: f64,
    },
    AlreadyComplete {
        run_dir: PathBuf,
    },
    Interrupted {
        run_dir: PathBuf,
        env_step: u64,
        signal: Option<i32>,
    },
}

/// Loop-RNG stream, kept apart from the learner's and the samplers' (which use `seed`).
const LOOP_STREAM: u64 = 0x5EED_1007;

/// Replay rows reserved up front at most (the buffer grows past this if the run needs it): a
/// huge `max_env_steps` must not turn into one huge allocation at start.
const MAX_RESERVE_ROWS: u64 = 1 << 21;

/// A metrics row waiting for its evaluation (running on the second core).
struct PendingEval<'s> {
    row: Row,
    actor: Actor,
    handle: ScopedJoinHandle<
        's,
        (
            Box<dyn Env>,
            std::result::Result<Rollouts, policy::RolloutError>,
        ),
    >,
}

/// Everything the loop mutates.
struct Run {
    cfg: Config,
    dir: RunDir,
    expert: ExpertData,
    learner: Learner,
    replay: ReplayBuffer,
    rng: Pcg64,
    env: Box<dyn Env>,
    state: LoopState,
    metrics: MetricsWriter,
    losses: MetricsWriter,
    last_checkpoint: String,
    session_start: Instant,
    session_wall_base: f64,
    log: bool,
}

impl Run {
    fn wall_s(&self) -> f64 {
        self.session_wall_base + self.session_start.elapsed().as_secs_f64()
    }

    fn checkpoint(&mut self, env_step: u64) -> Result<()> {
        let metrics_len = self.metrics.sync()?;
        let losses_len = self.losses.sync()?;
        self.state.wall_s = self.wall_s();
        let config_yaml = self.cfg.to_yaml()?;
        // Borrowed: no copy of the learner or the replay buffer (peak memory).
        let ck = CheckpointRef {
            config_yaml: &config_yaml,
            demos_sha256: &self.expert.sha256,
            normalizer_shift: &self.expert.normalizer.shift,
            normalizer_scale: &self.expert.normalizer.scale,
            learner: &self.learner,
            replay: &self.replay,
            rng: &self.rng,
            env: (self.cfg.algo != Algo::Bc).then(|| self.env.snapshot()),
            state: &self.state,
            metrics_len,
            losses_len,
        };
        ck.save(&self.dir.checkpoint())?;
        self.last_checkpoint =
            format!("{} at env step {env_step}", self.dir.checkpoint().display());
        Ok(())
    }

    fn policy_file(&self, actor: &Actor, eval_return: Option<f64>) -> PolicyFile {
        PolicyFile {
            format: policy::POLICY_FORMAT,
            env: self.cfg.env.clone(),
            env_id: self.env.id().to_string(),
            obs_dim: self.env.obs_dim(),
            act_dim: self.env.act_dim(),
            algo: self.cfg.algo.name().into(),
            env_step: self.state.env_step,
            update: self.learner.updates(),
            eval_return_mean: eval_return,
            normalizer_shift: self.expert.normalizer.shift.clone(),
            normalizer_scale: self.expert.normalizer.scale.clone(),
            actor: actor.clone(),
        }
    }

    fn diverged(&self, message: String) -> TrainError {
        let err = TrainError::Diverged {
            env_step: self.state.env_step,
            update: self.learner.updates(),
            message: message.clone(),
            last_checkpoint: if self.last_checkpoint.is_empty() {
                "none".into()
            } else {
                self.last_checkpoint.clone()
            },
        };
        let _ = self.dir.write_status(
            "diverged",
            self.state.env_step,
            self.learner.updates(),
            json!({ "message": message, "last_checkpoint": self.last_checkpoint }),
        );
        err
    }

    /// Close the metrics interval at the current step: a row without its evaluation yet.
    fn take_row(&mut self) -> Row {
        let wall = self.wall_s();
        let s = &mut self.state;
        let n = s.interval_updates;
        let mean = |sum: f64| (n > 0).then(|| sum / n as f64);
        let dt = wall - s.interval_start_wall_s;
        let row = Row {
            env_step: s.env_step,
            update: self.learner.updates(),
            episodes: s.episodes,
            train_return_mean: (s.train_episodes_in_interval > 0)
                .then(|| s.train_return_sum / s.train_episodes_in_interval as f64),
            eval: Default::default(),
            nu_loss: mean(s.nu_loss_sum),
            pi_loss: mean(s.pi_loss_sum),
            env_warnings: s.env_warnings,
            updates_per_s: if dt > 0.0 { n as f64 / dt } else { 0.0 },
            wall_s: wall,
            losses: s
                .loss_sums
                .iter()
                .zip(&s.loss_counts)
                .map(|(&sum, &c)| (c > 0).then(|| sum / c as f64))
                .collect(),
        };
        s.loss_sums.fill(0.0);
        s.loss_counts.fill(0);
        s.nu_loss_sum = 0.0;
        s.pi_loss_sum = 0.0;
        s.interval_updates = 0;
        s.train_return_sum = 0.0;
        s.train_episodes_in_interval = 0;
        s.env_warnings = 0;
        s.interval_start_wall_s = wall;
        row
    }

    /// Wait for the pending evaluation, write its row and the policy files.
    fn finish_eval(
        &mut self,
        p: PendingEval<'_>,
        eval_env: &mut Option<Box<dyn Env>>,
        pb: &ProgressBar,
    ) -> Result<f64> {
        let (env, result) = p
            .handle
            .join()
            .map_err(|_| self.diverged("evaluation thread panicked".into()))?;
        *eval_env = Some(env);
        let rollouts = result.map_err(|e| self.diverged(e.to_string()))?;
        let mut row = p.row;
        row.eval = rollouts.summary();
        row.env_warnings += rollouts.warnings;
        if !row.eval.return_mean.is_finite() {
            return Err(self.diverged(format!("evaluation return is {}", row.eval.return_mean)));
        }
        self.metrics.write(&row)?;
        self.losses.write_line(&row.losses_csv())?;
        let ret = row.eval.return_mean;
        let mut pf = self.policy_file(&p.actor, Some(ret));
        pf.env_step = row.env_step;
        pf.update = row.update;
        if self.state.best_eval_return.is_none_or(|b| ret > b) {
            self.state.best_eval_return = Some(ret);
            pf.save(&self.dir.file("policy_best.json"))?;
        }
        pf.save(&self.dir.file("policy.json"))?;
        let every = self.cfg.policy_interval;
        if every > 0 && row.env_step.is_multiple_of(every) {
            let dir = self.dir.file("policies");
            std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
            pf.save(&dir.join(format!("policy-{:08}.json", row.env_step)))?;
        }
        let msg = format!(
            "step {} | eval {:.1} ± {:.1} (len {:.0}) | best {:.1} | {:.0} upd/s",
            row.env_step,
            ret,
            row.eval.return_std,
            row.eval.length_mean,
            self.state.best_eval_return.unwrap_or(ret),
            row.updates_per_s
        );
        if pb.is_hidden() {
            if self.log {
                eprintln!("{msg}");
            }
        } else {
            pb.set_message(format!("eval {ret:.1} | {:.0} upd/s", row.updates_per_s));
            pb.println(msg);
        }
        Ok(ret)
    }
}

/// Train (or resume) the run `cfg` describes. The library entry point; the CLI calls this.
///
/// A write that fails for lack of space is returned as [`TrainError::StorageFull`] (exit code
/// 4), naming the file and the checkpoint a rerun resumes from.
pub fn train(cfg: &Config, opts: &TrainOptions, registry: &EnvRegistry) -> Result<Outcome> {
    cfg.validate()?;
    if opts.handle_signals {
        // From the start, so that a signal during setup (Slurm may warn at any time) stops the
        // run at its first step with a checkpoint instead of killing it. A signal that stopped
        // an earlier run in this process does not stop this one.
        signals::clear();
        signals::install();
    }
    let dir_path = opts
        .run_dir
        .clone()
        .unwrap_or_else(|| cfg.run_dir_for(opts.config_path.as_deref()));
    train_in(cfg, opts, registry, dir_path.clone()).map_err(|e| storage_context(e, &dir_path))
}

/// An out-of-space I/O error becomes [`TrainError::StorageFull`], saying which checkpoint a
/// rerun resumes from (loaded and checked here, so "intact" is a fact, not a hope).
fn storage_context(e: TrainError, dir: &Path) -> TrainError {
    match e {
        TrainError::Io { path, source } if is_out_of_space(&source) => {
            let ck = dir.join("checkpoint.bin");
            let checkpoint = if !ck.exists() {
                "no checkpoint was written yet: a rerun starts the run from the beginning".into()
            } else {
                match Checkpoint::load(&ck) {
                    Ok(c) => format!(
                        "{} at env step {} is intact",
                        ck.display(),
                        c.state.env_step
                    ),
                    Err(e) => e.to_string(),
                }
            };
            TrainError::StorageFull {
                path,
                source,
                checkpoint,
            }
        }
        e => e,
    }
}

fn train_in(
    cfg: &Config,
    opts: &TrainOptions,
    registry: &EnvRegistry,
    dir_path: PathBuf,
) -> Result<Outcome> {
    let dir = RunDir::create(&dir_path)?;
    // One writer per run directory, until this function returns.
    let _lock = RunLock::acquire(&dir_path)?;
    dir.remove_stale_temps()?;
    // A complete run is done unless the config raised `max_env_steps` (train longer).
    if dir.completed_at()?.is_some_and(|t| t >= cfg.max_env_steps) && dir.checkpoint().is_file() {
        return Ok(Outcome::AlreadyComplete { run_dir: dir_path });
    }
    let mut env = registry.make(&cfg.env, &cfg.env_options)?;
    let eval_env = registry.make(&cfg.env, &cfg.env_options)?;
    let (obs_dim, act_dim) = (env.obs_dim(), env.act_dim());
    let expert = expert::load(cfg, env.as_ref())?;
    let s_dim = obs_dim + 1;

    let resume = if dir.checkpoint().is_file() {
        Some(Checkpoint::load(&dir.checkpoint())?)
    } else {
        None
    };
    let run_parts = match resume {
        Some(ck) => {
            if let Some(diff) = rundir::config_difference(&ck.config_yaml, cfg)? {
                return Err(TrainError::RunDir {
                    path: dir_path,
                    message: format!(
                        "holds a run with a different config ({diff}); choose another run_dir or delete it"
                    ),
                });
            }
            if ck.state.env_step > cfg.max_env_steps {
                return Err(TrainError::RunDir {
                    path: dir_path,
                    message: format!(
                        "holds a run at env step {}, past max_env_steps {}; a run can be extended, not shortened",
                        ck.state.env_step, cfg.max_env_steps
                    ),
                });
            }
            if ck.demos_sha256 != expert.sha256 {
                return Err(TrainError::RunDir {
                    path: dir_path,
                    message: format!(
                        "was trained on demos with sha256 {}, but {} has {}",
                        ck.demos_sha256,
                        expert.path.display(),
                        expert.sha256
                    ),
                });
            }
            if ck.learner.algo() != cfg.algo
                || ck.learner.dims() != (s_dim, act_dim)
                || ck.replay.capacity() != cfg.replay_capacity.map(|c| c as usize)
                || ck.env.is_some() != (cfg.algo != Algo::Bc)
            {
                return Err(TrainError::Checkpoint {
                    path: dir.checkpoint(),
                    message: format!(
                        "holds a {} learner with dims {:?} and replay capacity {:?}, but the \
                         config asks for {} on {} ({s_dim}/{act_dim}) with {:?}; choose another \
                         run_dir or delete it",
                        ck.learner.algo().name(),
                        ck.learner.dims(),
                        ck.replay.capacity(),
                        cfg.algo.name(),
                        cfg.env,
                        cfg.replay_capacity
                    ),
                });
            }
            if let Some(snap) = &ck.env {
                env.restore(snap).map_err(|source| TrainError::Env {
                    env: cfg.env.clone(),
                    source,
                })?;
            }
            let metrics = MetricsWriter::open(&dir.metrics(), Some(ck.metrics_len))?;
            let losses = MetricsWriter::open_with(
                &dir.file("losses.csv"),
                &LOSS_COLUMNS,
                Some(ck.losses_len),
            )?;
            let label = format!(
                "{} at env step {}",
                dir.checkpoint().display(),
                ck.state.env_step
            );
            // A raised budget: the run dir's config says what the run now trains to.
            let saved = Config::from_yaml(&ck.config_yaml, "<checkpoint config>")?;
            if saved.max_env_steps != cfg.max_env_steps {
                crate::atomic::write(&dir.file("config.yaml"), cfg.to_yaml()?.as_bytes())?;
            }
            note_session(&dir, ck.state.env_step)?;
            (
                ck.learner, ck.replay, ck.rng, ck.state, metrics, losses, label,
            )
        }
        None => {
            crate::atomic::write(&dir.file("config.yaml"), cfg.to_yaml()?.as_bytes())?;
            write_meta(&dir, cfg, env.as_ref(), &expert)?;
            let learner = Learner::new(cfg.algo, s_dim, act_dim, &cfg.learner, cfg.seed)?;
            let capacity = cfg.replay_capacity.map(|c| c as usize);
            let reserve = if cfg.algo == Algo::Bc {
                0
            } else {
                cfg.max_env_steps.min(MAX_RESERVE_ROWS) as usize
            };
            let replay = ReplayBuffer::new(s_dim, act_dim, capacity, reserve);
            let mut obs = vec![0.0; s_dim];
            if cfg.algo != Algo::Bc {
                encode_obs(&env.reset(Some(cfg.seed)), &expert.normalizer, &mut obs)?;
            }
            let state = LoopState {
                env_step: 0,
                episodes: 0,
                episode_step: 0,
                episode_return: 0.0,
                obs,
                nu_loss_sum: 0.0,
                pi_loss_sum: 0.0,
                loss_sums: vec![0.0; LOSS_COLUMNS.len() - 2],
                loss_counts: vec![0; LOSS_COLUMNS.len() - 2],
                interval_updates: 0,
                train_return_sum: 0.0,
                train_episodes_in_interval: 0,
                env_warnings: 0,
                wall_s: 0.0,
                interval_start_wall_s: 0.0,
                best_eval_return: None,
            };
            let metrics = MetricsWriter::open(&dir.metrics(), None)?;
            let losses = MetricsWriter::open_with(&dir.file("losses.csv"), &LOSS_COLUMNS, None)?;
            let rng = Pcg64::seed_from_u64(cfg.seed ^ LOOP_STREAM);
            (learner, replay, rng, state, metrics, losses, String::new())
        }
    };
    let (learner, replay, rng, state, metrics, losses, last_checkpoint) = run_parts;
    let fresh = last_checkpoint.is_empty();
    let session_wall_base = state.wall_s;
    let mut run = Run {
        cfg: cfg.clone(),
        dir,
        expert,
        learner,
        replay,
        rng,
        env,
        state,
        metrics,
        losses,
        last_checkpoint,
        session_start: Instant::now(),
        session_wall_base,
        log: opts.log,
    };
    run.dir.write_status(
        "running",
        run.state.env_step,
        run.learner.updates(),
        json!({}),
    )?;
    let pb = progress_bar(opts.progress, cfg.max_env_steps, run.state.env_step);
    let outcome = std::thread::scope(|scope| run_loop(&mut run, eval_env, fresh, opts, &pb, scope));
    pb.finish_and_clear();
    outcome
}

fn run_loop<'s>(
    run: &mut Run,
    eval_env: Box<dyn Env>,
    fresh: bool,
    opts: &TrainOptions,
    pb: &ProgressBar,
    scope: &'s std::thread::Scope<'s, '_>,
) -> Result<Outcome> {
    let cfg = run.cfg.clone();
    let (s_dim, act_dim) = (run.expert.obs_dim, run.expert.act_dim);
    let bc = cfg.algo == Algo::Bc;
    let (center, half) = policy::action_affine(run.env.as_ref());
    let mut scratch = StepScratch {
        max_ep: run.env.max_episode_steps() as u64,
        absorbing: absorbing_state(s_dim),
        center,
        half,
        act: vec![0.0; act_dim],
        noise: vec![0.0; act_dim],
        env_act: vec![0.0; act_dim],
        next_obs: vec![0.0; s_dim],
        step: envs::Step::default(),
    };
    let mut buffers = BatchBuffers::new(cfg.batch_size, s_dim, act_dim);
    if cfg.algo == Algo::Dac {
        buffers = buffers.with_sac(s_dim, act_dim);
    }
    let mut eval_env = Some(eval_env);
    let mut pending: Option<PendingEval<'s>> = None;
    let eval_seed = cfg.seed + 1;

    // Spawn the evaluation of the current actor; its row is written when it is joined.
    let spawn_eval =
        |run: &mut Run, eval_env: &mut Option<Box<dyn Env>>| -> Option<PendingEval<'s>> {
            let row = run.take_row();
            let actor = run.learner.actor().clone();
            let mut env = eval_env.take()?;
            let (a, norm, episodes) = (
                actor.clone(),
                run.expert.normalizer.clone(),
                cfg.eval_episodes,
            );
            let handle = scope.spawn(move || {
                let r = policy::evaluate(&a, env.as_mut(), &norm, episodes, eval_seed);
                (env, r)
            });
            Some(PendingEval { row, actor, handle })
        };

    if fresh {
        pending = spawn_eval(run, &mut eval_env);
    }
    let mut last_return = f64::NAN;
    while run.state.env_step < cfg.max_env_steps {
        let stop_hook = opts
            .stop_after_env_steps
            .is_some_and(|k| run.state.env_step >= k);
        let signal = if opts.handle_signals {
            signals::pending()
        } else {
            None
        };
        if signal.is_some() || stop_hook {
            if let Some(p) = pending.take() {
                run.finish_eval(p, &mut eval_env, pb)?;
            }
            let t = run.state.env_step;
            run.checkpoint(t)?;
            let why = signal.map_or("stop_after_env_steps", signals::name);
            run.dir.write_status(
                "interrupted",
                t,
                run.learner.updates(),
                json!({ "by": why }),
            )?;
            return Ok(Outcome::Interrupted {
                run_dir: run.dir.path.clone(),
                env_step: t,
                signal,
            });
        }

        if !bc {
            env_step(run, &cfg, &mut scratch)?;
        } else {
            run.state.env_step += 1;
        }
        let t = run.state.env_step;
        if bc || t >= cfg.start_training {
            for _ in 0..cfg.updates_per_step {
                update(run, bc, &mut buffers, opts)?;
            }
        }
        failpoint::hit("step", Path::new("")).map_err(|e| TrainError::io(&run.dir.path, e))?;
        pb.set_position(t);
        // Write an evaluation's row as soon as it is done (checkpoints wait for it anyway).
        if pending.as_ref().is_some_and(|p| p.handle.is_finished())
            && let Some(p) = pending.take()
        {
            last_return = run.finish_eval(p, &mut eval_env, pb)?;
        }

        let eval_due = t.is_multiple_of(cfg.eval_interval) || t == cfg.max_env_steps;
        let checkpoint_due = cfg.checkpoint_interval > 0
            && t.is_multiple_of(cfg.checkpoint_interval)
            || t == cfg.max_env_steps;
        if eval_due {
            if let Some(p) = pending.take() {
                last_return = run.finish_eval(p, &mut eval_env, pb)?;
            }
            pending = spawn_eval(run, &mut eval_env);
        }
        if checkpoint_due {
            if let Some(p) = pending.take() {
                last_return = run.finish_eval(p, &mut eval_env, pb)?;
            }
            run.checkpoint(t)?;
        }
    }
    if let Some(p) = pending.take() {
        last_return = run.finish_eval(p, &mut eval_env, pb)?;
    }
    if last_return.is_nan() {
        // Resumed from the final checkpoint (the previous session died before writing
        // status.json): the final evaluation is the last row that checkpoint kept.
        last_return = last_eval_return(&run.dir.metrics()).unwrap_or(f64::NAN);
    }
    let best = run.state.best_eval_return.unwrap_or(last_return);
    run.dir.write_status(
        "complete",
        run.state.env_step,
        run.learner.updates(),
        json!({ "final_eval_return": last_return, "best_eval_return": best, "wall_s": run.wall_s() }),
    )?;
    Ok(Outcome::Completed {
        run_dir: run.dir.path.clone(),
        final_return: last_return,
        best_return: best,
    })
}

/// `eval_return_mean` of the last row of a metrics file.
fn last_eval_return(path: &Path) -> Option<f64> {
    let (header, rows) = crate::metrics::read(path).ok()?;
    let col = header.iter().position(|h| h == "eval_return_mean")?;
    rows.last()?.get(col)?.parse().ok()
}

/// Buffers reused by every env step (no allocation on the hot path).
struct StepScratch {
    max_ep: u64,
    absorbing: Vec<f32>,
    center: Vec<f64>,
    half: Vec<f64>,
    act: Vec<f32>,
    noise: Vec<f32>,
    env_act: Vec<f64>,
    next_obs: Vec<f32>,
    step: envs::Step,
}

/// One environment step: act, step, store the transition (and absorbing ones), handle the
/// episode's end.
fn env_step(run: &mut Run, cfg: &Config, x: &mut StepScratch) -> Result<()> {
    if run.state.env_step < cfg.random_steps {
        for a in x.act.iter_mut() {
            *a = run.rng.random_range(-1.0f32..=1.0);
        }
    } else if cfg.exploration.resolve(cfg.algo) == Exploration::Sample {
        for e in x.noise.iter_mut() {
            *e = run.rng.sample(StandardNormal);
        }
        run.learner
            .actor()
            .sample(&run.state.obs, &x.noise, &mut x.act);
        if x.act.iter().any(|a| !a.is_finite()) {
            return Err(run.diverged("the actor produced a non-finite action".into()));
        }
    } else {
        run.learner.actor().mode(&run.state.obs, &mut x.act);
        for a in x.act.iter_mut() {
            let noise: f64 = run.rng.sample(StandardNormal);
            *a = (*a + (cfg.action_noise * noise) as f32).clamp(-1.0, 1.0);
        }
        if x.act.iter().any(|a| !a.is_finite()) {
            return Err(run.diverged("the actor produced a non-finite action".into()));
        }
    }
    policy::to_env_action(&x.act, &x.center, &x.half, &mut x.env_act);
    run.env
        .step_into(&x.env_act, &mut x.step)
        .map_err(|source| TrainError::Env {
            env: cfg.env.clone(),
            source,
        })?;
    let step = &x.step;
    let s = &mut run.state;
    s.env_warnings += u64::from(step.warnings);
    s.episode_return += step.reward;
    s.episode_step += 1;
    s.env_step += 1;
    if step.terminated {
        x.next_obs.copy_from_slice(&x.absorbing);
    } else {
        encode_obs(&step.obs, &run.expert.normalizer, &mut x.next_obs)?;
    }
    run.replay.push(&s.obs, &x.act, &x.next_obs);
    if step.terminated {
        // Reference: absorbing transitions only while the episode could still have run.
        let room = x.max_ep.saturating_sub(s.episode_step);
        let n = (cfg.absorbing_per_episode as u64).min(room) as usize;
        run.replay.push_absorbing(n, &mut run.rng, &mut x.act);
    }
    if step.terminated || step.truncated || s.episode_step >= x.max_ep {
        s.episodes += 1;
        s.train_return_sum += s.episode_return;
        s.train_episodes_in_interval += 1;
        s.episode_return = 0.0;
        s.episode_step = 0;
        let raw = run.env.reset(None);
        encode_obs(&raw, &run.expert.normalizer, &mut s.obs)?;
    } else {
        s.obs.copy_from_slice(&x.next_obs);
    }
    Ok(())
}

fn update(run: &mut Run, bc: bool, buffers: &mut BatchBuffers, opts: &TrainOptions) -> Result<()> {
    run.expert.sample(&mut run.rng, buffers);
    if bc {
        buffers.mirror_expert_into_replay();
    } else {
        run.replay.sample(
            &mut run.rng,
            &mut buffers.rb_s,
            &mut buffers.rb_a,
            &mut buffers.rb_s2,
        );
        if run.cfg.algo == Algo::Dac {
            let f = run.cfg.learner.dac_params().sac_expert_fraction;
            sample_sac_batch(&run.expert, &run.replay, f, &mut run.rng, buffers);
        }
    }
    if opts.inject_nan_at_update == Some(run.learner.updates()) {
        buffers.expert_s.iter_mut().for_each(|x| *x = f32::NAN);
    }
    let stats = match run.learner.update(&buffers.batch()) {
        Ok(s) => s,
        Err(e) => return Err(run.diverged(e.to_string())),
    };
    if !(stats.nu_loss.is_finite() && stats.pi_loss.is_finite()) {
        return Err(run.diverged(format!("losses nu {} pi {}", stats.nu_loss, stats.pi_loss)));
    }
    let s = &mut run.state;
    s.nu_loss_sum += stats.nu_loss as f64;
    s.pi_loss_sum += stats.pi_loss as f64;
    for (name, v) in stats.named() {
        // Each algorithm's own terms only (the others are reported as 0 by the learner).
        let own = match run.cfg.algo {
            Algo::Bc => matches!(name, "pi_loss" | "orth_reg" | "bc_loss"),
            Algo::Dac => {
                matches!(
                    name,
                    "nu_loss" | "pi_loss" | "orth_reg" | "bc" | "state_slope"
                ) || sparsedice_core::DacStats::NAMES.contains(&name)
            }
            Algo::ValueDice | Algo::SparseDice => name != "bc_loss",
        };
        if !own {
            continue;
        }
        if let Some(k) = LOSS_COLUMNS[2..].iter().position(|&c| c == name) {
            s.loss_sums[k] += v as f64;
            s.loss_counts[k] += 1;
        }
    }
    s.interval_updates += 1;
    Ok(())
}

/// DAC's SAC batch: rows drawn uniformly from the expert examples and the policy's
/// transitions together (the reference's SAC replay starts with the expert data, then receives
/// every policy transition), or a fixed share of expert rows (`dac.sac_expert_fraction`).
fn sample_sac_batch(
    expert: &ExpertData,
    replay: &ReplayBuffer,
    expert_fraction: Option<f64>,
    rng: &mut Pcg64,
    b: &mut BatchBuffers,
) {
    let (od, ad) = (expert.obs_dim, expert.act_dim);
    let (ne, total) = (expert.len(), expert.len() + replay.len());
    let n_expert = expert_fraction.map(|f| (f * b.rows as f64).round() as usize);
    for r in 0..b.rows {
        let i = match n_expert {
            None => rng.random_range(0..total),
            Some(k) if r < k => rng.random_range(0..ne),
            Some(_) => ne + rng.random_range(0..replay.len()),
        };
        let (s, a, s2) = if i < ne {
            expert.row(i)
        } else {
            replay.row(i - ne)
        };
        b.sac_s[r * od..(r + 1) * od].copy_from_slice(s);
        b.sac_a[r * ad..(r + 1) * ad].copy_from_slice(a);
        b.sac_s2[r * od..(r + 1) * od].copy_from_slice(s2);
    }
}

fn progress_bar(show: bool, len: u64, pos: u64) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} env steps (eta {eta}) {msg}",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_position(pos);
    pb
}

fn write_meta(dir: &RunDir, cfg: &Config, env: &dyn Env, expert: &ExpertData) -> Result<()> {
    let meta = json!({
        "trainer_version": env!("CARGO_PKG_VERSION"),
        "crates": {
            "trainer": env!("CARGO_PKG_VERSION"),
            "envs": env!("CARGO_PKG_VERSION"),
            "sparsedice-core": env!("CARGO_PKG_VERSION"),
            "demos": env!("CARGO_PKG_VERSION"),
        },
        "git_revision": rundir::GIT_REVISION,
        "rustc": env!("SPARSEDICE_RUSTC_VERSION"),
        "mujoco_version": mujoco_sys::library_version(),
        "seed": cfg.seed,
        "env": cfg.env,
        "env_id": env.id(),
        "obs_dim": env.obs_dim(),
        "act_dim": env.act_dim(),
        "algo": cfg.algo.name(),
        "demos": expert.path.display().to_string(),
        "demos_sha256": expert.sha256,
        "demos_trajectories_in_file": expert.trajectories_in_file,
        "num_trajectories": cfg.num_trajectories,
        "expert_examples": expert.examples,
        "expert_rows_with_absorbing": expert.len(),
        "started_unix": rundir::unix_time(),
        "command_line": std::env::args().collect::<Vec<_>>(),
        "trainer_binary": trainer_binary(),
        "sessions": [ session(0) ],
    });
    dir.write_json("meta.json", &meta)
}

/// The absolute path of the running trainer binary (as the OS reports it).
fn trainer_binary() -> String {
    std::env::current_exe().map_or_else(|_| "unknown".into(), |p| p.display().to_string())
}

/// One entry of meta.json's `sessions`: when, from where, by which binary, revision, process
/// and command (a run may span hosts, Slurm jobs, binaries and budgets).
fn session(from_env_step: u64) -> serde_json::Value {
    let mut v = json!({
        "started_unix": rundir::unix_time(),
        "from_env_step": from_env_step,
        "host": lock::hostname(),
        "pid": std::process::id(),
        "trainer_binary": trainer_binary(),
        "git_revision": rundir::GIT_REVISION,
        "command_line": std::env::args().collect::<Vec<_>>(),
    });
    if let (Some(job), Some(m)) = (lock::slurm_job_id(), v.as_object_mut()) {
        m.insert("slurm_job_id".into(), json!(job));
        for (key, var) in [
            ("slurm_array_job_id", "SLURM_ARRAY_JOB_ID"),
            ("slurm_array_task_id", "SLURM_ARRAY_TASK_ID"),
            ("slurm_restart_count", "SLURM_RESTART_COUNT"),
        ] {
            if let Ok(val) = std::env::var(var) {
                m.insert(key.into(), json!(val));
            }
        }
    }
    v
}

/// Record a resumed session in meta.json.
fn note_session(dir: &RunDir, env_step: u64) -> Result<()> {
    if let Some(mut meta) = dir.read_json("meta.json")? {
        if let Some(list) = meta.get_mut("sessions").and_then(|s| s.as_array_mut()) {
            list.push(session(env_step));
        }
        dir.write_json("meta.json", &meta)?;
    }
    Ok(())
}

/// Roll a saved policy out (`trainer eval`).
pub fn eval_policy(
    policy_path: &Path,
    env_name: Option<&str>,
    episodes: usize,
    seed: u64,
    env_options: &envs::EnvOptions,
    registry: &EnvRegistry,
) -> Result<Rollouts> {
    let pf = PolicyFile::load(policy_path)?;
    let name = env_name.unwrap_or(&pf.env);
    let mut env = registry.make(name, env_options)?;
    if env.obs_dim() != pf.obs_dim || env.act_dim() != pf.act_dim {
        return Err(TrainError::Policy {
            path: policy_path.to_path_buf(),
            message: format!(
                "trained on {} ({}-dim obs, {}-dim actions) but `{name}` has {} and {}",
                pf.env_id,
                pf.obs_dim,
                pf.act_dim,
                env.obs_dim(),
                env.act_dim()
            ),
        });
    }
    policy::evaluate(&pf.actor, env.as_mut(), &pf.normalizer(), episodes, seed).map_err(|e| {
        TrainError::Policy {
            path: policy_path.to_path_buf(),
            message: e.to_string(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Expert rows carry a = +1, replay rows a = −1, so a batch says where each row came from.
    fn parts() -> (ExpertData, ReplayBuffer) {
        let (od, ad, ne) = (2, 1, 7);
        let expert = ExpertData {
            path: PathBuf::from("x.npz"),
            sha256: String::new(),
            trajectories_in_file: 1,
            examples: ne,
            obs_dim: od,
            act_dim: ad,
            s: vec![0.5; ne * od],
            a: vec![1.0; ne * ad],
            s2: vec![0.5; ne * od],
            action_pool: vec![1.0; ne * ad],
            normalizer: demos::Normalizer {
                shift: vec![0.0; od - 1],
                scale: vec![1.0; od - 1],
            },
        };
        let mut replay = ReplayBuffer::new(od, ad, None, 0);
        for _ in 0..93 {
            replay.push(&[0.1, 0.0], &[-1.0], &[0.2, 0.0]);
        }
        (expert, replay)
    }

    fn expert_share(fraction: Option<f64>, seed: u64) -> f64 {
        let (expert, replay) = parts();
        let mut b = BatchBuffers::new(400, 2, 1).with_sac(2, 1);
        let mut rng = Pcg64::seed_from_u64(seed);
        sample_sac_batch(&expert, &replay, fraction, &mut rng, &mut b);
        b.sac_a.iter().filter(|&&a| a > 0.0).count() as f64 / 400.0
    }

    #[test]
    fn sac_batch_mixes_expert_and_policy_rows() {
        // Uniform over the union: 7 of 100 rows are expert rows.
        let share = expert_share(None, 1);
        assert!((share - 0.07).abs() < 0.04, "{share}");
        assert_eq!(expert_share(Some(0.25), 2), 0.25);
        assert_eq!(expert_share(Some(1.0), 3), 1.0);
        assert_eq!(expert_share(Some(0.0), 4), 0.0);
    }
}
