//! The run directory: everything one run writes.
//!
//! ```text
//! <run_dir>/config.yaml      resolved config (every key, defaults filled in)
//!           meta.json        versions, git revision, seed, demo file + sha256, dims, sessions
//!           metrics.csv      one row per evaluation (see metrics::COLUMNS)
//!           checkpoint.bin   latest checkpoint (atomic replace)
//!           checkpoints/     checkpoint-<env step, 8 digits>.bin every `checkpoint_keep_interval`
//!           policy.json      exported policy (actor + normalizer + env), latest
//!           policy_best.json policy with the best evaluation return so far
//!           policies/        policy-<env step, 8 digits>.json every `policy_interval` steps
//!           status.json      running | interrupted | diverged | complete, with counters
//! ```

use crate::atomic;
use crate::config::Config;
use crate::error::{Result, TrainError};
use serde::Serialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Keys that may differ when resuming (they do not change what the run computes up to the
/// checkpoint). `max_env_steps` may be raised to train a run longer; `train` refuses a value
/// below the checkpoint's env step.
pub const RESUME_FREE_KEYS: [&str; 8] = [
    "max_env_steps",
    "run_dir",
    "out_dir",
    "demos",
    "demos_dir",
    "checkpoint_interval",
    "checkpoint_keep_interval",
    "policy_interval",
];

pub struct RunDir {
    pub path: PathBuf,
}

impl RunDir {
    pub fn create(path: &Path) -> Result<RunDir> {
        std::fs::create_dir_all(path).map_err(|e| TrainError::io(path, e))?;
        Ok(RunDir::at(path))
    }

    /// An existing (or not yet existing) run directory, for reading.
    pub fn at(path: &Path) -> RunDir {
        RunDir {
            path: path.to_path_buf(),
        }
    }

    /// Remove the temporary files a killed writer left (`.<name>.tmp-<random>`), here and in
    /// `policies/`. Call it only while holding the run's [`crate::lock::RunLock`] (no other
    /// writer can be mid-write).
    pub fn remove_stale_temps(&self) -> Result<()> {
        atomic::remove_stale_temps(&self.path)?;
        atomic::remove_stale_temps(&self.file("policies"))?;
        Ok(())
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Where the checkpoint at `env_step` is kept (`checkpoint_keep_interval`).
    pub fn kept_checkpoint(&self, env_step: u64) -> PathBuf {
        self.path
            .join("checkpoints")
            .join(format!("checkpoint-{env_step:08}.bin"))
    }

    pub fn checkpoint(&self) -> PathBuf {
        self.file("checkpoint.bin")
    }

    pub fn metrics(&self) -> PathBuf {
        self.file("metrics.csv")
    }

    pub fn write_json<T: Serialize>(&self, name: &str, value: &T) -> Result<()> {
        let path = self.file(name);
        let mut text = serde_json::to_string_pretty(value).map_err(|e| TrainError::RunDir {
            path: path.clone(),
            message: e.to_string(),
        })?;
        text.push('\n');
        atomic::write(&path, text.as_bytes())
    }

    pub fn read_json(&self, name: &str) -> Result<Option<Value>> {
        let path = self.file(name);
        match std::fs::read_to_string(&path) {
            Ok(t) => serde_json::from_str(&t)
                .map(Some)
                .map_err(|e| TrainError::RunDir {
                    path,
                    message: format!("{name}: {e}"),
                }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(TrainError::io(path, e)),
        }
    }

    /// `state` is one of running | interrupted | diverged | complete.
    pub fn write_status(
        &self,
        state: &str,
        env_step: u64,
        update: u64,
        extra: Value,
    ) -> Result<()> {
        let mut v = json!({ "state": state, "env_step": env_step, "update": update });
        if let (Some(m), Value::Object(e)) = (v.as_object_mut(), extra) {
            m.extend(e);
        }
        self.write_json("status.json", &v)
    }

    /// The env step at which the run completed, if `status.json` says it did.
    pub fn completed_at(&self) -> Result<Option<u64>> {
        Ok(self
            .read_json("status.json")?
            .filter(|s| s["state"] == "complete")
            .map(|s| s["env_step"].as_u64().unwrap_or(0)))
    }
}

/// The run directory of `trainer CONFIG --set ... --seed S` without `--run-dir`: the config's
/// own `run_dir`/default when there are no overrides, else `<out_dir>/<stem>-<overrides>-s<seed>`
/// so that a sweep's runs do not collide.
pub fn name_for(config: &Path, cfg: &Config, sets: &[String]) -> PathBuf {
    if sets.is_empty() {
        return cfg.run_dir_for(Some(config));
    }
    let stem = config
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tag: String = sets
        .join(",")
        .chars()
        .map(|c| if c == '/' || c == ' ' { '_' } else { c })
        .collect();
    cfg.out_dir.join(format!("{stem}-{tag}-s{}", cfg.seed))
}

/// The first key (dotted path) whose value differs between a run's saved config and the
/// current one, ignoring `RESUME_FREE_KEYS`.
pub fn config_difference(saved_yaml: &str, current: &Config) -> Result<Option<String>> {
    let saved: Config = Config::from_yaml(saved_yaml, "<checkpoint config>")?;
    configs_differ(&saved, current)
}

/// [`config_difference`] of two parsed configs.
pub fn configs_differ(saved: &Config, current: &Config) -> Result<Option<String>> {
    let (a, b) = (config_value(saved)?, config_value(current)?);
    Ok(first_difference(&a, &b, "", &RESUME_FREE_KEYS)
        .map(|(k, va, vb)| format!("`{k}`: run has {va}, config has {vb}")))
}

/// A resolved config as a JSON tree (for [`first_difference`]).
pub fn config_value(c: &Config) -> Result<Value> {
    serde_json::to_value(c).map_err(|e| TrainError::Config {
        path: "<resolved>".into(),
        message: e.to_string(),
    })
}

/// The first key (dotted, in sorted order) at which two JSON values differ, skipping the keys
/// in `free`, with both values (`null` where a side lacks the key).
pub fn first_difference(
    a: &Value,
    b: &Value,
    at: &str,
    free: &[&str],
) -> Option<(String, Value, Value)> {
    let (Value::Object(ma), Value::Object(mb)) = (a, b) else {
        return (a != b).then(|| (at.to_string(), a.clone(), b.clone()));
    };
    let keys: std::collections::BTreeSet<&String> = ma.keys().chain(mb.keys()).collect();
    keys.into_iter().find_map(|k| {
        let path = if at.is_empty() {
            k.clone()
        } else {
            format!("{at}.{k}")
        };
        if free.contains(&path.as_str()) {
            return None;
        }
        let null = Value::Null;
        first_difference(
            ma.get(k).unwrap_or(&null),
            mb.get(k).unwrap_or(&null),
            &path,
            free,
        )
    })
}

/// Git revision of the source tree the binary was built from.
pub const GIT_REVISION: &str = env!("SPARSEDICE_GIT_REVISION");

pub fn unix_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}
