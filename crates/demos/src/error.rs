//! One error type for the whole crate: every variant names the file, array, trajectory or
//! parameter that failed, so a message alone is enough to find the problem.

use std::path::PathBuf;

/// What can go wrong when reading, validating, subsampling or verifying demonstrations.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a readable npz (zip) archive: {reason}", path.display())]
    Archive { path: PathBuf, reason: String },
    #[error("{}: array `{array}` is missing (the file has: {present})", path.display())]
    MissingArray {
        path: PathBuf,
        array: String,
        present: String,
    },
    #[error("{}: array `{array}`: {reason}", path.display())]
    BadArray {
        path: PathBuf,
        array: String,
        reason: String,
    },
    #[error("{}: array `{array}` has a non-finite value ({value:?}) at row {row}, column {col}", path.display())]
    NonFinite {
        path: PathBuf,
        array: String,
        row: usize,
        col: usize,
        value: f64,
    },
    #[error("{}: {env} expects {expected}-dim {what}, the file has {found}", path.display())]
    Dims {
        path: PathBuf,
        env: String,
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{}: {reason}", path.display())]
    Layout { path: PathBuf, reason: String },
    #[error("invalid trajectory: {0}")]
    Trajectory(String),
    #[error("invalid sampler parameters: {0}")]
    SamplerParam(#[from] crate::SamplerError),
    #[error("invalid sampler parameters: {0}")]
    Sampler(String),
    #[error("{0}")]
    Manifest(String),
}

pub(crate) fn io_err(path: &std::path::Path, source: std::io::Error) -> DemoError {
    DemoError::Io {
        path: path.to_path_buf(),
        source,
    }
}
