//! One checkpoint = one struct holding every piece of state a run needs to continue as if
//! it had never stopped: learner (parameters, Adam moments, targets, its RNG), replay buffer,
//! loop RNG, counters, normalization, the training env's exact snapshot, the interval
//! accumulators of the next metrics row, and the metrics file length.
//!
//! File layout: magic `SDCKPT10` (the last two digits are the layout version), payload length (u64 LE), sha256 of the payload, bincode
//! payload. Written atomically (temp, fsync, rename, fsync dir).

use crate::atomic;
use crate::error::{Result, TrainError};
use crate::metrics::LOSS_COLUMNS;
use crate::replay::ReplayBuffer;
use demos::Normalizer;
use envs::EnvSnapshot;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sparsedice_core::Learner;
use std::path::Path;

/// The file magic; its last two digits are the layout version.
pub const MAGIC: &[u8; 8] = b"SDCKPT10";

/// Sums over the current metrics interval; closing a row takes them (`mem::take`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Sums and counts of `metrics::LOSS_COLUMNS[2..]` (`nu_loss` and `pi_loss` included).
    pub loss_sums: Vec<f64>,
    pub loss_counts: Vec<u64>,
    pub updates: u64,
    pub train_return_sum: f64,
    pub train_episodes: u64,
    pub env_warnings: u64,
}

impl Default for Interval {
    fn default() -> Self {
        let n = LOSS_COLUMNS.len() - 2;
        Interval {
            loss_sums: vec![0.0; n],
            loss_counts: vec![0; n],
            updates: 0,
            train_return_sum: 0.0,
            train_episodes: 0,
            env_warnings: 0,
        }
    }
}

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
    pub interval: Interval,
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
    /// bincode writes it as its two vectors, as the checkpoints before it had them.
    pub normalizer: Normalizer,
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

/// The same fields as [`Checkpoint`], borrowed: serialized, it is byte for byte the
/// checkpoint's bincode payload, so a checkpoint is written without first copying the learner
/// and the replay buffer.
#[derive(Serialize)]
pub(crate) struct CheckpointRef<'a> {
    pub config_yaml: &'a str,
    pub demos_sha256: &'a str,
    pub normalizer: &'a Normalizer,
    pub learner: &'a Learner,
    pub replay: &'a ReplayBuffer,
    pub rng: &'a Pcg64,
    pub env: Option<EnvSnapshot>,
    pub state: &'a LoopState,
    pub metrics_len: u64,
    pub losses_len: u64,
}

/// What to do about a checkpoint that cannot be used.
const FIX: &str = "restore it from a copy, or delete it (or choose another run_dir) to \
                   restart the run from the beginning";

/// bincode as `bincode::serialize` writes it (fixed-width integers), reading at most `limit`
/// bytes and nothing after the value: a length field that claims more than the payload holds
/// is an error, not an allocation.
fn bincode_options(limit: u64) -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_limit(limit)
        .reject_trailing_bytes()
}

impl CheckpointRef<'_> {
    pub(crate) fn save(&self, path: &Path) -> Result<()> {
        let payload = bincode::serialize(self).map_err(|e| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message: format!("serialize: {e}"),
        })?;
        let mut header = Vec::with_capacity(48);
        header.extend_from_slice(MAGIC);
        header.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        header.extend_from_slice(&Sha256::digest(&payload));
        atomic::write_parts(path, &[&header, &payload])
    }
}

impl Checkpoint {
    fn as_ref(&self) -> CheckpointRef<'_> {
        CheckpointRef {
            config_yaml: &self.config_yaml,
            demos_sha256: &self.demos_sha256,
            normalizer: &self.normalizer,
            learner: &self.learner,
            replay: &self.replay,
            rng: &self.rng,
            env: self.env.clone(),
            state: &self.state,
            metrics_len: self.metrics_len,
            losses_len: self.losses_len,
        }
    }

    /// Write atomically (temporary file, fsync, rename, fsync of the directory).
    pub fn save(&self, path: &Path) -> Result<()> {
        self.as_ref().save(path)
    }

    /// Read and check a checkpoint file (see [`Checkpoint::from_bytes`]).
    pub fn load(path: &Path) -> Result<Checkpoint> {
        let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
        Checkpoint::from_bytes(&bytes, path)
    }

    /// Parse a checkpoint's bytes (`path` only names it in errors): magic and layout version,
    /// payload length, sha256, then the bincode payload (bounded by its own length), then
    /// [`Checkpoint::validate`]. Any failure is a [`TrainError::Checkpoint`] saying what is
    /// wrong and what to do; nothing here panics or allocates more than the file's size.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint> {
        let bad = |message: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        if bytes.len() >= 8 && bytes[..6] == MAGIC[..6] && bytes[..8] != MAGIC[..] {
            return Err(bad(format!(
                "written by another checkpoint layout ({}; this build reads {}): \
                 restart the run in a new directory",
                String::from_utf8_lossy(&bytes[..8]),
                String::from_utf8_lossy(MAGIC)
            )));
        }
        if bytes.len() < 48 || &bytes[..8] != MAGIC {
            return Err(bad(format!(
                "not a sparsedice checkpoint (bad magic or too short: {} bytes); {FIX}",
                bytes.len()
            )));
        }
        let mut len = [0u8; 8];
        len.copy_from_slice(&bytes[8..16]);
        let len = u64::from_le_bytes(len);
        let payload = &bytes[48..];
        if payload.len() as u64 != len {
            return Err(bad(format!(
                "truncated or padded: the payload has {} bytes, the header says {len}; {FIX}",
                payload.len()
            )));
        }
        if Sha256::digest(payload).as_slice() != &bytes[16..48] {
            return Err(bad(format!("checksum mismatch (corrupted file); {FIX}")));
        }
        use bincode::Options;
        let ck: Checkpoint = bincode_options(len)
            .deserialize(payload)
            .map_err(|e| bad(format!("deserialize: {e}; {FIX}")))?;
        ck.validate()
            .map_err(|e| bad(format!("inconsistent contents: {e}; {FIX}")))?;
        Ok(ck)
    }

    /// Internal consistency: the learner's networks and optimizers have the shapes its
    /// config implies, and the replay buffer, the current observation, the loss accumulators
    /// and the normalization agree with its dims.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.learner
            .validate()
            .map_err(|e| format!("learner: {e}"))?;
        let (s, a) = self.learner.dims();
        self.replay
            .check()
            .map_err(|e| format!("replay buffer: {e}"))?;
        if (self.replay.obs_dim(), self.replay.act_dim()) != (s, a) {
            return Err(format!(
                "replay buffer: dims {}/{}, the learner's {s}/{a}",
                self.replay.obs_dim(),
                self.replay.act_dim()
            ));
        }
        if self.state.obs.len() != s {
            return Err(format!(
                "state.obs has {} values, obs_dim is {s}",
                self.state.obs.len()
            ));
        }
        let st = &self.state;
        let counters = [
            ("env_step", st.env_step),
            ("episodes", st.episodes),
            ("episode_step", st.episode_step),
            ("interval.updates", st.interval.updates),
            ("interval.train_episodes", st.interval.train_episodes),
            ("interval.env_warnings", st.interval.env_warnings),
        ];
        for (name, v) in counters.into_iter().chain(
            st.interval
                .loss_counts
                .iter()
                .map(|&c| ("interval.loss_counts", c)),
        ) {
            if v > sparsedice_core::learner::MAX_COUNT {
                return Err(format!("state.{name} is {v}, past any run"));
            }
        }
        if !(st.wall_s.is_finite() && st.wall_s >= 0.0) {
            return Err(format!("state.wall_s is {}", st.wall_s));
        }
        let n = LOSS_COLUMNS.len() - 2;
        let iv = &self.state.interval;
        if iv.loss_sums.len() != n || iv.loss_counts.len() != n {
            return Err(format!(
                "loss accumulators have {}/{} entries, expected {n}",
                iv.loss_sums.len(),
                iv.loss_counts.len()
            ));
        }
        let online = self.learner.algo() != sparsedice_core::Algo::Bc;
        if online != self.env.is_some() {
            return Err(format!(
                "an env snapshot is {} for algo {}",
                if online { "missing" } else { "present" },
                self.learner.algo().name()
            ));
        }
        // Every env step stored a row; updates sample from them (an empty buffer cannot be
        // sampled).
        let cap = self.replay.capacity().map_or(u64::MAX, |c| c as u64);
        if online && (self.replay.len() as u64) < self.state.env_step.min(cap) {
            return Err(format!(
                "replay buffer has {} rows after {} env steps",
                self.replay.len(),
                self.state.env_step
            ));
        }
        let n = &self.normalizer;
        if n.shift.len() + 1 != s || n.scale.len() + 1 != s {
            return Err(format!(
                "normalizer has {}/{} entries, expected {}",
                n.shift.len(),
                n.scale.len(),
                s - 1
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_bytes(name: &str, bytes: &[u8]) -> String {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        match Checkpoint::load(&p) {
            Ok(_) => "loaded".to_string(),
            Err(e) => e.to_string(),
        }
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
