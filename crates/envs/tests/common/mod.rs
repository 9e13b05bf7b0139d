//! Shared test helpers: locating `../shared` reference data.
#![allow(dead_code)]

use std::path::PathBuf;

/// `/work/shared` (the repository's `../shared`), or a panic naming the missing path.
pub fn shared(rel: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared")
        .join(rel);
    assert!(
        p.exists(),
        "reference data not found: {} (expected the read-only ../shared checkout)",
        p.display()
    );
    p
}

/// Exact equality of two float vectors (NaN equal to NaN), with the first mismatch described.
pub fn same(what: &str, ours: &[f64], theirs: &[f64]) -> Result<(), String> {
    if ours.len() != theirs.len() {
        return Err(format!("{what}: length {} vs {}", ours.len(), theirs.len()));
    }
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        if !(a == b || (a.is_nan() && b.is_nan())) {
            return Err(format!(
                "{what}[{i}]: ours {a:?} vs oracle {b:?} (diff {:e})",
                a - b
            ));
        }
    }
    Ok(())
}
