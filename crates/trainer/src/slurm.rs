//! `trainer sweep ... --slurm`: the sweep's unfinished runs as one Slurm job array.
//!
//! The array index of a task is the run's sweep index, and the task is
//! `exec trainer sweep <the same sweep, absolute paths> --index $SLURM_ARRAY_TASK_ID`: the
//! trainer itself replaces the batch shell, so Slurm's warning signal (`--signal=B:TERM@secs`,
//! sent to the batch shell only) reaches it; it checkpoints, exits with code 130, and a
//! requeued (`--requeue`) or resubmitted task resumes the run exactly. Nothing else is
//! generated: the script is the whole interface, written to `<sweep dir>/sweep.sbatch` and
//! submitted with `sbatch --parsable`.

use crate::error::{Result, TrainError};
use crate::sweep::shell_quote;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What the user chose for the array (everything optional but the warning time).
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// `--time`, any Slurm time format (`30`, `2:00:00`, `1-12:00:00`).
    pub time: Option<String>,
    pub mem: Option<String>,
    pub account: Option<String>,
    pub qos: Option<String>,
    /// Further `#SBATCH` options, verbatim (`--constraint=avx2`, `--gres=...`).
    pub sbatch_args: Vec<String>,
    /// Tasks running at once (`%K`); `None`: as many as Slurm allows.
    pub throttle: Option<usize>,
    /// Seconds before the time limit at which Slurm sends SIGTERM (`--signal=B:TERM@secs`).
    pub signal_secs: u64,
}

/// Everything the script is made of.
#[derive(Clone, Debug)]
pub struct ScriptSpec {
    /// The trainer binary (absolute).
    pub program: PathBuf,
    /// `sweep CONFIG --grid ...` with absolute paths (see [`crate::sweep::spec_args`]).
    pub sweep_args: Vec<String>,
    /// The working directory of every task (relative paths in the config resolve against it).
    pub workdir: PathBuf,
    /// Where the per-task stdout/stderr files go (absolute).
    pub log_dir: PathBuf,
    pub job_name: String,
    /// Sweep indices of the runs to submit, ascending.
    pub indices: Vec<usize>,
    pub cpus_per_task: usize,
    pub options: SlurmOptions,
}

/// `0-3,5,7-8` (+ `%K`): the indices as Slurm's `--array` ranges.
pub fn array_spec(indices: &[usize], throttle: Option<usize>) -> String {
    let mut out = String::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        if !out.is_empty() {
            out.push(',');
        }
        if end > start {
            let _ = write!(out, "{start}-{end}");
        } else {
            let _ = write!(out, "{start}");
        }
        i += 1;
    }
    if let Some(k) = throttle {
        let _ = write!(out, "%{k}");
    }
    out
}

fn invalid(key: &'static str, message: String) -> TrainError {
    TrainError::Invalid { key, message }
}

/// A value that goes on an `#SBATCH` line: one line, no `#SBATCH`-breaking characters.
fn directive_value(key: &'static str, value: &str) -> Result<()> {
    if value.is_empty() || value.chars().any(|c| c.is_control()) {
        return Err(invalid(
            key,
            format!("{value:?}: must be one non-empty line"),
        ));
    }
    Ok(())
}

/// A path that goes on an `#SBATCH` line: sbatch splits directives at white space and reads
/// `%` as a pattern, so such paths cannot be written there.
fn directive_path(key: &'static str, path: &Path) -> Result<String> {
    let text = path.display().to_string();
    if !path.is_absolute()
        || text
            .chars()
            .any(|c| c.is_whitespace() || c == '%' || c == '"')
    {
        return Err(invalid(
            key,
            format!(
                "{text}: an #SBATCH path must be absolute, without spaces, `%` or quotes; \
                 choose another --out-dir or working directory"
            ),
        ));
    }
    Ok(text)
}

/// The sbatch script. Validates every value first (an error here means nothing is written or
/// submitted).
pub fn script(spec: &ScriptSpec) -> Result<String> {
    if spec.indices.is_empty() {
        return Err(invalid("--slurm", "no runs to submit".into()));
    }
    if spec.options.throttle == Some(0) {
        return Err(invalid(
            "--jobs",
            "the array throttle must be at least 1".into(),
        ));
    }
    if !spec.program.is_absolute() {
        return Err(invalid(
            "--slurm",
            format!(
                "the trainer binary {} is not an absolute path",
                spec.program.display()
            ),
        ));
    }
    let workdir = directive_path("--slurm", &spec.workdir)?;
    let log_dir = directive_path("--out-dir", &spec.log_dir)?;
    directive_value("--slurm", &spec.job_name)?;
    let o = &spec.options;
    let mut lines = vec![
        format!("--job-name={}", spec.job_name),
        format!("--array={}", array_spec(&spec.indices, o.throttle)),
        "--ntasks=1".into(),
        format!("--cpus-per-task={}", spec.cpus_per_task),
        format!("--chdir={workdir}"),
        format!("--output={log_dir}/%A_%a.out"),
        format!("--error={log_dir}/%A_%a.err"),
        // A requeued task appends to its files instead of truncating them.
        "--open-mode=append".into(),
        format!("--signal=B:TERM@{}", o.signal_secs),
        "--requeue".into(),
    ];
    for (key, flag, value) in [
        ("--partition", "partition", &o.partition),
        ("--time", "time", &o.time),
        ("--mem", "mem", &o.mem),
        ("--account", "account", &o.account),
        ("--qos", "qos", &o.qos),
    ] {
        if let Some(v) = value {
            directive_value(key, v)?;
            lines.push(format!("--{flag}={v}"));
        }
    }
    for a in &o.sbatch_args {
        directive_value("--sbatch-arg", a)?;
        if !a.starts_with('-') {
            return Err(invalid(
                "--sbatch-arg",
                format!("`{a}`: expected an sbatch option such as --constraint=avx2"),
            ));
        }
        lines.push(a.clone());
    }
    let command = std::iter::once(spec.program.display().to_string())
        .chain(spec.sweep_args.iter().cloned())
        .map(|a| shell_quote(&a))
        .collect::<Vec<_>>()
        .join(" ");
    if command.contains('\n') {
        return Err(invalid("--slurm", "an argument holds a line break".into()));
    }
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# Written by `trainer sweep --slurm` (trainer {}, git {}).",
        env!("CARGO_PKG_VERSION"),
        crate::rundir::GIT_REVISION
    );
    s += "# Array index = the run's index in `trainer sweep ... --list`. Each task runs one run;\n\
          # on SIGTERM it checkpoints and exits 130, and the same index resumes it (a requeue, or\n\
          # `trainer sweep ... --slurm` again, which submits only the runs not done).\n";
    for l in &lines {
        let _ = writeln!(s, "#SBATCH {l}");
    }
    let _ = writeln!(
        s,
        "export SPARSEDICE_SWEEP_REVISION={}",
        shell_quote(crate::rundir::GIT_REVISION)
    );
    let _ = writeln!(s, "exec {command} --index \"$SLURM_ARRAY_TASK_ID\"");
    Ok(s)
}

/// Submits `script` with `sbatch --parsable` (the `sbatch` on PATH); returns the job id.
pub fn submit(script: &Path) -> Result<String> {
    let out = match Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(TrainError::Sbatch {
                message: format!(
                    "`sbatch` is not on PATH: submit from a Slurm login node (or load its \
                     module); the script is {}, and `--dry-run` writes it without submitting",
                    script.display()
                ),
            });
        }
        Err(e) => {
            return Err(TrainError::Sbatch {
                message: format!("could not run sbatch: {e}"),
            });
        }
    };
    let stdout = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() {
        let code = out
            .status
            .code()
            .map_or("a signal".to_string(), |c| format!("exit code {c}"));
        return Err(TrainError::Sbatch {
            message: format!(
                "refused {} ({code}): {}",
                script.display(),
                if stderr.is_empty() { &stdout } else { &stderr }
            ),
        });
    }
    // `--parsable`: `jobid` or `jobid;cluster`.
    let id = stdout
        .lines()
        .last()
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(TrainError::Sbatch {
            message: format!(
                "submitted {}, but its output has no job id: {stdout:?} {stderr}",
                script.display()
            ),
        });
    }
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3], None), "0-3");
        assert_eq!(array_spec(&[0, 2, 3, 4, 7], Some(2)), "0,2-4,7%2");
        assert_eq!(array_spec(&[5], None), "5");
    }

    fn spec() -> ScriptSpec {
        ScriptSpec {
            program: "/opt/sd/trainer".into(),
            sweep_args: vec![
                "sweep".into(),
                "/home/u/c.yaml".into(),
                "--grid".into(),
                "sampler={kind: dense}".into(),
            ],
            workdir: "/home/u".into(),
            log_dir: "/home/u/runs/slurm".into(),
            job_name: "sweep-c".into(),
            indices: vec![0, 1, 3],
            cpus_per_task: 2,
            options: SlurmOptions {
                time: Some("1:00:00".into()),
                sbatch_args: vec!["--constraint=avx2".into()],
                throttle: Some(4),
                signal_secs: 120,
                ..Default::default()
            },
        }
    }

    #[test]
    fn script_has_every_directive_and_execs_the_trainer() {
        let s = script(&spec()).unwrap();
        for l in [
            "#SBATCH --array=0-1,3%4",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --chdir=/home/u",
            "#SBATCH --output=/home/u/runs/slurm/%A_%a.out",
            "#SBATCH --error=/home/u/runs/slurm/%A_%a.err",
            "#SBATCH --signal=B:TERM@120",
            "#SBATCH --requeue",
            "#SBATCH --time=1:00:00",
            "#SBATCH --constraint=avx2",
            "exec /opt/sd/trainer sweep /home/u/c.yaml --grid 'sampler={kind: dense}' \
             --index \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(s.lines().any(|x| x == l), "{l} missing in\n{s}");
        }
        assert!(!s.contains("--partition"), "{s}");
    }

    #[test]
    fn bad_values_are_refused_naming_the_option() {
        let mut bad = spec();
        bad.options.mem = Some("4G\n#SBATCH --x".into());
        assert!(script(&bad).unwrap_err().to_string().contains("--mem"));
        let mut bad = spec();
        bad.options.sbatch_args = vec!["constraint=avx2".into()];
        assert!(
            script(&bad)
                .unwrap_err()
                .to_string()
                .contains("--sbatch-arg")
        );
        let mut bad = spec();
        bad.log_dir = "/home/my runs/slurm".into();
        assert!(
            script(&bad)
                .unwrap_err()
                .to_string()
                .contains("without spaces")
        );
        let mut bad = spec();
        bad.options.throttle = Some(0);
        assert!(script(&bad).is_err());
    }
}
