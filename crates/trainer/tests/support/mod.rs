//! What the tests of the `trainer` binary share beyond `sparsedice_tests`.

use std::path::Path;

/// The `trainer` binary Cargo built for these tests, with their profile (a debug build has
/// the fail points `kill9` uses).
pub fn trainer_bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_trainer"))
}
