//! The expert policies of `../shared/experts/<Env>/policy.json` (CS285's MLP experts), with the
//! exact float64 forward pass of that folder's README:
//!
//! ```text
//! x  = obs fitted to D (zero-padded or truncated)
//! z  = (x − obs_mean) / (obs_std + 1e-6)
//! h1 = tanh(z @ W0 + b0);  h2 = tanh(h1 @ W1 + b1)
//! m  = h2 @ Wout + bout          (the policy mean, unbounded)
//! a  = clip(m, −1, 1)            (the action sent to the env)
//! ```

use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ExpertError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: invalid policy JSON: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    #[error("{path}: {field} has shape {got:?}, expected {expected:?}")]
    Shape {
        path: String,
        field: &'static str,
        expected: Vec<usize>,
        got: Vec<usize>,
    },
}

#[derive(Deserialize)]
struct Weights {
    obs_mean: Vec<f64>,
    obs_std: Vec<f64>,
    #[serde(rename = "W0")]
    w0: Vec<Vec<f64>>,
    b0: Vec<f64>,
    #[serde(rename = "W1")]
    w1: Vec<Vec<f64>>,
    b1: Vec<f64>,
    #[serde(rename = "Wout")]
    wout: Vec<Vec<f64>>,
    bout: Vec<f64>,
}

#[derive(Deserialize)]
struct PolicyFile {
    obs_dim: usize,
    act_dim: usize,
    #[serde(default = "default_eps")]
    obs_norm_eps: f64,
    weights: Weights,
}

fn default_eps() -> f64 {
    1e-6
}

/// A dense layer `y = x @ W + b`, `W` stored row-major `[inputs, outputs]`.
#[derive(Clone, Debug)]
struct Dense {
    w: Vec<f64>,
    b: Vec<f64>,
}

impl Dense {
    fn new(
        path: &str,
        field: &'static str,
        w: Vec<Vec<f64>>,
        b: Vec<f64>,
        inputs: usize,
    ) -> Result<Dense, ExpertError> {
        let outputs = b.len();
        let shape = vec![w.len(), w.first().map_or(0, Vec::len)];
        if w.len() != inputs || w.iter().any(|r| r.len() != outputs) {
            return Err(ExpertError::Shape {
                path: path.into(),
                field,
                expected: vec![inputs, outputs],
                got: shape,
            });
        }
        Ok(Dense {
            w: w.into_iter().flatten().collect(),
            b,
        })
    }

    fn outputs(&self) -> usize {
        self.b.len()
    }

    /// `out = x @ W + b` (the sum over inputs first, then the bias, as NumPy's `x @ W + b`).
    fn forward(&self, x: &[f64], out: &mut Vec<f64>) {
        let n = self.outputs();
        out.clear();
        out.resize(n, 0.0);
        for (xi, row) in x.iter().zip(self.w.chunks_exact(n)) {
            for (o, w) in out.iter_mut().zip(row) {
                *o += xi * w;
            }
        }
        for (o, b) in out.iter_mut().zip(&self.b) {
            *o += b;
        }
    }
}

/// A deterministic expert policy.
#[derive(Clone, Debug)]
pub struct ExpertPolicy {
    obs_mean: Vec<f64>,
    obs_scale_den: Vec<f64>,
    layers: [Dense; 3],
}

impl ExpertPolicy {
    /// Loads `policy.json`.
    pub fn load(path: &Path) -> Result<ExpertPolicy, ExpertError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ExpertError::Io {
            path: shown.clone(),
            source,
        })?;
        Self::from_json(&text, &shown)
    }

    /// Parses the text of a `policy.json`; `path` is only used in errors.
    pub fn from_json(text: &str, path: &str) -> Result<ExpertPolicy, ExpertError> {
        let f: PolicyFile = serde_json::from_str(text).map_err(|source| ExpertError::Json {
            path: path.into(),
            source,
        })?;
        let w = f.weights;
        let d = f.obs_dim;
        for (field, v) in [("obs_mean", &w.obs_mean), ("obs_std", &w.obs_std)] {
            if v.len() != d {
                return Err(ExpertError::Shape {
                    path: path.into(),
                    field,
                    expected: vec![d],
                    got: vec![v.len()],
                });
            }
        }
        if w.bout.len() != f.act_dim {
            return Err(ExpertError::Shape {
                path: path.into(),
                field: "bout",
                expected: vec![f.act_dim],
                got: vec![w.bout.len()],
            });
        }
        let l0 = Dense::new(path, "W0", w.w0, w.b0, d)?;
        let l1 = Dense::new(path, "W1", w.w1, w.b1, l0.outputs())?;
        let l2 = Dense::new(path, "Wout", w.wout, w.bout, l1.outputs())?;
        let eps = f.obs_norm_eps;
        Ok(ExpertPolicy {
            obs_mean: w.obs_mean,
            obs_scale_den: w.obs_std.iter().map(|s| s + eps).collect(),
            layers: [l0, l1, l2],
        })
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_mean.len()
    }
    pub fn act_dim(&self) -> usize {
        self.layers[2].outputs()
    }

    /// The policy mean `m` (unclipped). `obs` is zero-padded or truncated to `obs_dim`.
    pub fn mean_action(&self, obs: &[f64]) -> Vec<f64> {
        let d = self.obs_dim();
        let z: Vec<f64> = (0..d)
            .map(|i| {
                (obs.get(i).copied().unwrap_or(0.0) - self.obs_mean[i]) / self.obs_scale_den[i]
            })
            .collect();
        let (mut h, mut out) = (Vec::new(), Vec::new());
        self.layers[0].forward(&z, &mut h);
        h.iter_mut().for_each(|v| *v = v.tanh());
        self.layers[1].forward(&h, &mut out);
        out.iter_mut().for_each(|v| *v = v.tanh());
        self.layers[2].forward(&out, &mut h);
        h
    }

    /// The action sent to the env: `clip(mean_action(obs), −1, 1)`.
    pub fn act(&self, obs: &[f64]) -> Vec<f64> {
        let mut a = self.mean_action(obs);
        a.iter_mut().for_each(|v| *v = v.clamp(-1.0, 1.0));
        a
    }
}
