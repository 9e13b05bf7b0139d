//! Deterministic 10-episode returns of the four experts in our envs (reset seeds 1000..1009,
//! clipped mean actions, up to 1000 steps), compared with the oracle's Gymnasium numbers.
//!
//!     cargo run --release -p envs --example expert_returns [-- EXPERTS_DIR]
//!
//! Exits non-zero if a mean return is more than 1% from the reference.

use std::path::PathBuf;
use std::process::ExitCode;

use envs::expert::ExpertPolicy;
use envs::{EnvOptions, make};

/// Gymnasium 0.29.1 / MuJoCo 2.2.2 means from `experts/README.md` (Ant with contact forces).
const REFERENCE: [(&str, f64); 4] = [
    ("Hopper", 3722.0),
    ("HalfCheetah", 4173.3),
    ("Walker2d", 5384.5),
    ("Ant", 4806.5),
];

fn main() -> ExitCode {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/experts")
        });
    let mut ok = true;
    for (name, reference) in REFERENCE {
        let policy = match ExpertPolicy::load(&dir.join(name).join("policy.json")) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        };
        let mut env = match make(name, &EnvOptions::default()) {
            Ok(e) => e,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        };
        let mut returns = Vec::new();
        let mut lengths = Vec::new();
        for seed in 1000..1010 {
            let mut obs = env.reset(Some(seed));
            let (mut ret, mut len) = (0.0, 0);
            loop {
                let step = match env.step(&policy.act(&obs)) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("{e}");
                        return ExitCode::FAILURE;
                    }
                };
                ret += step.reward;
                len += 1;
                obs = step.obs;
                if step.terminated || step.truncated {
                    break;
                }
            }
            returns.push(ret);
            lengths.push(len);
        }
        let n = returns.len() as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        let rel = (mean - reference) / reference;
        let within = rel.abs() <= 0.01;
        ok &= within;
        println!(
            "{name:<12} return {mean:8.1} ± {std:5.1}  min {:7.1} max {:7.1}  lengths {:?}  reference {reference:.1}  diff {:+.2}%  {}",
            returns.iter().copied().fold(f64::INFINITY, f64::min),
            returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            lengths
                .iter()
                .min()
                .zip(lengths.iter().max())
                .unwrap_or((&0, &0)),
            100.0 * rel,
            if within {
                "ok (within 1%)"
            } else {
                "OUTSIDE 1%"
            }
        );
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
