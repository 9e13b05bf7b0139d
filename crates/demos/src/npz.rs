//! The ValueDICE npz format: a zip of `.npy` arrays `states` [N, S], `actions` [N, A],
//! `next_states` [N, S], `dones` [N] (and optionally `terminals` [N]), float32 or float64,
//! deflate-compressed or stored.
//!
//! Reading splits the rows into trajectories at `dones` and recovers how each one ended the
//! way the ValueDICE reference does: a trajectory shorter than the env's time limit ended by
//! termination. `dones` marks both kinds of end; when the file also has `terminals` (1 only
//! where the env itself terminated), it must agree with that rule, or the file is rejected.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;

use crate::error::io_err;
use crate::npy::{self, NpyArray, Values};
use crate::{DemoError, End, EnvSpec, Trajectory};

/// Deflate's largest expansion (258-byte matches from 2-bit codes: about 1032 to 1).
const MAX_DEFLATE_RATIO: u64 = 1032;

/// One decoded array: shape and values rounded to f32 (exact for float32 and bool files).
struct Array {
    shape: Vec<usize>,
    values: Vec<f32>,
    /// First value that is not finite once in f32, with its value as stored (a float64 file
    /// may hold numbers beyond f32's range).
    first_bad: Option<(usize, f64)>,
}

/// Reads a ValueDICE npz and splits it into trajectories, checking every array against `spec`.
///
/// Values are stored as f32 (the learner's precision); a float64 file is rounded once here.
pub fn read_npz(path: &Path, spec: &EnvSpec) -> Result<Vec<Trajectory>, DemoError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    read_npz_from(BufReader::new(file), path, spec)
}

/// [`read_npz`] from any seekable reader (e.g. bytes in memory); `path` only names it in errors.
pub fn read_npz_from<R: Read + Seek>(
    reader: R,
    path: &Path,
    spec: &EnvSpec,
) -> Result<Vec<Trajectory>, DemoError> {
    let mut zip = zip::ZipArchive::new(reader).map_err(|e| DemoError::Archive {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;

    let states = read_array(&mut zip, path, "states", false)?;
    let actions = read_array(&mut zip, path, "actions", false)?;
    let next_states = read_array(&mut zip, path, "next_states", false)?;
    let dones = read_array(&mut zip, path, "dones", true)?;
    let terminals = if has_entry(&zip, "terminals") {
        Some(read_array(&mut zip, path, "terminals", true)?)
    } else {
        None
    };

    let n = check_matrix(path, "states", &states, spec, "states", spec.obs_dim)?;
    check_matrix(path, "actions", &actions, spec, "actions", spec.act_dim)?;
    check_matrix(
        path,
        "next_states",
        &next_states,
        spec,
        "states",
        spec.obs_dim,
    )?;
    for (name, arr) in [
        ("states", &states),
        ("actions", &actions),
        ("next_states", &next_states),
    ] {
        if arr.shape[0] != n {
            return Err(bad(
                path,
                name,
                format!("has {} rows, states has {n}", arr.shape[0]),
            ));
        }
    }
    let dones = check_flags(path, "dones", &dones, n)?;
    let terminals = match &terminals {
        Some(t) => Some(check_flags(path, "terminals", t, n)?),
        None => None,
    };

    split(
        path,
        spec,
        &states,
        &actions,
        &next_states,
        &dones,
        terminals.as_deref(),
    )
}

/// Writes trajectories in the ValueDICE layout (deflate-compressed, float32, C order), plus the
/// `terminals` array, so that [`read_npz`] and `numpy.load` read back exactly what was written.
///
/// The file is written to a temporary sibling and renamed into place.
pub fn write_npz(path: &Path, trajs: &[Trajectory]) -> Result<(), DemoError> {
    let first = trajs
        .first()
        .ok_or_else(|| DemoError::Trajectory("nothing to write: no trajectories".into()))?;
    let (s, a) = (first.obs_dim(), first.act_dim());
    if let Some(i) = trajs
        .iter()
        .position(|t| t.obs_dim() != s || t.act_dim() != a)
    {
        return Err(DemoError::Trajectory(format!(
            "trajectory {i} has dims {}/{}, trajectory 0 has {s}/{a}",
            trajs[i].obs_dim(),
            trajs[i].act_dim()
        )));
    }
    let n: usize = trajs.iter().map(Trajectory::len).sum();
    let mut dones = Vec::with_capacity(n);
    let mut terminals = Vec::with_capacity(n);
    for t in trajs {
        for step in 0..t.len() {
            let last = step + 1 == t.len();
            dones.push(if last { 1.0f32 } else { 0.0 });
            terminals.push(if t.is_terminal_step(step) {
                1.0f32
            } else {
                0.0
            });
        }
    }
    let cat = |f: fn(&Trajectory) -> &[f32]| -> Vec<f32> {
        trajs.iter().flat_map(|t| f(t).iter().copied()).collect()
    };
    let arrays = [
        ("states", vec![n, s], cat(Trajectory::states)),
        ("actions", vec![n, a], cat(Trajectory::actions)),
        ("next_states", vec![n, s], cat(Trajectory::next_states)),
        ("dones", vec![n], dones),
        ("terminals", vec![n], terminals),
    ]
    .into_iter()
    .map(|(name, shape, values)| {
        NpyArray::new(shape, Values::F32(values))
            .map(|a| (name, a))
            .map_err(|reason| bad(path, name, reason))
    })
    .collect::<Result<Vec<_>, _>>()?;
    write_npz_arrays(path, arrays.iter().map(|(k, a)| (*k, a)))
}

/// Reads every `<key>.npy` entry of an npz (deflate or stored) as `key` (entries in zip
/// folders keep their `/`), each bounded and decoded like the demonstration arrays.
pub fn read_npz_arrays(path: &Path) -> Result<BTreeMap<String, NpyArray>, DemoError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut zip = zip::ZipArchive::new(BufReader::new(file)).map_err(|e| DemoError::Archive {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let keys: Vec<String> = zip
        .file_names()
        .filter_map(|n| n.ok()?.strip_suffix(".npy").map(str::to_string))
        .collect();
    keys.into_iter()
        .map(|k| read_entry(&mut zip, path, &k).map(|a| (k, a)))
        .collect()
}

/// Writes the arrays, in the order given, as `<key>.npy` entries of a deflate-compressed npz
/// that `numpy.load` reads; written to a temporary sibling and renamed into place, so a crash
/// leaves no half-written file under `path`.
pub fn write_npz_arrays<'a>(
    path: &Path,
    arrays: impl IntoIterator<Item = (&'a str, &'a NpyArray)>,
) -> Result<(), DemoError> {
    let tmp = path.with_extension("npz.tmp");
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        let mut zip = zip::ZipWriter::new(BufWriter::new(file));
        for (name, array) in arrays {
            let bytes = npy::encode(array);
            let opts = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Deflated)
                .large_file(bytes.len() as u64 >= u32::MAX as u64);
            let zerr = |e: zip::result::ZipError| bad(path, name, format!("writing: {e}"));
            zip.start_file(format!("{name}.npy"), opts).map_err(zerr)?;
            zip.write_all(&bytes).map_err(|e| io_err(&tmp, e))?;
        }
        let mut w = zip.finish().map_err(|e| DemoError::Archive {
            path: tmp.clone(),
            reason: e.to_string(),
        })?;
        w.flush().map_err(|e| io_err(&tmp, e))?;
        let file = w.into_inner().map_err(|e| io_err(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| io_err(&tmp, e))
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

fn bad(path: &Path, array: &str, reason: String) -> DemoError {
    DemoError::BadArray {
        path: path.to_path_buf(),
        array: array.to_string(),
        reason,
    }
}

fn has_entry<R: Read + Seek>(zip: &zip::ZipArchive<R>, name: &str) -> bool {
    zip.index_for_name(&format!("{name}.npy")).is_some()
}

/// Reads `<name>.npy` as a demonstration array: float32 or float64 (bool too for `flags`),
/// rounded to f32, with the first value that is not finite in f32 located.
fn read_array<R: Read + Seek>(
    zip: &mut zip::ZipArchive<R>,
    path: &Path,
    name: &str,
    flags: bool,
) -> Result<Array, DemoError> {
    let (shape, values) = read_entry(zip, path, name)?.into_parts();
    let (values, first_bad) = match values {
        Values::F32(v) => {
            let bad = v
                .iter()
                .position(|x| !x.is_finite())
                .map(|i| (i, f64::from(v[i])));
            (v, bad)
        }
        Values::F64(v) => {
            let bad = v
                .iter()
                .position(|&x| !(x as f32).is_finite())
                .map(|i| (i, v[i]));
            (v.into_iter().map(|x| x as f32).collect(), bad)
        }
        Values::Bool(v) if flags => (v.into_iter().map(f32::from).collect(), None),
        Values::Bool(_) => {
            return Err(bad(
                path,
                name,
                "dtype bool is not float32 or float64".into(),
            ));
        }
    };
    Ok(Array {
        shape,
        values,
        first_bad,
    })
}

/// Reads `<name>.npy` from the archive: decompresses (the zip CRC catches corrupt data), parses
/// the npy header and decodes exactly shape-product elements.
fn read_entry<R: Read + Seek>(
    zip: &mut zip::ZipArchive<R>,
    path: &Path,
    name: &str,
) -> Result<NpyArray, DemoError> {
    let entry = format!("{name}.npy");
    if !has_entry(zip, name) {
        let present = zip
            .file_names()
            .filter_map(|n| n.ok().map(|n| n.into_owned()))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(DemoError::MissingArray {
            path: path.to_path_buf(),
            array: name.to_string(),
            present,
        });
    }
    let mut bytes = Vec::new();
    {
        let f = zip
            .by_name(&entry)
            .map_err(|e| bad(path, name, format!("cannot open the zip entry: {e}")))?;
        // The declared size is untrusted: deflate expands at most ~1032:1, so an entry that
        // claims more than that of its compressed bytes is corrupt (a zip bomb), and the read
        // below stops one byte past the declared size either way (the zip crate also checks).
        let (size, packed) = (f.size(), f.compressed_size());
        if size
            > packed
                .saturating_mul(MAX_DEFLATE_RATIO)
                .saturating_add(1024)
        {
            return Err(bad(
                path,
                name,
                format!(
                    "the entry claims {size} bytes from {packed} compressed bytes, more than \
                     deflate can produce (corrupt file)"
                ),
            ));
        }
        f.take(size.saturating_add(1))
            .read_to_end(&mut bytes)
            .map_err(|e| bad(path, name, format!("corrupt or truncated data: {e}")))?;
        if bytes.len() as u64 != size {
            return Err(bad(
                path,
                name,
                format!(
                    "the entry holds {} bytes, its header says {size} (corrupt file)",
                    bytes.len()
                ),
            ));
        }
    }
    npy::decode(&bytes).map_err(|reason| bad(path, name, reason))
}

/// Checks a [N, d] float array (N ≥ 1, d == expected, every value finite as f32); returns N.
fn check_matrix(
    path: &Path,
    name: &str,
    arr: &Array,
    spec: &EnvSpec,
    what: &'static str,
    expected: usize,
) -> Result<usize, DemoError> {
    let [n, d] = arr.shape[..] else {
        return Err(bad(
            path,
            name,
            format!("expected a 2-D array, the shape is {:?}", arr.shape),
        ));
    };
    if d != expected {
        return Err(DemoError::Dims {
            path: path.to_path_buf(),
            env: spec.name.clone(),
            what,
            expected,
            found: d,
        });
    }
    if n == 0 {
        return Err(bad(path, name, "has no rows".into()));
    }
    if let Some((i, value)) = arr.first_bad {
        return Err(DemoError::NonFinite {
            path: path.to_path_buf(),
            array: name.to_string(),
            row: i / d,
            col: i % d,
            value,
        });
    }
    Ok(n)
}

/// Checks a [N] (or [N, 1]) 0/1 flag array; returns it as bools.
fn check_flags(path: &Path, name: &str, arr: &Array, n: usize) -> Result<Vec<bool>, DemoError> {
    let rows = match arr.shape[..] {
        [r] | [r, 1] => r,
        _ => {
            return Err(bad(
                path,
                name,
                format!("expected shape [{n}], the shape is {:?}", arr.shape),
            ));
        }
    };
    if rows != n {
        return Err(bad(path, name, format!("has {rows} rows, states has {n}")));
    }
    arr.values
        .iter()
        .enumerate()
        .map(|(row, &v)| match v {
            0.0 => Ok(false),
            1.0 => Ok(true),
            _ => Err(bad(
                path,
                name,
                format!("row {row} is {v}, expected 0 or 1"),
            )),
        })
        .collect()
}

fn split(
    path: &Path,
    spec: &EnvSpec,
    states: &Array,
    actions: &Array,
    next_states: &Array,
    dones: &[bool],
    terminals: Option<&[bool]>,
) -> Result<Vec<Trajectory>, DemoError> {
    let layout = |reason: String| DemoError::Layout {
        path: path.to_path_buf(),
        reason,
    };
    let rows = |arr: &Array, a: usize, b: usize| -> Vec<f32> {
        let d = arr.shape[1];
        arr.values[a * d..b * d].to_vec()
    };
    let mut trajs = Vec::new();
    let mut start = 0;
    for (row, _) in dones.iter().enumerate().filter(|(_, d)| **d) {
        let end = row + 1;
        let len = end - start;
        let k = trajs.len();
        if len > spec.max_episode_steps {
            return Err(layout(format!(
                "trajectory {k} (rows {start}..{end}) has {len} steps, more than {}'s {}-step limit",
                spec.name, spec.max_episode_steps
            )));
        }
        let ended = if len < spec.max_episode_steps {
            End::Terminated
        } else {
            End::Truncated
        };
        if let Some(term) = terminals {
            let flagged = term[row];
            if flagged != (ended == End::Terminated) {
                return Err(layout(format!(
                    "trajectory {k} (rows {start}..{end}, {len} steps) {} by the {}-step rule, but `terminals` says {}",
                    if ended == End::Terminated {
                        "terminated"
                    } else {
                        "was truncated"
                    },
                    spec.max_episode_steps,
                    if flagged {
                        "terminated"
                    } else {
                        "not terminated"
                    }
                )));
            }
            if let Some(i) = term[start..row].iter().position(|&t| t) {
                return Err(layout(format!(
                    "`terminals` marks row {} inside trajectory {k} (rows {start}..{end}), which has no done there",
                    start + i
                )));
            }
        }
        let traj = Trajectory::new(
            spec.obs_dim,
            spec.act_dim,
            rows(states, start, end),
            rows(actions, start, end),
            rows(next_states, start, end),
            ended,
        )
        .map_err(|e| layout(format!("trajectory {k}: {e}")))?;
        trajs.push(traj);
        start = end;
    }
    if start != dones.len() {
        return Err(layout(format!(
            "rows {start}..{} are not closed by a done flag (cut-off trajectory?)",
            dones.len()
        )));
    }
    Ok(trajs)
}
