//! Plain `np.savez` files (uncompressed zip of `.npy` entries), float64 arrays only.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use npyz::WriterBuilder;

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

/// Reads every entry `k.npy` as key `k` (entries in zip folders keep their `/`).
pub fn read(path: &Path) -> Result<BTreeMap<String, Array>, CoreError> {
    let f = File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    let mut zip = zip::ZipArchive::new(BufReader::new(f))
        .map_err(|e| err(path, format!("not a zip/npz: {e}")))?;
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut entry = zip
            .by_index(i)
            .map_err(|e| err(path, format!("entry {i}: {e}")))?;
        let name = entry
            .name()
            .map_err(|e| err(path, format!("entry {i} name: {e}")))?
            .to_string();
        let Some(key) = name.strip_suffix(".npy").map(str::to_string) else {
            continue;
        };
        let mut bytes = Vec::new();
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| err(path, format!("{name}: {e}")))?;
        let npy = npyz::NpyFile::new(&bytes[..])
            .map_err(|e| err(path, format!("{name}: bad npy header: {e}")))?;
        let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
        let fortran = npy.order() == npyz::Order::Fortran;
        let raw: Vec<f64> = npy
            .into_vec()
            .map_err(|e| err(path, format!("{name}: not float64: {e}")))?;
        // np.savez keeps a transposed (F-contiguous) array in Fortran order: reorder to C.
        let data = if fortran && shape.len() > 1 {
            fortran_to_c(&raw, &shape)
        } else {
            raw
        };
        out.insert(key, Array { shape, data });
    }
    Ok(out)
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

/// Writes the arrays as an uncompressed npz.
pub fn write(path: &Path, arrays: &BTreeMap<String, Array>) -> Result<(), CoreError> {
    let f = File::create(path).map_err(|e| err(path, format!("cannot create: {e}")))?;
    let mut zip = zip::ZipWriter::new(BufWriter::new(f));
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (k, a) in arrays {
        let mut buf = Vec::new();
        {
            let shape: Vec<u64> = a.shape.iter().map(|&d| d as u64).collect();
            let mut w = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&shape)
                .writer(&mut buf)
                .begin_nd()
                .map_err(|e| err(path, format!("{k}: {e}")))?;
            w.extend(a.data.iter().copied())
                .map_err(|e| err(path, format!("{k}: {e}")))?;
            w.finish().map_err(|e| err(path, format!("{k}: {e}")))?;
        }
        zip.start_file(format!("{k}.npy"), opts)
            .map_err(|e| err(path, format!("{k}: {e}")))?;
        zip.write_all(&buf)
            .map_err(|e| err(path, format!("{k}: {e}")))?;
    }
    let mut inner = zip.finish().map_err(|e| err(path, e))?;
    inner.flush().map_err(|e| err(path, e))?;
    Ok(())
}

/// Reorders column-major (first index fastest) data into row-major.
fn fortran_to_c(raw: &[f64], shape: &[usize]) -> Vec<f64> {
    let n = raw.len();
    let mut out = vec![0.0; n];
    let mut idx = vec![0usize; shape.len()];
    for &x in raw {
        // `idx` walks the array in Fortran order; place each element at its C offset.
        let mut off = 0;
        for (i, &d) in idx.iter().zip(shape) {
            off = off * d + i;
        }
        out[off] = x;
        for (i, &d) in idx.iter_mut().zip(shape) {
            *i += 1;
            if *i < d {
                break;
            }
            *i = 0;
        }
    }
    out
}
