//! `np.savez` files of float64 arrays: the reference cases and the probes' outputs.

use std::collections::BTreeMap;
use std::path::Path;

use demos::{NpyArray, Values};

use crate::error::CoreError;

/// An n-d float64 array (C order).
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl Array {
    pub fn scalar(x: f64) -> Self {
        Array {
            shape: vec![],
            data: vec![x],
        }
    }
    pub fn new(shape: &[usize], data: Vec<f64>) -> Self {
        Array {
            shape: shape.to_vec(),
            data,
        }
    }
}

fn err(path: &Path, why: impl std::fmt::Display) -> CoreError {
    CoreError::Npz {
        path: path.display().to_string(),
        why: why.to_string(),
    }
}

/// Reads every entry `k.npy` as key `k` (entries in zip folders keep their `/`), through the
/// project's one npy reader (`demos`); every entry must be float64.
pub fn read(path: &Path) -> Result<BTreeMap<String, Array>, CoreError> {
    let arrays = demos::read_npz_arrays(path).map_err(|e| err(path, e))?;
    arrays
        .into_iter()
        .map(|(key, a)| match a.into_parts() {
            (shape, Values::F64(data)) => Ok((key, Array { shape, data })),
            (_, v) => Err(err(path, format!("{key}: {} is not float64", v.descr()))),
        })
        .collect()
}

/// The two dimensions of 2-D array `key` of a case file (`path` for the error).
pub fn dims2(
    arrays: &BTreeMap<String, Array>,
    key: &str,
    path: &str,
) -> Result<(usize, usize), CoreError> {
    match arrays.get(key) {
        Some(a) if a.shape.len() == 2 => Ok((a.shape[0], a.shape[1])),
        _ => Err(CoreError::Npz {
            path: path.to_string(),
            why: format!("key '{key}' missing or not 2-D"),
        }),
    }
}

/// Writes the arrays as an npz of float64 entries that `numpy.load` reads.
pub fn write(path: &Path, arrays: &BTreeMap<String, Array>) -> Result<(), CoreError> {
    let arrays = arrays
        .iter()
        .map(|(k, a)| {
            NpyArray::new(a.shape.clone(), Values::F64(a.data.clone()))
                .map(|a| (k.as_str(), a))
                .map_err(|e| err(path, format!("{k}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    demos::write_npz_arrays(path, arrays.iter().map(|(k, a)| (*k, a))).map_err(|e| err(path, e))
}
