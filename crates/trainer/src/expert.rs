//! The expert side of a run: read the demonstration file, keep `num_trajectories` of them,
//! thin them with the configured sampler, normalize with the expert statistics and add the
//! absorbing indicator (spec: valuedice.md "Training loop", sparsedice.md §3.1).

use crate::config::{Config, NormStats};
use crate::error::{Result, TrainError};
use demos::{EnvSpec, Normalizer};
use rand::{Rng, RngExt};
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
    /// The kept expert actions, from which the contrast actions ã are drawn.
    pub action_pool: Vec<f32>,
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

    /// Row `i` as (s, a, s′).
    pub fn row(&self, i: usize) -> (&[f32], &[f32], &[f32]) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        (
            &self.s[i * od..(i + 1) * od],
            &self.a[i * ad..(i + 1) * ad],
            &self.s2[i * od..(i + 1) * od],
        )
    }

    /// Fill an expert batch (rows uniformly with replacement) and the contrast actions ã
    /// (drawn independently from the kept expert actions).
    pub fn sample<R: Rng>(&self, rng: &mut R, b: &mut BatchBuffers) {
        let (od, ad, n) = (self.obs_dim, self.act_dim, self.len());
        for r in 0..b.rows {
            let i = rng.random_range(0..n);
            b.expert_s[r * od..(r + 1) * od].copy_from_slice(&self.s[i * od..(i + 1) * od]);
            b.expert_a[r * ad..(r + 1) * ad].copy_from_slice(&self.a[i * ad..(i + 1) * ad]);
            b.expert_s2[r * od..(r + 1) * od].copy_from_slice(&self.s2[i * od..(i + 1) * od]);
            let j = rng.random_range(0..self.action_pool.len() / ad);
            b.expert_contrast_a[r * ad..(r + 1) * ad]
                .copy_from_slice(&self.action_pool[j * ad..(j + 1) * ad]);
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
    /// DAC's SAC batch (expert examples and policy transitions together); empty otherwise.
    pub sac_s: Vec<f32>,
    pub sac_a: Vec<f32>,
    pub sac_s2: Vec<f32>,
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
            sac_s: Vec::new(),
            sac_a: Vec::new(),
            sac_s2: Vec::new(),
        }
    }

    /// Also hold DAC's SAC batch.
    pub fn with_sac(mut self, obs_dim: usize, act_dim: usize) -> Self {
        self.sac_s = vec![0.0; self.rows * obs_dim];
        self.sac_a = vec![0.0; self.rows * act_dim];
        self.sac_s2 = vec![0.0; self.rows * obs_dim];
        self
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
            sac_s: &self.sac_s,
            sac_a: &self.sac_a,
            sac_s2: &self.sac_s2,
        }
    }
}

/// Normalize one raw observation and append the absorbing indicator (0):
/// x' = (x + shift) · scale, computed in f64 and rounded once to f32 — exactly as the expert
/// states were (demos::Normalizer::observe).
pub fn encode_obs(raw: &[f64], norm: &Normalizer, out: &mut [f32]) -> Result<()> {
    norm.observe(raw, out).map_err(TrainError::from)
}

/// The demonstration file, the trajectories a run uses and the examples it keeps.
pub struct Selected {
    pub path: PathBuf,
    pub sha256: String,
    /// Every trajectory in the file, in file order.
    pub all: Vec<demos::Trajectory>,
    /// Indices into `all` of the chosen trajectories (ascending).
    pub chosen_idx: Vec<usize>,
    /// The chosen trajectories (`all[chosen_idx[i]]`).
    pub chosen: Vec<demos::Trajectory>,
    /// The kept examples; their `origin` indexes `chosen`.
    pub set: demos::ExpertSet,
}

/// Read the demonstration file (verified against its sha256 manifest when the directory has
/// one), choose `num_trajectories` of them and thin them with the configured sampler: exactly
/// the examples a run with `cfg` trains on.
pub fn select(cfg: &Config, env: &dyn envs::Env) -> Result<Selected> {
    let path = cfg.demos_path();
    if !path.is_file() {
        return Err(TrainError::DemoFile {
            path: path.clone(),
            message: "not found; run `cargo xtask fetch-demos` (or `--mirror DIR`), or set \
                      `demos:`/`demos_dir:` in the config (or `--demos PATH`)"
                .into(),
        });
    }
    let name = demos::base_name(&cfg.env);
    let spec = EnvSpec::new(name, env.obs_dim(), env.act_dim(), env.max_episode_steps());
    let dir = path.parent().unwrap_or(Path::new("."));
    let (all, sha256) = if dir.join(demos::manifest::FILE_NAME).is_file() {
        demos::manifest::load_verified(&path, &spec)?
    } else {
        (
            demos::read_npz(&path, &spec)?,
            demos::manifest::sha256_file(&path)?,
        )
    };
    if cfg.num_trajectories > all.len() {
        return Err(TrainError::Invalid {
            key: "num_trajectories",
            message: format!(
                "{} requested but {} holds only {}",
                cfg.num_trajectories,
                path.display(),
                all.len()
            ),
        });
    }
    let (chosen_idx, set) =
        demos::choose_and_subsample(&all, cfg.num_trajectories, &cfg.sampler, cfg.seed)?;
    let chosen = chosen_idx.iter().map(|&i| all[i].clone()).collect();
    Ok(Selected {
        path,
        sha256,
        all,
        chosen_idx,
        chosen,
        set,
    })
}

/// Load, choose, thin and normalize the demonstrations for `env`'s dimensions. When the
/// file's directory has a sha256 manifest (written by `cargo xtask fetch-demos`), the file is
/// verified against it first.
pub fn load(cfg: &Config, env: &dyn envs::Env) -> Result<ExpertData> {
    let Selected {
        path,
        sha256,
        all,
        chosen,
        set,
        ..
    } = select(cfg, env)?;
    let mut normalizer = match cfg.normalize_with {
        NormStats::Kept => set.normalizer()?,
        NormStats::Dense => Normalizer::from_trajectories(&chosen)?,
    };
    normalizer.floor_std(cfg.normalize_std_floor);
    let arrays = set.to_training(&normalizer)?;
    Ok(ExpertData {
        path,
        sha256,
        trajectories_in_file: all.len(),
        examples: set.len(),
        obs_dim: arrays.obs_dim,
        act_dim: arrays.act_dim,
        s: arrays.states,
        a: arrays.actions,
        s2: arrays.next_states,
        action_pool: arrays.action_pool,
        normalizer,
    })
}
