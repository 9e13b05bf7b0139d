//! `metrics.csv`: one row per evaluation. Columns are documented in docs/trainer.md and
//! stable (scripts plot them). Every column except `updates_per_s` and `wall_s` is
//! deterministic given the config: a resumed run writes the same bytes.

use crate::error::{Result, TrainError};
use crate::failpoint;
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub const COLUMNS: [&str; 14] = [
    "env_step",
    "update",
    "episodes",
    "train_return_mean",
    "eval_return_mean",
    "eval_return_std",
    "eval_return_min",
    "eval_return_max",
    "eval_length_mean",
    "nu_loss",
    "pi_loss",
    "env_warnings",
    "updates_per_s",
    "wall_s",
];

/// `losses.csv`: the mean of every loss term over the updates since the previous row
/// (one row per evaluation, like metrics.csv); a term the algorithm does not compute is empty.
/// Spelled out (a stable file format) rather than built from `UpdateStats::named()` and
/// `SD_TERM_NAMES`; a unit test pins the two lists to each other.
pub const LOSS_COLUMNS: [&str; 29] = [
    "env_step",
    "update",
    "nu_loss",
    "pi_loss",
    "dice_nonlinear",
    "dice_linear",
    "dice_loss",
    "grad_penalty",
    "orth_reg",
    "bc_loss",
    "expert_contrastive",
    "rb_contrastive",
    "rb_expert",
    "expert_mean",
    "bellman",
    "bc",
    "self_imitation",
    "state_slope",
    "disc_loss",
    "disc_gp",
    "disc_expert_logit",
    "disc_policy_logit",
    "critic_loss",
    "q_mean",
    "reward_mean",
    "alpha",
    "alpha_loss",
    "entropy",
    "ratio_ess",
];

/// Columns that depend on the machine's speed, not on the run.
pub const TIMING_COLUMNS: [&str; 2] = ["updates_per_s", "wall_s"];

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    pub env_step: u64,
    pub update: u64,
    /// Training episodes finished so far.
    pub episodes: u64,
    /// Mean true return of the training episodes finished since the previous row.
    pub train_return_mean: Option<f64>,
    pub eval: EvalSummary,
    /// Mean losses over the updates since the previous row.
    pub nu_loss: Option<f64>,
    pub pi_loss: Option<f64>,
    /// MuJoCo warnings raised by training and evaluation env steps since the previous row.
    pub env_warnings: u64,
    pub updates_per_s: f64,
    pub wall_s: f64,
    /// Means of `LOSS_COLUMNS[2..]` (None: not computed by this algorithm, or no updates).
    pub losses: Vec<Option<f64>>,
}

/// Statistics of one evaluation (population std, as numpy's default).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EvalSummary {
    pub return_mean: f64,
    pub return_std: f64,
    pub return_min: f64,
    pub return_max: f64,
    pub length_mean: f64,
}

impl EvalSummary {
    pub fn from_episodes(returns: &[f64], lengths: &[usize]) -> EvalSummary {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
        EvalSummary {
            return_mean: mean,
            return_std: var.sqrt(),
            return_min: returns.iter().copied().fold(f64::INFINITY, f64::min),
            return_max: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            length_mean: lengths.iter().sum::<usize>() as f64 / n,
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

impl Row {
    pub fn to_csv(&self) -> String {
        let e = &self.eval;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{:.1},{:.3}\n",
            self.env_step,
            self.update,
            self.episodes,
            opt(self.train_return_mean),
            e.return_mean,
            e.return_std,
            e.return_min,
            e.return_max,
            e.length_mean,
            opt(self.nu_loss),
            opt(self.pi_loss),
            self.env_warnings,
            self.updates_per_s,
            self.wall_s
        )
    }

    /// This row's line of `losses.csv`.
    pub fn losses_csv(&self) -> String {
        let mut line = format!("{},{}", self.env_step, self.update);
        for k in 0..LOSS_COLUMNS.len() - 2 {
            line.push(',');
            line.push_str(&opt(self.losses.get(k).copied().flatten()));
        }
        line.push('\n');
        line
    }
}

/// Appends lines under a fixed header; knows its byte length so a checkpoint can record it and a resume can cut
/// the file back to it.
pub struct MetricsWriter {
    path: PathBuf,
    file: File,
    len: u64,
}

impl MetricsWriter {
    /// Open `path`: fresh (header only) when `keep` is None, else cut back to `keep` bytes.
    pub fn open(path: &Path, keep: Option<u64>) -> Result<MetricsWriter> {
        Self::open_with(path, &COLUMNS, keep)
    }

    /// [`MetricsWriter::open`] for a file with these `columns`.
    pub fn open_with(path: &Path, columns: &[&str], keep: Option<u64>) -> Result<MetricsWriter> {
        let io = |e| TrainError::io(path, e);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let len = match keep {
            Some(n) => {
                let have = file.metadata().map_err(io)?.len();
                if have < n {
                    return Err(TrainError::RunDir {
                        path: path.to_path_buf(),
                        message: format!(
                            "the file has {have} bytes but the checkpoint recorded {n}; \
                             it was truncated or replaced"
                        ),
                    });
                }
                file.set_len(n).map_err(io)?;
                n
            }
            None => {
                file.set_len(0).map_err(io)?;
                let header = format!("{}\n", columns.join(","));
                file.write_all(header.as_bytes()).map_err(io)?;
                header.len() as u64
            }
        };
        file.seek(SeekFrom::Start(len)).map_err(io)?;
        Ok(MetricsWriter {
            path: path.to_path_buf(),
            file,
            len,
        })
    }

    pub fn write(&mut self, row: &Row) -> Result<()> {
        self.write_line(&row.to_csv())
    }

    /// Append one line. A failed or torn append (a crash, a full disk) leaves bytes past the
    /// last checkpoint's recorded length, which a resume cuts off.
    pub fn write_line(&mut self, line: &str) -> Result<()> {
        let io = |e| TrainError::io(&self.path, e);
        let (a, b) = line.as_bytes().split_at(line.len() / 2);
        self.file.write_all(a).map_err(io)?;
        failpoint::hit("append.partial", &self.path).map_err(io)?;
        self.file.write_all(b).map_err(io)?;
        failpoint::hit("append.done", &self.path).map_err(io)?;
        self.len += line.len() as u64;
        Ok(())
    }

    /// Make the rows durable; returns the length a checkpoint should record.
    pub fn sync(&mut self) -> Result<u64> {
        let io = |e| TrainError::io(&self.path, e);
        failpoint::hit("append.sync", &self.path).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        Ok(self.len)
    }
}

/// Parse a metrics file into (header, rows of fields); for tests and tools.
pub fn read(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    Ok(parse(&text))
}

/// [`read`] of a metrics file's text.
pub fn parse(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_matches_numpy() {
        let s = EvalSummary::from_episodes(&[1.0, 2.0, 4.0], &[10, 20, 30]);
        assert_eq!(s.return_mean, 7.0 / 3.0);
        assert!((s.return_std - 1.247219128924647).abs() < 1e-12);
        assert_eq!(
            (s.return_min, s.return_max, s.length_mean),
            (1.0, 4.0, 20.0)
        );
    }

    #[test]
    fn loss_columns_are_the_learners_names() {
        // Every name the learner reports has a column, and no column is unknown to it.
        let stats = sparsedice_core::UpdateStats {
            sd: [Some(0.0); 7],
            dac: Some(Default::default()),
            state_slope: Some(0.0),
            ratio: Some(Default::default()),
            ..Default::default()
        };
        let mut names: Vec<&str> = stats.named().iter().map(|(n, _)| *n).collect();
        let mut cols = LOSS_COLUMNS[2..].to_vec();
        names.sort_unstable();
        // disc_ratio's discriminator reports under DAC's column names.
        names.dedup();
        cols.sort_unstable();
        assert_eq!(names, cols);
    }

    #[test]
    fn cut_back_on_resume() {
        let dir = std::env::temp_dir().join(format!("metrics-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("metrics.csv");
        let mut w = MetricsWriter::open(&p, None).unwrap();
        w.write(&Row {
            env_step: 1,
            ..Row::default()
        })
        .unwrap();
        let keep = w.sync().unwrap();
        w.write(&Row {
            env_step: 2,
            ..Row::default()
        })
        .unwrap();
        drop(w);
        let mut w = MetricsWriter::open(&p, Some(keep)).unwrap();
        w.write(&Row {
            env_step: 3,
            ..Row::default()
        })
        .unwrap();
        drop(w);
        let (h, rows) = read(&p).unwrap();
        assert_eq!(h, COLUMNS);
        let steps: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
        assert_eq!(steps, ["1", "3"]);
        assert!(rows.iter().all(|r| r.len() == COLUMNS.len()));
        assert!(MetricsWriter::open(&p, Some(1 << 20)).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
