//! Test-only fail points: a crash or a failed write at an exact place (inside a checkpoint
//! write, between two halves of a metrics line, at the n-th env step), so the tests of
//! `crates/trainer/tests/kill9.rs` and `full_disk.rs` can prove what a crash or a full disk leaves
//! behind. Compiled only into debug builds (the dev and test profiles, which the tests use);
//! in a release build [`hit`] is an empty inline function and the environment is never read.
//!
//! `SPARSEDICE_FAILPOINT=POINT[@FILE]#N[:ACTION]` fires at the N-th time (counted from 1 in
//! this process) that POINT is reached for a file named FILE (any file when `@FILE` is
//! omitted). ACTION is `kill` (the default: SIGKILL the process, exactly like `kill -9`) or
//! `enospc` (the I/O operation fails with ENOSPC, as on a full disk). Points:
//!
//! | point | where |
//! |---|---|
//! | `atomic.created` | [`crate::atomic::write()`]: the temporary file exists, empty |
//! | `atomic.partial` | half of the bytes written to the temporary file |
//! | `atomic.written` | all bytes written, not yet fsynced |
//! | `atomic.synced` | fsynced, not yet renamed over FILE |
//! | `atomic.renamed` | renamed, the directory not yet fsynced |
//! | `append.partial` | `metrics.csv`/`losses.csv`: half of a line appended |
//! | `append.done` | a whole line appended |
//! | `append.sync` | before the fsync that precedes a checkpoint |
//! | `step` | after an env step (FILE is empty) |

use std::io;
use std::path::Path;

/// Reach fail point `point` for `file` (see the module docs). Returns the injected error for
/// the `enospc` action; the `kill` action does not return.
#[cfg(debug_assertions)]
pub fn hit(point: &str, file: &Path) -> io::Result<()> {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};

    struct Spec {
        point: String,
        file: Option<String>,
        n: u64,
        enospc: bool,
        seen: AtomicU64,
    }
    static SPEC: OnceLock<Option<Spec>> = OnceLock::new();
    let spec = SPEC.get_or_init(|| {
        let raw = std::env::var("SPARSEDICE_FAILPOINT").ok()?;
        let (rest, action) = match raw.rsplit_once(':') {
            Some((r, a)) => (r.to_string(), a.to_string()),
            None => (raw.clone(), "kill".to_string()),
        };
        let (target, n) = rest.rsplit_once('#')?;
        let (point, file) = match target.split_once('@') {
            Some((p, f)) => (p.to_string(), Some(f.to_string())),
            None => (target.to_string(), None),
        };
        let n = n.parse().ok()?;
        let enospc = match action.as_str() {
            "kill" => false,
            "enospc" => true,
            _ => return None,
        };
        Some(Spec {
            point,
            file,
            n,
            enospc,
            seen: AtomicU64::new(0),
        })
    });
    let Some(s) = spec else { return Ok(()) };
    if s.point != point {
        return Ok(());
    }
    if let Some(f) = &s.file
        && file.file_name().is_none_or(|name| name != f.as_str())
    {
        return Ok(());
    }
    if s.seen.fetch_add(1, Ordering::SeqCst) + 1 != s.n {
        return Ok(());
    }
    if s.enospc {
        return Err(io::Error::from_raw_os_error(
            rustix::io::Errno::NOSPC.raw_os_error(),
        ));
    }
    // SIGKILL cannot be caught, so this does not return.
    let _ = rustix::process::kill_process(rustix::process::getpid(), rustix::process::Signal::KILL);
    loop {
        std::thread::park();
    }
}

/// Release builds: no fail points.
#[cfg(not(debug_assertions))]
#[inline(always)]
pub fn hit(_point: &str, _file: &Path) -> io::Result<()> {
    Ok(())
}
