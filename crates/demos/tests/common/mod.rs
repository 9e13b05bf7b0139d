//! Shared test helpers: locating the read-only expert datasets and building small trajectories.
#![allow(dead_code)]

use std::path::PathBuf;

use demos::{End, EnvSpec, Trajectory};

/// `/work/shared/experts/datasets`, found relative to the repository root.
pub fn datasets_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/experts/datasets");
    assert!(
        dir.is_dir(),
        "expert datasets not found at {} (the read-only ../shared mirror next to the repository)",
        dir.display()
    );
    dir
}

pub fn dataset(env: &str) -> PathBuf {
    let p = datasets_dir().join(format!("{env}-v2.npz"));
    assert!(p.is_file(), "missing dataset {}", p.display());
    p
}

pub fn spec(env: &str) -> EnvSpec {
    EnvSpec::known(env).unwrap()
}

/// A synthetic trajectory whose values encode (trajectory, step, column) so a test can tell
/// exactly which step a row came from: state = k·1000 + t + c/100.
pub fn synthetic(k: usize, len: usize, obs: usize, act: usize, end: End) -> Trajectory {
    let s = |t: usize| -> Vec<f32> {
        (0..obs)
            .map(|c| (k * 1000 + t) as f32 + c as f32 / 100.0)
            .collect()
    };
    let states: Vec<f32> = (0..len).flat_map(s).collect();
    let next: Vec<f32> = (1..=len).flat_map(s).collect();
    let actions: Vec<f32> = (0..len * act)
        .map(|i| ((i * 7 + k) % 19) as f32 / 10.0 - 0.9)
        .collect();
    Trajectory::new(obs, act, states, actions, next, end).unwrap()
}

/// A unique scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
