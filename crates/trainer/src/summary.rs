//! One line per run directory from its `metrics.csv` and `status.json`: the numbers a sweep's
//! table needs (final and best evaluation, a steadier "last N" mean, wall time, updates/s).

use crate::error::{Result, TrainError};
use crate::metrics;
use crate::rundir::RunDir;
use serde::Serialize;
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSummary {
    pub run: String,
    /// `status.json`'s state (`running`, `complete`, `interrupted`, `diverged`, …).
    pub state: String,
    pub env_step: u64,
    pub update: u64,
    pub final_return: f64,
    pub final_std: f64,
    /// Mean of the last `last` evaluations (fewer if the run has fewer).
    pub last_mean: f64,
    pub last: usize,
    pub best_return: f64,
    pub best_update: u64,
    pub wall_min: f64,
    /// Mean of the rows' `updates_per_s` where updates ran.
    pub updates_per_s: f64,
}

fn column(header: &[String], name: &str, path: &Path) -> Result<usize> {
    header
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| TrainError::RunDir {
            path: path.to_path_buf(),
            message: format!("metrics.csv has no `{name}` column"),
        })
}

/// Summarizes `run_dir`, averaging the last `last` (≥ 1) evaluations for `last_mean`.
pub fn summarize(run_dir: &Path, last: usize) -> Result<RunSummary> {
    let path = run_dir.join("metrics.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    let status = RunDir::at(run_dir).read_json("status.json")?;
    summarize_text(run_dir, &text, status.as_ref(), last)
}

/// [`summarize`] from the text of `metrics.csv` and the parsed `status.json` (if any);
/// `run_dir` names the run and the files in errors.
pub fn summarize_text(
    run_dir: &Path,
    metrics_csv: &str,
    status: Option<&serde_json::Value>,
    last: usize,
) -> Result<RunSummary> {
    let path = run_dir.join("metrics.csv");
    let (header, rows) = metrics::parse(metrics_csv, &path)?;
    let col = |name| column(&header, name, &path);
    let (step, upd, mean, std) = (
        col("env_step")?,
        col("update")?,
        col("eval_return_mean")?,
        col("eval_return_std")?,
    );
    let (ups, wall) = (col("updates_per_s")?, col("wall_s")?);
    let num = |row: &[String], c: usize, line: usize| -> Result<f64> {
        row.get(c)
            .and_then(|v| v.parse::<f64>().ok())
            .ok_or_else(|| TrainError::RunDir {
                path: path.clone(),
                message: format!(
                    "metrics.csv line {line}: `{}` is not a number",
                    header.get(c).map_or("?", String::as_str)
                ),
            })
    };
    let mut evals = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let line = i + 2;
        evals.push((
            num(row, step, line)? as u64,
            num(row, upd, line)? as u64,
            num(row, mean, line)?,
            num(row, std, line)?,
            num(row, ups, line)?,
            num(row, wall, line)?,
        ));
    }
    let Some(&(env_step, update, final_return, final_std, _, wall_s)) = evals.last() else {
        return Err(TrainError::RunDir {
            path,
            message: "metrics.csv has no evaluation rows yet".into(),
        });
    };
    let last = last.max(1).min(evals.len());
    let tail = &evals[evals.len() - last..];
    let last_mean = tail.iter().map(|e| e.2).sum::<f64>() / last as f64;
    // The first of equal maxima: the earliest time the run got there.
    let best = evals
        .iter()
        .fold(
            None,
            |b: Option<&(u64, u64, f64, f64, f64, f64)>, e| match b {
                Some(b) if b.2 >= e.2 => Some(b),
                _ => Some(e),
            },
        )
        .copied()
        .unwrap_or(evals[0]);
    let speeds: Vec<f64> = evals.iter().map(|e| e.4).filter(|&u| u > 0.0).collect();
    let state = status
        .and_then(|s| s["state"].as_str().map(String::from))
        .unwrap_or_else(|| "unknown".into());
    Ok(RunSummary {
        run: run_dir.file_name().map_or_else(
            || run_dir.display().to_string(),
            |n| n.to_string_lossy().into(),
        ),
        state,
        env_step,
        update,
        final_return,
        final_std,
        last_mean,
        last,
        best_return: best.2,
        best_update: best.1,
        wall_min: wall_s / 60.0,
        updates_per_s: if speeds.is_empty() {
            0.0
        } else {
            speeds.iter().sum::<f64>() / speeds.len() as f64
        },
    })
}

/// A Markdown table of `runs` (header included).
pub fn markdown(runs: &[RunSummary]) -> String {
    let last = runs.first().map_or(4, |r| r.last);
    let mut s = format!(
        "| run | state | env steps | updates | final | last {last} | best (update) | wall min | updates/s |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    );
    for r in runs {
        s += &format!(
            "| {} | {} | {} | {} | {:.0} ± {:.0} | {:.0} | {:.0} ({}) | {:.1} | {:.0} |\n",
            r.run,
            r.state,
            r.env_step,
            r.update,
            r.final_return,
            r.final_std,
            r.last_mean,
            r.best_return,
            r.best_update,
            r.wall_min,
            r.updates_per_s
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_run(dir: &Path, rows: &[&str]) {
        std::fs::create_dir_all(dir).unwrap();
        let mut text = metrics::COLUMNS.join(",") + "\n";
        for r in rows {
            text += r;
            text += "\n";
        }
        std::fs::write(dir.join("metrics.csv"), text).unwrap();
        std::fs::write(dir.join("status.json"), r#"{"state":"complete"}"#).unwrap();
    }

    #[test]
    fn final_best_last_and_speed() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        // env_step,update,episodes,train_return_mean,eval mean,std,min,max,len,nu,pi,warn,ups,wall
        write_run(
            &dir.join("a"),
            &[
                "0,0,0,,10,1,9,11,5,,,0,0,0.5",
                "100,200,3,,50,2,48,52,9,0.1,0.2,0,40,6",
                "200,700,6,,90,3,87,93,12,0.1,0.2,0,60,15",
                "300,1200,9,,90,4,86,94,12,0.1,0.2,0,50,24",
                "400,1700,12,,30,5,25,35,7,0.1,0.2,0,50,30",
            ],
        );
        let r = summarize(&dir.join("a"), 3).unwrap();
        assert_eq!((r.env_step, r.update), (400, 1700));
        assert_eq!((r.final_return, r.final_std), (30.0, 5.0));
        assert_eq!(r.last, 3);
        assert!((r.last_mean - 70.0).abs() < 1e-12);
        // Ties go to the earlier row.
        assert_eq!((r.best_return, r.best_update), (90.0, 700));
        assert!((r.wall_min - 0.5).abs() < 1e-12);
        // Rows without updates (the first) are left out of the mean speed.
        assert!((r.updates_per_s - 50.0).abs() < 1e-12);
        assert_eq!(r.state, "complete");
        // Asking for more rows than there are uses them all.
        assert_eq!(summarize(&dir.join("a"), 50).unwrap().last, 5);
        let table = markdown(&[r]);
        assert!(
            table.contains("| a | complete | 400 | 1700 | 30 ± 5 | 70 | 90 (700) | 0.5 | 50 |")
        );

        // A corrupt cell names the file, line and column; an empty file is an error too.
        write_run(&dir.join("b"), &["0,0,0,,ten,1,9,11,5,,,0,0,0.5"]);
        let e = summarize(&dir.join("b"), 4).unwrap_err().to_string();
        assert!(
            e.contains("line 2") && e.contains("eval_return_mean"),
            "{e}"
        );
        write_run(&dir.join("c"), &[]);
        let e = summarize(&dir.join("c"), 4).unwrap_err().to_string();
        assert!(e.contains("no evaluation rows"), "{e}");
        assert!(summarize(&dir.join("missing"), 4).is_err());
    }
}
