//! The MJCF models, embedded in the library so that a user never has to locate asset files.
//! They live in `assets/mjcf/` and compile to the same `mjModel` as Gymnasium's v4 files
//! (checked with `gymref/modeldiff.py`).

/// Hopper (`assets/mjcf/hopper.xml`).
pub const HOPPER: &str = include_str!("../../../assets/mjcf/hopper.xml");

/// HalfCheetah (`assets/mjcf/half_cheetah.xml`).
pub const HALF_CHEETAH: &str = include_str!("../../../assets/mjcf/half_cheetah.xml");
/// Walker2d (`assets/mjcf/walker2d.xml`).
pub const WALKER2D: &str = include_str!("../../../assets/mjcf/walker2d.xml");
/// Ant (`assets/mjcf/ant.xml`).
pub const ANT: &str = include_str!("../../../assets/mjcf/ant.xml");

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
    match base {
        "HalfCheetah" => HALF_CHEETAH,
        "Walker2d" => WALKER2D,
        "Ant" => ANT,
        _ => HOPPER,
    }
}
