//! `envbench --env NAME --steps N [--threads T]`: env steps per second against the raw physics.
//!
//! * `env_steps_per_s`: `Env::step_into` (the allocation-free path) with random actions,
//!   resetting when an episode ends; `env_alloc_steps_per_s`: the same through `Env::step`,
//!   which returns a fresh observation `Vec` each step.
//! * `raw_steps_per_s`: the same model and actions through plain `mj_step` × frame_skip (and
//!   `mj_resetData` + `mj_forward` where the env episode ended), i.e. the physics alone.
//! * `ratio = env / raw`: 1 means the env adds nothing to the physics.
//!
//! Each measurement is repeated (`--rounds`, interleaved) and the best round is reported. Wall
//! time is what a user sees; on a shared, loaded machine it mostly measures the other processes,
//! so the `*_cpu_*` lines also give rates over this thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`), which descheduling does not inflate. With `--threads T`, T
//! independent envs run on T threads and the total rate is compared with one thread's.

use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use envs::{EnvOptions, Step, canonical_name, make, models};
use mujoco_sys::{Data, Model, raw};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

#[derive(Parser)]
#[command(about = "Benchmark env.step against raw mj_step")]
struct Args {
    /// Hopper, HalfCheetah, Walker2d or Ant.
    #[arg(long)]
    env: String,
    /// Env steps per measurement.
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Also run this many independent envs on as many threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Interleaved repetitions; the best is reported.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Wall and thread-CPU clocks, read together.
#[derive(Clone, Copy)]
struct Clock {
    wall: Instant,
    cpu: f64,
}

fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out-pointer; CLOCK_THREAD_CPUTIME_ID is supported on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

impl Clock {
    fn start() -> Clock {
        Clock {
            wall: Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }
    /// (wall seconds, CPU seconds) since start.
    fn elapsed(self) -> Timing {
        Timing {
            wall: self.wall.elapsed().as_secs_f64(),
            cpu: thread_cpu_seconds() - self.cpu,
        }
    }
}

#[derive(Clone, Copy)]
struct Timing {
    wall: f64,
    cpu: f64,
}

impl Timing {
    const WORST: Timing = Timing {
        wall: f64::INFINITY,
        cpu: f64::INFINITY,
    };
    fn best(self, o: Timing) -> Timing {
        Timing {
            wall: self.wall.min(o.wall),
            cpu: self.cpu.min(o.cpu),
        }
    }
}

/// Uniform random actions in [-1, 1), drawn before timing.
fn actions(n: usize, dim: usize, seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n * dim)
        .map(|_| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        .collect()
}

/// Steps one env `acts.len() / dim` times; returns (seconds, step indices after which it reset).
fn run_env(
    name: &str,
    acts: &[f64],
    dim: usize,
    seed: u64,
    alloc: bool,
) -> Result<(Timing, Vec<usize>), String> {
    let mut env = make(name, &EnvOptions::default()).map_err(|e| e.to_string())?;
    env.reset(Some(seed));
    let n = acts.len() / dim;
    let mut ends = Vec::with_capacity(n);
    let mut step = Step::default();
    let t = Clock::start();
    for (i, a) in acts.chunks_exact(dim).enumerate() {
        let (terminated, truncated) = if alloc {
            let s = env.step(a).map_err(|e| e.to_string())?;
            (s.terminated, s.truncated)
        } else {
            env.step_into(a, &mut step).map_err(|e| e.to_string())?;
            (step.terminated, step.truncated)
        };
        if terminated || truncated {
            env.reset(None);
            ends.push(i);
        }
    }
    Ok((t.elapsed(), ends))
}

/// The physics alone: ctrl = action, `mj_step` × frame_skip, resets at the env's episode ends.
fn run_raw(
    model: &Arc<Model>,
    frame_skip: usize,
    acts: &[f64],
    dim: usize,
    ends: &[usize],
) -> Result<Timing, String> {
    let mut data = Data::new(model.clone()).map_err(|e| e.to_string())?;
    let m = model.as_ptr();
    let mut next_end = ends.iter().copied().peekable();
    let t = Clock::start();
    for (i, a) in acts.chunks_exact(dim).enumerate() {
        data.ctrl_mut().copy_from_slice(a);
        let d = data.as_mut_ptr();
        for _ in 0..frame_skip {
            // SAFETY: m and d are valid and belong together; nothing else uses `data` meanwhile.
            unsafe { raw::mj_step(m, d) };
        }
        if next_end.peek() == Some(&i) {
            next_end.next();
            // SAFETY: as above.
            unsafe {
                raw::mj_resetData(m, d);
                raw::mj_forward(m, d);
            }
        }
    }
    Ok(t.elapsed())
}

fn main() -> Result<(), String> {
    let args = Args::parse();
    let name = canonical_name(&args.env).map_err(|e| e.to_string())?;
    let probe = make(name, &EnvOptions::default()).map_err(|e| e.to_string())?;
    let dim = probe.act_dim();
    let model = Arc::new(
        Model::from_xml_str(
            &format!("{}.xml", models::file_stem(name)),
            models::xml(name),
        )
        .map_err(|e| e.to_string())?,
    );
    let frame_skip = match name {
        "Hopper" | "Walker2d" => 4,
        _ => 5,
    };
    let acts = actions(args.steps, dim, args.seed);
    let (mut best_env, mut best_alloc, mut best_raw) =
        (Timing::WORST, Timing::WORST, Timing::WORST);
    let mut episodes = 0;
    for _ in 0..args.rounds.max(1) {
        let (t_env, ends) = run_env(name, &acts, dim, args.seed, false)?;
        let t_raw = run_raw(&model, frame_skip, &acts, dim, &ends)?;
        let (t_alloc, _) = run_env(name, &acts, dim, args.seed, true)?;
        best_env = best_env.best(t_env);
        best_raw = best_raw.best(t_raw);
        best_alloc = best_alloc.best(t_alloc);
        episodes = ends.len();
    }
    let n = args.steps as f64;
    let env_rate = n / best_env.wall;
    println!(
        "env={name}-v4 steps={} frame_skip={frame_skip} episodes_ended={episodes} rounds={}",
        args.steps, args.rounds
    );
    println!("env_steps_per_s={env_rate:.0}");
    println!("env_alloc_steps_per_s={:.0}", n / best_alloc.wall);
    println!("raw_steps_per_s={:.0}", n / best_raw.wall);
    println!("ratio={:.3}", best_raw.wall / best_env.wall);
    println!("env_cpu_steps_per_s={:.0}", n / best_env.cpu);
    println!("env_alloc_cpu_steps_per_s={:.0}", n / best_alloc.cpu);
    println!("raw_cpu_steps_per_s={:.0}", n / best_raw.cpu);
    println!("ratio_cpu={:.3}", best_raw.cpu / best_env.cpu);
    if args.threads > 1 {
        let t = Instant::now();
        let results: Vec<Result<(Timing, Vec<usize>), String>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..args.threads)
                .map(|k| {
                    let acts = &acts;
                    s.spawn(move || run_env(name, acts, dim, args.seed + k as u64, false))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err("thread panicked".into())))
                .collect()
        });
        let wall = t.elapsed().as_secs_f64();
        let mut cpu_total = 0.0;
        for r in results {
            cpu_total += n / r?.0.cpu;
        }
        let total = n * args.threads as f64 / wall;
        println!("threads={} env_steps_per_s_total={total:.0}", args.threads);
        println!("scaling={:.2}", total / env_rate);
        // Each thread's rate over its own CPU time, summed: what T free cores would deliver if
        // the threads do not slow each other down (no locks, no shared writes).
        println!("cpu_env_steps_per_s_total={cpu_total:.0}");
        println!("cpu_scaling={:.2}", cpu_total / (n / best_env.cpu));
    }
    Ok(())
}
