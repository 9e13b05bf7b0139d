//! `updatebench --algo valuedice|sparsedice --dims hopper|ant --updates N [--threads 1|2]`:
//! times the full learner update (noise, forward, backward, Adam, targets) at batch 256,
//! hidden 256 on random data, and prints `updates_per_s=…`, the GEMM GFLOP/s achieved and a
//! per-phase profile.

use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, ValueEnum};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use sparsedice_core::prof::{PHASES, flops};
use sparsedice_core::{Algo, Batch, HyperParams, Learner};

#[derive(Clone, Copy, ValueEnum)]
enum AlgoArg {
    Valuedice,
    Sparsedice,
    Bc,
}

#[derive(Clone, Copy, ValueEnum)]
enum Dims {
    /// obs 11 + 1 absorbing flag, act 3
    Hopper,
    /// obs 111 + 1, act 8
    Ant,
}

#[derive(Parser)]
struct Args {
    #[arg(long, value_enum)]
    algo: AlgoArg,
    #[arg(long, value_enum)]
    dims: Dims,
    #[arg(long, default_value_t = 200)]
    updates: usize,
    #[arg(long, default_value_t = 1)]
    threads: usize,
    #[arg(long, default_value_t = 256)]
    batch: usize,
    #[arg(long, default_value_t = 256)]
    hidden: usize,
    /// Untimed updates first (page faults, caches, first-touch allocation).
    #[arg(long, default_value_t = 10)]
    warmup: usize,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let (obs, act) = match a.dims {
        Dims::Hopper => (12, 3),
        Dims::Ant => (112, 8),
    };
    let algo = match a.algo {
        AlgoArg::Valuedice => Algo::ValueDice,
        AlgoArg::Sparsedice => Algo::SparseDice,
        AlgoArg::Bc => Algo::Bc,
    };
    let hp = HyperParams {
        hidden: a.hidden,
        threads: a.threads,
        ..HyperParams::default()
    };
    let mut learner = match Learner::new(algo, obs, act, &hp, 0) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let b = a.batch;
    let mut rng = Pcg64::seed_from_u64(1);
    let mut normal =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.sample(StandardNormal)).collect() };
    let (es, es2, rs, rs2) = (
        normal(b * obs),
        normal(b * obs),
        normal(b * obs),
        normal(b * obs),
    );
    let mut rng = Pcg64::seed_from_u64(2);
    let mut unif =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
    let (ea, ra, ca) = (unif(b * act), unif(b * act), unif(b * act));
    let batch = Batch {
        expert_s: &es,
        expert_a: &ea,
        expert_s2: &es2,
        expert_contrast_a: &ca,
        rb_s: &rs,
        rb_a: &ra,
        rb_s2: &rs2,
    };
    for _ in 0..a.warmup {
        if let Err(e) = learner.update(&batch) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    let prof0 = learner.profile();
    let f0 = flops();
    let t0 = Instant::now();
    for _ in 0..a.updates {
        if let Err(e) = learner.update(&batch) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let fl = (flops() - f0) as f64;
    let n = a.updates as f64;
    let name = algo.name();
    let dims = match a.dims {
        Dims::Hopper => "hopper",
        Dims::Ant => "ant",
    };
    println!(
        "algo={name} dims={dims} threads={} batch={b} hidden={} updates={} updates_per_s={:.1} ms_per_update={:.3} gflop_per_update={:.3} gflop_per_s={:.1}",
        a.threads,
        a.hidden,
        a.updates,
        n / secs,
        1e3 * secs / n,
        fl / n / 1e9,
        fl / secs / 1e9
    );
    let prof = learner.profile();
    let total: f64 = prof.secs.iter().zip(prof0.secs).map(|(x, y)| x - y).sum();
    println!("profile (ms per update; parallel phases as seen by shard 0):");
    for (i, p) in PHASES.iter().enumerate() {
        let ms = 1e3 * (prof.secs[i] - prof0.secs[i]) / n;
        println!(
            "  {p:<32} {ms:7.3}  {:5.1}%",
            100.0 * (prof.secs[i] - prof0.secs[i]) / total.max(1e-12)
        );
    }
    println!(
        "  {:<32} {:7.3}  (wall {:.3})",
        "sum of phases",
        1e3 * total / n,
        1e3 * secs / n
    );
    ExitCode::SUCCESS
}
