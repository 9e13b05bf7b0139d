//! Bindings to MuJoCo 2.2.2 (bindgen-generated, committed in [`raw`]) and the smallest safe layer
//! the environments need: [`Model`], [`Data`] and [`MjError`].
//!
//! MuJoCo's default error handler prints and exits the process. [`Model`]'s constructors install
//! handlers once (see [`handlers`]) so that a MuJoCo error becomes an [`MjError::Fatal`] and a
//! warning is counted instead of being printed (and instead of writing `MUJOCO_LOG.TXT`).

/// The generated bindings (`cargo xtask gen-bindings` rewrites `bindings.rs`).
#[path = "bindings.rs"]
#[rustfmt::skip]
pub mod raw;

mod data;
mod error;
pub mod handlers;
mod model;

pub use data::Data;
pub use error::MjError;
pub use model::Model;

/// Number of MuJoCo warning kinds (`mjNWARNING`).
pub const N_WARNINGS: usize = raw::mjtWarning_::mjNWARNING as usize;

/// Names of MuJoCo's warning kinds, indexed like `mjData.warning` (`mjtWarning`).
pub const WARNING_NAMES: [&str; N_WARNINGS] = [
    "inertia",
    "contactfull",
    "cnstrfull",
    "vgeomfull",
    "badqpos",
    "badqvel",
    "badqacc",
    "badctrl",
];

/// The library's version (e.g. 222 for 2.2.2), as reported by `mj_version()`.
pub fn library_version() -> i32 {
    // SAFETY: mj_version has no preconditions.
    unsafe { raw::mj_version() }
}

/// The version of the headers the bindings were generated from (`mjVERSION_HEADER`).
pub const HEADER_VERSION: u32 = raw::mjVERSION_HEADER;

/// Fails unless the linked library is the version the bindings were generated for: the
/// compile-time layout asserts cannot catch a different `libmujoco.so` at run time.
pub fn check_version() -> Result<(), MjError> {
    let lib = library_version();
    if i64::from(lib) == i64::from(HEADER_VERSION) {
        Ok(())
    } else {
        Err(MjError::Version {
            library: lib,
            header: HEADER_VERSION,
        })
    }
}
