//! End-to-end learning on the Point env (its expert steers to the origin, return ≈ 37; a
//! random policy gets ≈ 0): the whole loop — expert sampling, acting, replay, absorbing
//! states, updates, evaluation — has to work for the returns to rise.

use sparsedice_tests::{registry_with_point, scratch, write_point_demos};
use trainer::{Config, TrainOptions, train};

/// Evaluation returns of a 3000-step run (10 of the 13 expert trajectories, every 2nd step).
fn returns(algo: &str) -> Vec<f64> {
    let dir = scratch(&format!("learn-{algo}"));
    let demos = dir.join("point.npz");
    write_point_demos(&demos, 12);
    let yaml = format!(
        "env: Point\nalgo: {algo}\nseed: 3\ndemos: {}\nnum_trajectories: 10\n\
         sampler: {{kind: periodic, t: 2}}\nmax_env_steps: 3000\nupdates_per_step: 2\n\
         random_steps: 500\nstart_training: 500\nbatch_size: 64\neval_interval: 500\n\
         eval_episodes: 10\ncheckpoint_interval: 0\nlearner: {{hidden: 32, pi_lr: 1e-3}}\n",
        demos.display()
    );
    let cfg = Config::from_yaml(&yaml, "learn.yaml").unwrap();
    let run = dir.join("run");
    let o = TrainOptions {
        run_dir: Some(run.clone()),
        ..TrainOptions::default()
    };
    train(&cfg, &o, &registry_with_point()).unwrap();
    let (_, rows) = trainer::metrics::read(&run.join("metrics.csv")).unwrap();
    rows.iter().map(|r| r[4].parse().unwrap()).collect()
}

fn best(r: &[f64]) -> f64 {
    r.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn bc_learns_point() {
    let r = returns("bc");
    assert!(r[0] < 5.0, "untrained {r:?}");
    assert!(*r.last().unwrap() > 30.0, "{r:?}");
}

#[test]
fn valuedice_learns_point() {
    let r = returns("valuedice");
    assert!(best(&r) > 30.0, "{r:?}");
}

#[test]
fn sparsedice_learns_point() {
    let r = returns("sparsedice");
    // Reaches the expert's ≈ 37 and holds it to the end (untrained: < 5).
    assert!(r[0] < 5.0, "untrained {r:?}");
    assert!(best(&r) > 30.0 && *r.last().unwrap() > 30.0, "{r:?}");
}

#[test]
fn dac_learns_point() {
    let r = returns("dac");
    assert!(best(&r) > 30.0, "{r:?}");
}
