//! `trainer sweep`: one config × a grid of overrides × seeds, run as child `trainer`
//! processes, `jobs` at a time. Every combination is resolved and validated before anything
//! starts; each run gets its own directory (named like a single run with the same `--set`s) and
//! a log beside it. Completed runs are skipped and interrupted ones resume, because each child
//! is an ordinary `trainer` command. The first SIGINT/SIGTERM stops launching and forwards one
//! SIGINT to every running child (they checkpoint and exit); a second one ends the sweep at
//! once, while the children still finish their checkpoints. Rerunning the sweep resumes.

use crate::config::Config;
use crate::error::{Result, TrainError};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

#[derive(Clone, Debug, Default)]
pub struct SweepSpec {
    pub config: PathBuf,
    /// Fixed overrides (`KEY=VALUE`), applied to every run.
    pub sets: Vec<String>,
    /// `(KEY, values)`: the runs are the Cartesian product over all keys.
    pub grid: Vec<(String, Vec<String>)>,
    /// Empty: the config's own seed.
    pub seeds: Vec<u64>,
    pub demos_dir: Option<PathBuf>,
    pub out_dir: Option<PathBuf>,
}

/// One child run.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    pub run_dir: PathBuf,
    /// Arguments after the program name.
    pub args: Vec<String>,
}

impl Job {
    pub fn log(&self) -> PathBuf {
        let mut name = self.run_dir.as_os_str().to_owned();
        name.push(".log");
        PathBuf::from(name)
    }
}

/// Most runs one sweep may have.
pub const MAX_RUNS: usize = 10_000;

/// Parses one `--grid KEY=V1,V2,...`.
pub fn parse_grid(arg: &str) -> Result<(String, Vec<String>)> {
    let bad = |message: String| TrainError::Invalid {
        key: "--grid",
        message,
    };
    let (key, values) = arg
        .split_once('=')
        .ok_or_else(|| bad(format!("`{arg}`: expected KEY=V1,V2,...")))?;
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).collect();
    if key.trim().is_empty() || values.iter().any(String::is_empty) {
        return Err(bad(format!(
            "`{arg}`: expected KEY=V1,V2,... with no empty value"
        )));
    }
    Ok((key.trim().to_string(), values))
}

/// Every run of the sweep, resolved and validated (a bad key or value fails here, naming it).
pub fn jobs(spec: &SweepSpec) -> Result<Vec<Job>> {
    // Count before building: a few long grids multiply into more runs than memory holds.
    let runs = spec
        .grid
        .iter()
        .map(|(_, v)| v.len())
        .chain([spec.seeds.len().max(1)])
        .try_fold(1usize, usize::checked_mul)
        .filter(|&n| n <= MAX_RUNS);
    if runs.is_none() {
        let sizes: Vec<String> = spec
            .grid
            .iter()
            .map(|(k, v)| format!("{k}: {}", v.len()))
            .collect();
        return Err(TrainError::Invalid {
            key: "--grid",
            message: format!(
                "the grid ({}) times {} seeds is more than {MAX_RUNS} runs; split the sweep",
                sizes.join(", "),
                spec.seeds.len().max(1)
            ),
        });
    }
    let mut combos: Vec<Vec<String>> = vec![vec![]];
    for (key, values) in &spec.grid {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push(format!("{key}={v}"));
                    c
                })
            })
            .collect();
    }
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for combo in combos {
        let sets: Vec<String> = spec.sets.iter().cloned().chain(combo).collect();
        let mut cfg = Config::load_with_overrides(&spec.config, &sets)?;
        if let Some(d) = &spec.out_dir {
            cfg.out_dir = d.clone();
        }
        let seeds = if spec.seeds.is_empty() {
            vec![cfg.seed]
        } else {
            spec.seeds.clone()
        };
        for seed in seeds {
            cfg.seed = seed;
            cfg.validate()?;
            let run_dir = crate::rundir::name_for(&spec.config, &cfg, &sets);
            if !seen.insert(run_dir.clone()) {
                return Err(TrainError::Invalid {
                    key: "--grid",
                    message: format!("two runs would share {}", run_dir.display()),
                });
            }
            let mut args = vec![spec.config.display().to_string()];
            for s in &sets {
                args.push("--set".into());
                args.push(s.clone());
            }
            args.extend([
                "--seed".into(),
                seed.to_string(),
                "--run-dir".into(),
                run_dir.display().to_string(),
                "-q".into(),
            ]);
            if let Some(d) = &spec.demos_dir {
                args.extend(["--demos-dir".into(), d.display().to_string()]);
            }
            out.push(Job { run_dir, args });
        }
    }
    Ok(out)
}

/// Runs `jobs` with `program` (the `trainer` binary), `parallel` at a time; returns each job's
/// exit code in job order (`None`: it could not be started, or was never started because of a
/// stop signal).
pub fn run(program: &Path, jobs: &[Job], parallel: usize) -> Vec<Option<i32>> {
    let queue = Mutex::new((0..jobs.len()).collect::<VecDeque<usize>>());
    let codes = Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|s| {
        for _ in 0..parallel.clamp(1, jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    if crate::signals::pending().is_some() {
                        return;
                    }
                    let Some(i) = queue.lock().ok().and_then(|mut q| q.pop_front()) else {
                        return;
                    };
                    let code = run_one(program, &jobs[i]);
                    if let Ok(mut c) = codes.lock() {
                        c[i] = code;
                    }
                }
            });
        }
    });
    codes.into_inner().unwrap_or_default()
}

fn run_one(program: &Path, job: &Job) -> Option<i32> {
    use std::os::unix::process::CommandExt;
    if let Some(parent) = job.run_dir.parent() {
        std::fs::create_dir_all(parent).ok()?;
    }
    let log = std::fs::File::create(job.log()).ok()?;
    let err = log.try_clone().ok()?;
    let mut child = Command::new(program)
        .args(&job.args)
        .stdout(log)
        .stderr(err)
        // Its own process group: a terminal's Ctrl-C reaches only the sweep, which forwards
        // exactly one SIGINT (a second would make the child skip its final checkpoint).
        .process_group(0)
        .spawn()
        .ok()?;
    let mut forwarded = false;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return status.code(),
            Ok(None) => {}
            Err(_) => return None,
        }
        if !forwarded && crate::signals::pending().is_some() {
            // SAFETY: plain kill(2) on our own child's pid.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
            forwarded = true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_parsing() {
        assert_eq!(
            parse_grid("sampler.t=20, 100").unwrap(),
            (
                "sampler.t".to_string(),
                vec!["20".to_string(), "100".to_string()]
            )
        );
        for bad in ["sampler.t", "=1,2", "sampler.t=1,,2", "sampler.t="] {
            let e = parse_grid(bad).unwrap_err().to_string();
            assert!(e.contains("KEY=V1,V2"), "{bad}: {e}");
        }
    }

    #[test]
    fn jobs_are_the_product_in_order_and_never_share_a_directory() {
        let dir = std::env::temp_dir().join(format!("sd-sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let config = dir.join("base.yaml");
        std::fs::write(&config, "env: Hopper\nalgo: bc\nout_dir: out\n").unwrap();
        let spec = SweepSpec {
            config: config.clone(),
            sets: vec!["max_env_steps=500".into()],
            grid: vec![
                ("sampler".into(), vec!["{kind: periodic, t: 5}".into()]),
                ("learner.hidden".into(), vec!["8".into(), "16".into()]),
            ],
            seeds: vec![0, 1],
            demos_dir: Some("demos".into()),
            out_dir: None,
        };
        let all = jobs(&spec).unwrap();
        let names: Vec<String> = all
            .iter()
            .map(|j| {
                j.run_dir
                    .file_name()
                    .unwrap()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        let tag = |h: u32| {
            format!("max_env_steps=500,sampler={{kind: periodic, t: 5}},learner.hidden={h}")
                .replace(' ', "_")
        };
        assert_eq!(
            names,
            [
                format!("base-{}-s0", tag(8)),
                format!("base-{}-s1", tag(8)),
                format!("base-{}-s0", tag(16)),
                format!("base-{}-s1", tag(16)),
            ]
        );
        assert!(all.iter().all(|j| j.run_dir.starts_with("out")));
        let j = &all[3];
        assert_eq!(j.args[0], config.display().to_string());
        assert!(
            j.args
                .windows(2)
                .any(|w| w == ["--set", "learner.hidden=16"])
        );
        assert!(j.args.windows(2).any(|w| w == ["--seed", "1"]));
        assert!(j.args.windows(2).any(|w| w == ["--demos-dir", "demos"]));
        assert_eq!(
            j.log().file_name().unwrap().to_string_lossy(),
            format!("{}.log", names[3])
        );
        // A config that pins run_dir would put every seed in one directory: refused.
        std::fs::write(&config, "env: Hopper\nalgo: bc\nrun_dir: one\n").unwrap();
        let spec = SweepSpec {
            config: config.clone(),
            seeds: vec![0, 1],
            ..SweepSpec::default()
        };
        let e = jobs(&spec).unwrap_err().to_string();
        assert!(e.contains("two runs would share"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
