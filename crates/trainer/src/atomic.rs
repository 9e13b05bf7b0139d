//! Crash-safe file replacement: write a temporary file in the same directory, fsync it,
//! rename it over the target, fsync the directory. A reader sees the old file or the new
//! one, never a torn one.

use crate::error::{Result, TrainError};
use crate::failpoint;
use std::fs::{self, File};
use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

/// Infix of the temporary files: `.<name>.tmp-<random>` beside `<name>`.
const TMP_INFIX: &str = ".tmp-";

/// Replace `path` with `bytes` (see the module docs).
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_parts(path, &[bytes])
}

/// [`write()`] with the content given as consecutive slices (a header and a payload), so a large
/// file need not be assembled in memory first. Errors name `path` (the file being replaced),
/// not the temporary file, which is removed on failure.
pub fn write_parts(path: &Path, parts: &[&[u8]]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let io = |e| TrainError::io(path, e);
    // Dropped before `persist` (an error on the way), the temporary file is removed.
    let mut f = tempfile::Builder::new()
        .prefix(&format!(".{name}{TMP_INFIX}"))
        // Results are shared: the usual mode of a new file, not tempfile's private 0600.
        .permissions(fs::Permissions::from_mode(0o644))
        .tempfile_in(dir)
        .map_err(io)?;
    failpoint::hit("atomic.created", path).map_err(io)?;
    let total: usize = parts.iter().map(|p| p.len()).sum();
    let mut written = 0;
    for part in parts {
        // Two halves around the `atomic.partial` fail point (a torn temporary file).
        let mid = (total / 2).saturating_sub(written).min(part.len());
        f.write_all(&part[..mid]).map_err(io)?;
        if written < total / 2 && written + mid == total / 2 {
            failpoint::hit("atomic.partial", path).map_err(io)?;
        }
        f.write_all(&part[mid..]).map_err(io)?;
        written += part.len();
    }
    failpoint::hit("atomic.written", path).map_err(io)?;
    f.as_file().sync_all().map_err(io)?;
    failpoint::hit("atomic.synced", path).map_err(io)?;
    f.persist(path).map_err(|e| io(e.error))?;
    failpoint::hit("atomic.renamed", path).map_err(io)?;
    // The rename is durable only once the directory entry is on disk.
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| TrainError::io(dir, e))
}

/// Whether `name` is one of [`write()`]'s temporary files (`.<name>.tmp-<random>`).
pub fn is_temp_name(name: &str) -> bool {
    name.starts_with('.')
        && name.rsplit_once(TMP_INFIX).is_some_and(|(_, tail)| {
            !tail.is_empty() && tail.bytes().all(|b| b.is_ascii_alphanumeric())
        })
}

/// Remove the temporary files a killed process left in `dir` (not recursive). Call it only
/// while holding the directory's lock (no other writer can be mid-write). Returns how many
/// were removed.
pub fn remove_stale_temps(dir: &Path) -> Result<usize> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(TrainError::io(dir, e)),
    };
    let mut n = 0;
    for entry in entries {
        let entry = entry.map_err(|e| TrainError::io(dir, e))?;
        let name = entry.file_name();
        if is_temp_name(&name.to_string_lossy()) {
            let p = entry.path();
            fs::remove_file(&p).map_err(|e| TrainError::io(&p, e))?;
            n += 1;
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    #[test]
    fn replaces_and_leaves_no_temp() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("x.bin");
        super::write(&p, b"one").unwrap();
        super::write(&p, b"two!").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two!");
        let names: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&p).unwrap().permissions().mode();
        assert_eq!(mode & 0o044, 0o044, "{mode:o}: others cannot read the file");
    }

    #[test]
    fn parts_are_concatenated_and_temps_recognized() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("x.bin");
        super::write_parts(&p, &[b"ab", b"", b"cde"]).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"abcde");
        assert!(super::is_temp_name(".checkpoint.bin.tmp-123"));
        assert!(super::is_temp_name(".checkpoint.bin.tmp-a8Zq2x"));
        assert!(!super::is_temp_name("checkpoint.bin"));
        assert!(!super::is_temp_name(".x.tmp-"));
        std::fs::write(dir.join(".x.bin.tmp-99"), b"torn").unwrap();
        assert_eq!(super::remove_stale_temps(dir).unwrap(), 1);
        assert!(p.is_file());
    }

    #[test]
    fn missing_directory_is_an_error_naming_it() {
        let p = std::path::Path::new("/nonexistent-dir-for-test/x.bin");
        let e = super::write(p, b"x").unwrap_err().to_string();
        assert!(e.contains("nonexistent-dir-for-test"), "{e}");
    }
}
