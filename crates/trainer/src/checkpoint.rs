//! One checkpoint = one struct holding every piece of state a run needs to continue as if
//! it had never stopped: learner (parameters, Adam moments, targets, its RNG), replay buffer,
//! loop RNG, counters, normalization, the training env's exact snapshot, the interval
//! accumulators of the next metrics row, and the metrics file length.
//!
//! File layout: magic `SDCKPT05` (the last two digits are the layout version), payload length (u64 LE), sha256 of the payload, bincode
//! payload. Written atomically (temp, fsync, rename, fsync dir).

use crate::atomic;
use crate::error::{Result, TrainError};
use crate::replay::ReplayBuffer;
use envs::EnvSnapshot;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sparsedice_core::Learner;
use std::path::Path;

const MAGIC: &[u8; 8] = b"SDCKPT05";

/// Counters and accumulators of the training loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    /// Env steps taken (for `bc`: loop iterations).
    pub env_step: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Steps and true return of the episode in progress.
    pub episode_step: u64,
    pub episode_return: f64,
    /// The current (normalized, with indicator) observation.
    pub obs: Vec<f32>,
    /// Accumulators of the next metrics row.
    pub nu_loss_sum: f64,
    pub pi_loss_sum: f64,
    /// Sums and counts of `metrics::LOSS_COLUMNS[2..]` over the interval.
    pub loss_sums: Vec<f64>,
    pub loss_counts: Vec<u64>,
    pub interval_updates: u64,
    pub train_return_sum: f64,
    pub train_episodes_in_interval: u64,
    pub env_warnings: u64,
    /// Wall time (s) of all previous sessions of this run, and at the interval's start.
    pub wall_s: f64,
    pub interval_start_wall_s: f64,
    pub best_eval_return: Option<f64>,
}

#[derive(Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The resolved config YAML that produced this run.
    pub config_yaml: String,
    pub demos_sha256: String,
    pub normalizer_shift: Vec<f32>,
    pub normalizer_scale: Vec<f32>,
    pub learner: Learner,
    pub replay: ReplayBuffer,
    pub rng: Pcg64,
    /// Training env (None for `bc`, which never steps it).
    pub env: Option<EnvSnapshot>,
    pub state: LoopState,
    /// Bytes of metrics.csv that belong to this checkpoint (the rest is cut on resume).
    pub metrics_len: u64,
    /// Bytes of losses.csv that belong to this checkpoint.
    pub losses_len: u64,
}

impl Checkpoint {
    pub fn save(&self, path: &Path) -> Result<()> {
        let payload = bincode::serialize(self).map_err(|e| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message: format!("serialize: {e}"),
        })?;
        let mut bytes = Vec::with_capacity(payload.len() + 48);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&Sha256::digest(&payload));
        bytes.extend_from_slice(&payload);
        atomic::write(path, &bytes)
    }

    pub fn load(path: &Path) -> Result<Checkpoint> {
        let bad = |message: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
        if bytes.len() >= 8 && bytes[..6] == MAGIC[..6] && bytes[..8] != MAGIC[..] {
            return Err(bad(format!(
                "written by another checkpoint layout ({}; this build reads {}): \
                 restart the run in a new directory",
                String::from_utf8_lossy(&bytes[..8]),
                String::from_utf8_lossy(MAGIC)
            )));
        }
        if bytes.len() < 48 || &bytes[..8] != MAGIC {
            return Err(bad(
                "not a sparsedice checkpoint (bad magic or too short)".into()
            ));
        }
        let mut len = [0u8; 8];
        len.copy_from_slice(&bytes[8..16]);
        let len = u64::from_le_bytes(len);
        let payload = &bytes[48..];
        if payload.len() as u64 != len {
            return Err(bad(format!(
                "truncated: payload has {} of {len} bytes",
                payload.len()
            )));
        }
        if Sha256::digest(payload).as_slice() != &bytes[16..48] {
            return Err(bad("checksum mismatch (corrupted file)".into()));
        }
        bincode::deserialize(payload).map_err(|e| bad(format!("deserialize: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_bytes(name: &str, bytes: &[u8]) -> String {
        let p = std::env::temp_dir().join(format!("ckpt-{}-{name}", std::process::id()));
        std::fs::write(&p, bytes).unwrap();
        let msg = match Checkpoint::load(&p) {
            Ok(_) => "loaded".to_string(),
            Err(e) => e.to_string(),
        };
        std::fs::remove_file(&p).unwrap();
        msg
    }

    #[test]
    fn refuses_foreign_old_and_corrupt_files() {
        let mut old = b"SDCKPT01".to_vec();
        old.extend([0u8; 60]);
        let m = load_bytes("old", &old);
        assert!(m.contains("another checkpoint layout (SDCKPT01"), "{m}");
        let m = load_bytes(
            "foreign",
            b"PK\x03\x04 not a checkpoint at all, just bytes.............",
        );
        assert!(m.contains("not a sparsedice checkpoint"), "{m}");
        let mut bad = MAGIC.to_vec();
        bad.extend(4u64.to_le_bytes());
        bad.extend([0u8; 32]);
        bad.extend([1, 2, 3, 4]);
        let m = load_bytes("sum", &bad);
        assert!(m.contains("checksum mismatch"), "{m}");
    }
}
