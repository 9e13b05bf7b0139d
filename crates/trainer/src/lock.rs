//! One writer per run directory: `<run dir>/lock` holds the writer's host, pid, start time and
//! Slurm job id (JSON). It is created atomically with its content (written to a temporary
//! file, then hard-linked to `lock`: the link fails if a lock exists, on NFS too) and removed
//! when the writer lets go of it, normally or by error.
//!
//! A lock whose holder is certainly gone is taken over, with a message on stderr:
//! - same host, and that pid is no longer alive;
//! - the same Slurm job (a requeued task, whose previous run died with its node);
//! - another Slurm job that `squeue` no longer lists as pending or running.
//!
//! Any other lock is a [`TrainError::Locked`] error (exit code 4) naming the holder: a live
//! process, or one on another host whose fate this host cannot know.

use crate::error::{Result, TrainError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The lock's file name inside a run directory.
pub const LOCK_FILE: &str = "lock";

/// Who holds (or held) a run directory's lock.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LockHolder {
    pub host: String,
    pub pid: u32,
    pub started_unix: f64,
    /// `SLURM_JOB_ID` of the holder (a task of an array has its own id), if it ran under Slurm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slurm_job_id: Option<String>,
}

impl LockHolder {
    /// This process.
    pub fn current() -> LockHolder {
        LockHolder {
            host: hostname(),
            pid: std::process::id(),
            started_unix: crate::rundir::unix_time(),
            slurm_job_id: slurm_job_id(),
        }
    }

    /// `pid 123 on host node7 (Slurm job 4567), locked 42 s ago`.
    pub fn describe(&self) -> String {
        let job = self
            .slurm_job_id
            .as_ref()
            .map_or(String::new(), |j| format!(" (Slurm job {j})"));
        let age = crate::rundir::unix_time() - self.started_unix;
        // A lock written by hand (or by a clock far off) has no meaningful age.
        let since = if self.started_unix > 0.0 && (0.0..1e8).contains(&age) {
            format!(", locked {age:.0} s ago")
        } else {
            String::new()
        };
        format!("pid {} on host {}{job}{since}", self.pid, self.host)
    }

    /// Whether the holder is certainly gone (see the module documentation). Unknown means
    /// alive: a lock is only ever taken over when that is safe.
    pub fn is_gone(&self) -> bool {
        let me = LockHolder::current();
        if self.host == me.host && self.pid == me.pid {
            return false;
        }
        if self.slurm_job_id.is_some() && self.slurm_job_id == me.slurm_job_id {
            // Slurm runs a job once at a time: the holder was an earlier run of this job.
            return true;
        }
        if self.host == me.host {
            return !process_alive(self.pid);
        }
        self.slurm_job_id.as_deref().is_some_and(slurm_job_gone)
    }
}

/// This host's name (`gethostname`), `unknown` if it cannot be read.
pub fn hostname() -> String {
    let name = rustix::system::uname();
    let name = name.nodename().to_string_lossy();
    if name.is_empty() {
        "unknown".into()
    } else {
        name.into_owned()
    }
}

/// `SLURM_JOB_ID` of this process, if it runs inside a Slurm job.
pub fn slurm_job_id() -> Option<String> {
    std::env::var("SLURM_JOB_ID").ok().filter(|s| !s.is_empty())
}

/// Whether a process with this pid exists on this host (EPERM: it exists, owned by another
/// user).
pub fn process_alive(pid: u32) -> bool {
    let Some(pid) = i32::try_from(pid)
        .ok()
        .and_then(rustix::process::Pid::from_raw)
    else {
        return false;
    };
    // Signal 0: only checks for the process, sends nothing.
    match rustix::process::test_kill_process(pid) {
        Ok(()) => true,
        Err(e) => e == rustix::io::Errno::PERM,
    }
}

/// Whether Slurm says job `id` is over: `squeue -h -j ID -o %T` lists nothing (finished jobs
/// are not listed) or does not know the id. Anything else, `squeue` missing included, counts
/// as alive.
fn slurm_job_gone(id: &str) -> bool {
    let Ok(out) = Command::new("squeue")
        .args(["-h", "-j", id, "-o", "%T"])
        .output()
    else {
        return false;
    };
    if out.status.success() {
        return String::from_utf8_lossy(&out.stdout).trim().is_empty();
    }
    String::from_utf8_lossy(&out.stderr).contains("Invalid job id")
}

/// The lock file of a run directory.
pub fn lock_path(run_dir: &Path) -> PathBuf {
    run_dir.join(LOCK_FILE)
}

/// The current holder of a run directory's lock, if there is a lock.
pub fn read_holder(run_dir: &Path) -> Result<Option<LockHolder>> {
    let path = lock_path(run_dir);
    match std::fs::read_to_string(&path) {
        Ok(text) => parse(&path, &text).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(TrainError::io(path, e)),
    }
}

fn parse(path: &Path, text: &str) -> Result<LockHolder> {
    serde_json::from_str(text).map_err(|e| TrainError::RunDir {
        path: path.to_path_buf(),
        message: format!("unreadable lock file ({e}); delete it if no process uses the run"),
    })
}

/// A held lock; dropping it removes the lock file (if it is still ours).
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    content: String,
}

impl RunLock {
    /// Locks `run_dir` (which must exist) for this process, taking over a lock whose holder is
    /// gone; a live holder is [`TrainError::Locked`].
    pub fn acquire(run_dir: &Path) -> Result<RunLock> {
        let path = lock_path(run_dir);
        let me = LockHolder::current();
        let content = serde_json::to_string(&me).map_err(|e| TrainError::RunDir {
            path: path.clone(),
            message: e.to_string(),
        })? + "\n";
        let tmp = run_dir.join(format!(".lock.tmp-{}-{}", me.host, me.pid));
        std::fs::write(&tmp, &content).map_err(|e| TrainError::io(&tmp, e))?;
        let result = Self::link(&tmp, &path, run_dir);
        let _ = std::fs::remove_file(&tmp);
        result?;
        Ok(RunLock { path, content })
    }

    fn link(tmp: &Path, path: &Path, run_dir: &Path) -> Result<()> {
        // A few rounds: a takeover races with other takers, each round re-reads the lock.
        for _ in 0..5 {
            match create(tmp, path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(TrainError::io(path, e)),
            }
            let text = match std::fs::read_to_string(path) {
                Ok(t) => t,
                // Released in between: try again.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(TrainError::io(path, e)),
            };
            let holder = parse(path, &text)?;
            if !holder.is_gone() {
                return Err(TrainError::Locked {
                    path: run_dir.to_path_buf(),
                    holder: holder.describe(),
                });
            }
            // Remove it only if it is still the lock we judged (not a new holder's).
            if std::fs::read_to_string(path).is_ok_and(|t| t == text) {
                eprintln!(
                    "{}: taking over the lock of {} (that process is gone)",
                    run_dir.display(),
                    holder.describe()
                );
                match std::fs::remove_file(path) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(TrainError::io(path, e)),
                }
            }
        }
        Err(TrainError::RunDir {
            path: run_dir.to_path_buf(),
            message: "could not take the lock: other processes keep taking it".into(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Creates `path` with `tmp`'s content, failing with `AlreadyExists` if it exists: a hard link
/// (atomic with its content), or an exclusive create where the filesystem has no hard links.
fn create(tmp: &Path, path: &Path) -> std::io::Result<()> {
    match std::fs::hard_link(tmp, path) {
        Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => {
            use std::io::Write;
            let content = std::fs::read(tmp)?;
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)?;
            f.write_all(&content)
        }
        r => r,
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        if std::fs::read_to_string(&self.path).is_ok_and(|t| t == self.content) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant(d: &Path, holder: &LockHolder) {
        std::fs::write(lock_path(d), serde_json::to_string(holder).unwrap()).unwrap();
    }

    #[test]
    fn one_holder_released_on_drop() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().to_path_buf();
        let lock = RunLock::acquire(&d).unwrap();
        let holder = read_holder(&d).unwrap().unwrap();
        assert_eq!(
            (holder.pid, holder.host.clone()),
            (std::process::id(), hostname())
        );
        // The holder itself (this process) is not gone: a second acquire is refused.
        let e = RunLock::acquire(&d).unwrap_err();
        assert!(matches!(e, TrainError::Locked { .. }), "{e}");
        assert_eq!(e.exit_code(), crate::exit_code::LOCKED);
        drop(lock);
        assert!(read_holder(&d).unwrap().is_none());
        // No temporary files are left behind.
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    }

    #[test]
    fn hostname_is_the_kernels_and_this_process_is_alive() {
        let kernel = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
        assert_eq!(hostname(), kernel.trim());
        assert!(process_alive(std::process::id()));
        assert!(!process_alive(0));
        assert!(!process_alive(u32::MAX));
    }

    #[test]
    fn a_dead_local_holder_is_taken_over_a_live_or_remote_one_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().to_path_buf();
        // A process that has exited: its pid is free (not reused this quickly).
        let mut child = Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let mut h = LockHolder::current();
        h.pid = dead;
        h.slurm_job_id = None;
        plant(&d, &h);
        assert!(h.is_gone());
        let lock = RunLock::acquire(&d).unwrap();
        assert_eq!(read_holder(&d).unwrap().unwrap().pid, std::process::id());
        drop(lock);

        // A live process on this host.
        let mut sleeper = Command::new("sleep").arg("30").spawn().unwrap();
        h.pid = sleeper.id();
        plant(&d, &h);
        let e = RunLock::acquire(&d).unwrap_err().to_string();
        assert!(
            e.contains(&format!("pid {}", h.pid)) && e.contains("delete the lock file"),
            "{e}"
        );
        let _ = sleeper.kill();
        let _ = sleeper.wait();

        // Another host without a Slurm job: unknowable, so refused.
        h.host = "some-other-host".into();
        h.pid = dead;
        plant(&d, &h);
        assert!(!h.is_gone());
        let e = RunLock::acquire(&d).unwrap_err().to_string();
        assert!(e.contains("some-other-host"), "{e}");
        // An unreadable lock is an error naming the file.
        std::fs::write(lock_path(&d), "{not json").unwrap();
        let e = RunLock::acquire(&d).unwrap_err().to_string();
        assert!(e.contains("unreadable lock file"), "{e}");
    }
}
