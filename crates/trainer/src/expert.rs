//! The expert side of a run: read the demonstration file, keep `num_trajectories` of them,
//! thin them with the configured sampler, normalize with the expert statistics and add the
//! absorbing indicator (spec: valuedice.md "Training loop", sparsedice.md §3.1).

use crate::config::{Config, OffsetConfig, SamplerConfig};
use crate::error::{Result, TrainError};
use demos::{Normalizer, Offset, Sampler};
use rand::{Rng, RngExt};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Expert transitions ready for the learner: normalized, `obs_dim` = env obs dim + 1.
#[derive(Clone, Debug)]
pub struct ExpertData {
    pub path: PathBuf,
    pub sha256: String,
    pub trajectories_in_file: usize,
    /// Examples the sampler kept (before absorbing transitions were added).
    pub examples: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub s: Vec<f32>,
    pub a: Vec<f32>,
    pub s2: Vec<f32>,
    pub normalizer: Normalizer,
}

impl ExpertData {
    /// Rows (absorbing transitions included).
    pub fn len(&self) -> usize {
        self.a.len() / self.act_dim
    }

    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }

    /// Fill an expert batch (rows uniformly with replacement) and the contrast actions ã
    /// (expert actions drawn independently at random from the same data).
    pub fn sample<R: Rng>(&self, rng: &mut R, b: &mut BatchBuffers) {
        let (od, ad, n) = (self.obs_dim, self.act_dim, self.len());
        for r in 0..b.rows {
            let i = rng.random_range(0..n);
            b.expert_s[r * od..(r + 1) * od].copy_from_slice(&self.s[i * od..(i + 1) * od]);
            b.expert_a[r * ad..(r + 1) * ad].copy_from_slice(&self.a[i * ad..(i + 1) * ad]);
            b.expert_s2[r * od..(r + 1) * od].copy_from_slice(&self.s2[i * od..(i + 1) * od]);
            let j = rng.random_range(0..n);
            b.expert_contrast_a[r * ad..(r + 1) * ad].copy_from_slice(&self.a[j * ad..(j + 1) * ad]);
        }
    }
}

/// Pre-allocated batch storage, reused by every update.
#[derive(Clone, Debug)]
pub struct BatchBuffers {
    pub rows: usize,
    pub expert_s: Vec<f32>,
    pub expert_a: Vec<f32>,
    pub expert_s2: Vec<f32>,
    pub expert_contrast_a: Vec<f32>,
    pub rb_s: Vec<f32>,
    pub rb_a: Vec<f32>,
    pub rb_s2: Vec<f32>,
}

impl BatchBuffers {
    pub fn new(rows: usize, obs_dim: usize, act_dim: usize) -> Self {
        BatchBuffers {
            rows,
            expert_s: vec![0.0; rows * obs_dim],
            expert_a: vec![0.0; rows * act_dim],
            expert_s2: vec![0.0; rows * obs_dim],
            expert_contrast_a: vec![0.0; rows * act_dim],
            rb_s: vec![0.0; rows * obs_dim],
            rb_a: vec![0.0; rows * act_dim],
            rb_s2: vec![0.0; rows * obs_dim],
        }
    }

    /// BC has no replay data: the replay half mirrors the expert half (unused by its loss).
    pub fn mirror_expert_into_replay(&mut self) {
        self.rb_s.copy_from_slice(&self.expert_s);
        self.rb_a.copy_from_slice(&self.expert_a);
        self.rb_s2.copy_from_slice(&self.expert_s2);
    }

    pub fn batch(&self) -> sparsedice_core::Batch<'_> {
        sparsedice_core::Batch {
            expert_s: &self.expert_s,
            expert_a: &self.expert_a,
            expert_s2: &self.expert_s2,
            expert_contrast_a: &self.expert_contrast_a,
            rb_s: &self.rb_s,
            rb_a: &self.rb_a,
            rb_s2: &self.rb_s2,
        }
    }
}

/// Normalize one raw observation and append the absorbing indicator (0):
/// x' = (x + shift) · scale, computed in f64 and rounded once to f32.
pub fn encode_obs(raw: &[f64], norm: &Normalizer, out: &mut [f32]) {
    let n = raw.len();
    for i in 0..n {
        out[i] = ((raw[i] + norm.shift[i] as f64) * norm.scale[i] as f64) as f32;
    }
    out[n] = 0.0;
}

/// Hex sha256 of a file.
pub fn sha256_file(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    let digest = Sha256::digest(&bytes);
    Ok(digest.iter().map(|b| format!("{b:02x}")).collect())
}

/// What to do with the trajectories: thin the chosen ones, or run the diversity protocol.
enum Plan {
    Subsample(Sampler),
    Diversity(f64),
}

fn plan(cfg: &SamplerConfig) -> Plan {
    Plan::Subsample(match *cfg {
        SamplerConfig::Dense => Sampler::Dense,
        SamplerConfig::Uniform { p } => Sampler::Uniform { p },
        SamplerConfig::Periodic { t, offset } => Sampler::Periodic {
            t: t as usize,
            offset: match offset {
                OffsetConfig::Fixed(o) => Offset::Fixed(o as usize),
                OffsetConfig::Random => Offset::Random,
            },
        },
        SamplerConfig::Snippets { len, p } => Sampler::Snippets { len: len as usize, p },
        SamplerConfig::Diversity { budget } => return Plan::Diversity(budget),
    })
}

/// Load, choose, thin and normalize the demonstrations for an env with the given dims.
pub fn load(cfg: &Config, obs_dim: usize, act_dim: usize) -> Result<ExpertData> {
    let path = cfg.demos_path();
    if !path.is_file() {
        return Err(TrainError::DemoFile {
            path: path.clone(),
            message: "not found; run `cargo xtask fetch-demos` (or `--mirror DIR`), or set \
                      `demos:`/`demos_dir:` in the config (or `--demos PATH`)"
                .into(),
        });
    }
    let sha256 = sha256_file(&path)?;
    let trajs = demos::read_npz(&path, Some(obs_dim), Some(act_dim))?;
    if cfg.num_trajectories > trajs.len() {
        return Err(TrainError::Invalid {
            key: "num_trajectories",
            message: format!("{} requested but {} holds only {}", cfg.num_trajectories, path.display(), trajs.len()),
        });
    }
    let set = match plan(&cfg.sampler) {
        Plan::Diversity(budget) => demos::diversity(&trajs, cfg.num_trajectories, budget, cfg.seed)?,
        Plan::Subsample(sampler) => {
            let chosen = demos::choose_trajectories(&trajs, cfg.num_trajectories, cfg.seed);
            demos::subsample(&chosen, &sampler, cfg.seed)?
        }
    };
    let normalizer = set.normalizer();
    let arrays = set.to_training(&normalizer);
    Ok(ExpertData {
        path,
        sha256,
        trajectories_in_file: trajs.len(),
        examples: set.len(),
        obs_dim: obs_dim + 1,
        act_dim,
        s: arrays.states,
        a: arrays.actions,
        s2: arrays.next_states,
        normalizer,
    })
}
