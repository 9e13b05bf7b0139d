//! The sha256 manifest of a demonstration directory (`manifest.json` beside the npz files).
//!
//! `cargo xtask fetch-demos` records every file it validated; every later load checks the
//! file's hash against it ([`verify`], [`load_verified`]), so a file changed or replaced after
//! the download is refused instead of silently training on other data.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::io_err;
use crate::{DemoError, EnvSpec, Trajectory, read_npz};

/// File name of the manifest inside a demonstration directory.
pub const FILE_NAME: &str = "manifest.json";

/// What was recorded about one file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Lower-case hex sha256 of the file's bytes.
    pub sha256: String,
    pub bytes: u64,
    /// Env the file was validated for ("Hopper", ...).
    pub env: String,
    /// URL or path it was fetched from.
    pub source: String,
    pub trajectories: usize,
    pub examples: usize,
}

/// `manifest.json`: file name → entry.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub files: BTreeMap<String, Entry>,
}

/// Path of the manifest for the demonstration file `file`.
pub fn manifest_path(file: &Path) -> PathBuf {
    file.parent().unwrap_or(Path::new(".")).join(FILE_NAME)
}

impl Manifest {
    /// Reads `dir/manifest.json`; an absent manifest is empty.
    pub fn load(dir: &Path) -> Result<Self, DemoError> {
        let path = dir.join(FILE_NAME);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(e) => return Err(io_err(&path, e)),
        };
        Self::parse(&text, &path)
    }

    /// Parses a manifest's text (`path` only names it in errors) and checks every entry's
    /// sha256 is 64 lower-case hex digits.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DemoError> {
        let m: Manifest = serde_json::from_str(text).map_err(|e| {
            DemoError::Manifest(format!(
                "{}: not a valid manifest: {e} (delete it and run `cargo xtask fetch-demos` again)",
                path.display()
            ))
        })?;
        for (name, entry) in &m.files {
            let hex = entry.sha256.len() == 64
                && entry
                    .sha256
                    .bytes()
                    .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
            if !hex {
                return Err(DemoError::Manifest(format!(
                    "{}: entry `{name}`: sha256 `{}` is not 64 lower-case hex digits \
                     (delete the manifest and run `cargo xtask fetch-demos` again)",
                    path.display(),
                    entry.sha256.chars().take(80).collect::<String>()
                )));
            }
        }
        Ok(m)
    }

    /// Writes `dir/manifest.json` atomically (temporary file, fsync, rename).
    pub fn save(&self, dir: &Path) -> Result<(), DemoError> {
        let path = dir.join(FILE_NAME);
        let tmp = dir.join(format!("{FILE_NAME}.tmp"));
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| DemoError::Manifest(format!("{}: {e}", path.display())))?;
        let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        f.write_all(text.as_bytes()).map_err(|e| io_err(&tmp, e))?;
        f.write_all(b"\n").map_err(|e| io_err(&tmp, e))?;
        f.sync_all().map_err(|e| io_err(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))
    }
}

/// Records `entry` for `file_name` in `dir`'s manifest (read, update, atomic write).
pub fn record(dir: &Path, file_name: &str, entry: Entry) -> Result<(), DemoError> {
    let mut m = Manifest::load(dir)?;
    m.files.insert(file_name.to_string(), entry);
    m.save(dir)
}

/// Lower-case hex sha256 of a file.
pub fn sha256_file(path: &Path) -> Result<String, DemoError> {
    let mut f = File::open(path).map_err(|e| io_err(path, e))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| io_err(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks `path` against the manifest in its directory; returns the recorded entry.
/// Errors if the manifest has no entry for the file or the hash differs.
pub fn verify(path: &Path) -> Result<Entry, DemoError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| DemoError::Manifest(format!("{}: not a file name", path.display())))?;
    let manifest = Manifest::load(dir)?;
    let entry = manifest.files.get(name).ok_or_else(|| {
        DemoError::Manifest(format!(
            "{}: not in {} (fetch it with `cargo xtask fetch-demos`)",
            path.display(),
            dir.join(FILE_NAME).display()
        ))
    })?;
    let actual = sha256_file(path)?;
    if actual != entry.sha256 {
        return Err(DemoError::Manifest(format!(
            "{}: sha256 {actual} does not match {} ({}); the file changed after it was fetched — re-run `cargo xtask fetch-demos`",
            path.display(),
            dir.join(FILE_NAME).display(),
            entry.sha256
        )));
    }
    Ok(entry.clone())
}

/// [`verify`] then [`read_npz`]: the trajectories and the file's sha256.
pub fn load_verified(path: &Path, spec: &EnvSpec) -> Result<(Vec<Trajectory>, String), DemoError> {
    let entry = verify(path)?;
    Ok((read_npz(path, spec)?, entry.sha256))
}
