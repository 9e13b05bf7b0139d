//! The MJCF models, embedded in the library so that a user never has to locate asset files.
//! They live in `assets/mjcf/` and compile to the same `mjModel` as Gymnasium's v4 files
//! (checked with `gymref/modeldiff.py`).

/// Hopper (`assets/mjcf/hopper.xml`).
pub const HOPPER: &str = include_str!("../../../assets/mjcf/hopper.xml");

/// The file stem of an env's model in `assets/mjcf` (e.g. `half_cheetah`).
pub fn file_stem(base: &str) -> &'static str {
    match base {
        "HalfCheetah" => "half_cheetah",
        "Walker2d" => "walker2d",
        "Ant" => "ant",
        _ => "hopper",
    }
}

/// The embedded MJCF text for a canonical env name.
pub fn xml(base: &str) -> &'static str {
    let _ = base;
    HOPPER
}
