//! Project tasks run through `cargo xtask`. The logic lives here (not in `main.rs`) so that it
//! is tested without spawning cargo.

pub mod bindings;
pub mod fetch;
pub mod figures;
pub mod plot;
pub mod table;
