//! `rssbench [--env Hopper] [--demos-dir DIR] [--steps N] [--every K] [--capacity C | --unbounded]`:
//! memory over a long run. Trains a small SparseDice config for N env steps (evaluating and
//! checkpointing every K) while a second thread watches `metrics.csv`; at every evaluation row
//! it prints the env step, the seconds so far, `VmRSS` and the peak `VmHWM` (from
//! `/proc/self/status`).
//!
//! With `replay_capacity` set, the resident size must stay flat once the buffer is full: the
//! last line compares the RSS at the first evaluation after the buffer filled with the RSS at
//! the end, and the exit code is 1 if it grew by more than 8 MiB and 10 %. `--unbounded`
//! (`replay_capacity: null`) shows the growth a capacity prevents.
//!
//! ```sh
//! cargo run --release -p trainer --bin rssbench -- --demos-dir ../shared/experts/datasets
//! ```

use clap::Parser;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use trainer::{Config, EnvRegistry, TrainOptions};

#[derive(Parser)]
#[command(about = "Resident memory of a long training run, sampled at every evaluation")]
struct Args {
    /// Hopper, HalfCheetah, Walker2d or Ant.
    #[arg(long, default_value = "Hopper")]
    env: String,
    /// Directory with `<Env>-v2.npz`.
    #[arg(long, default_value = "../shared/experts/datasets")]
    demos_dir: PathBuf,
    /// Env steps of the run.
    #[arg(long, default_value_t = 30_000)]
    steps: u64,
    /// Evaluate (one sample line) and checkpoint every this many env steps.
    #[arg(long, default_value_t = 2_000)]
    every: u64,
    /// Replay capacity in transitions.
    #[arg(long, default_value_t = 5_000)]
    capacity: u64,
    /// No replay capacity (the buffer keeps every transition).
    #[arg(long)]
    unbounded: bool,
    /// Width of the hidden layers.
    #[arg(long, default_value_t = 32)]
    hidden: usize,
}

/// `VmRSS` and `VmHWM` of this process, in KiB.
fn rss_kib() -> (u64, u64) {
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

fn main() -> std::process::ExitCode {
    let a = Args::parse();
    let run_dir = std::env::temp_dir().join(format!("rssbench-{}", std::process::id()));
    let capacity = if a.unbounded {
        "null".to_string()
    } else {
        a.capacity.to_string()
    };
    let yaml = format!(
        "env: {}\nalgo: sparsedice\nseed: 0\nnum_trajectories: 5\n\
         sampler: {{kind: periodic, t: 20}}\nmax_env_steps: {}\nupdates_per_step: 1\n\
         random_steps: 500\nstart_training: 500\nbatch_size: 64\neval_interval: {}\n\
         eval_episodes: 1\ncheckpoint_interval: {}\nreplay_capacity: {capacity}\n\
         demos_dir: {}\nlearner: {{hidden: {}}}\n",
        a.env,
        a.steps,
        a.every,
        a.every,
        a.demos_dir.display(),
        a.hidden
    );
    let cfg = match Config::from_yaml(&yaml, "rssbench") {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let opts = TrainOptions {
        run_dir: Some(run_dir.clone()),
        ..TrainOptions::default()
    };
    let done = AtomicBool::new(false);
    let metrics = run_dir.join("metrics.csv");
    let start = Instant::now();
    println!(
        "# {} sparsedice, hidden {}, {} env steps, replay_capacity {capacity}",
        a.env, a.hidden, a.steps
    );
    println!("env_step\tseconds\tVmRSS_MiB\tVmHWM_MiB");
    let (result, samples) = std::thread::scope(|s| {
        let sampler = s.spawn(|| {
            let mut samples: Vec<(u64, u64, u64)> = Vec::new();
            let mut rows_seen = 0;
            while !done.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(20));
                let Ok((_, rows)) = trainer::metrics::read(&metrics) else {
                    continue;
                };
                for row in rows.iter().skip(rows_seen) {
                    let step = row.first().and_then(|v| v.parse().ok()).unwrap_or(0);
                    let (rss, hwm) = rss_kib();
                    println!(
                        "{step}\t{:.1}\t{:.1}\t{:.1}",
                        start.elapsed().as_secs_f64(),
                        mib(rss),
                        mib(hwm)
                    );
                    samples.push((step, rss, hwm));
                }
                rows_seen = rows_seen.max(rows.len());
            }
            samples
        });
        let r = trainer::train(&cfg, &opts, &EnvRegistry::builtin());
        done.store(true, Ordering::SeqCst);
        (r, sampler.join().unwrap_or_default())
    });
    let _ = std::fs::remove_dir_all(&run_dir);
    if let Err(e) = result {
        eprintln!("error: {e}");
        return std::process::ExitCode::from(1);
    }
    // The buffer holds at least one row per env step: full by env step `capacity`.
    let full_at = if a.unbounded { u64::MAX } else { a.capacity };
    let after: Vec<&(u64, u64, u64)> = samples.iter().filter(|s| s.0 >= full_at).collect();
    match (after.first(), after.last()) {
        (Some(first), Some(last)) if after.len() >= 2 => {
            let growth = last.1 as f64 - first.1 as f64;
            let flat = growth <= (8.0 * 1024.0_f64).max(0.10 * first.1 as f64);
            println!(
                "# after the buffer filled (env step {} → {}): VmRSS {:.1} → {:.1} MiB \
                 ({:+.1} MiB), peak VmHWM {:.1} MiB: {}",
                first.0,
                last.0,
                mib(first.1),
                mib(last.1),
                growth / 1024.0,
                mib(last.2),
                if flat { "flat" } else { "GROWING" }
            );
            if !flat {
                return std::process::ExitCode::from(1);
            }
        }
        _ => {
            let first = samples.first().map_or(0, |s| s.1);
            let last = samples.last().map_or(0, |s| s.1);
            println!(
                "# VmRSS {:.1} → {:.1} MiB over the run (no capacity check: {})",
                mib(first),
                mib(last),
                if a.unbounded {
                    "unbounded buffer"
                } else {
                    "the buffer never filled; raise --steps"
                }
            );
        }
    }
    std::process::ExitCode::SUCCESS
}
