use thiserror::Error;

/// Everything that can go wrong in the safe layer.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MjError {
    /// The linked libmujoco is not the version of the committed bindings.
    #[error("libmujoco version {library} does not match the bindings' header version {header}")]
    Version { library: i32, header: u32 },
    /// `mj_loadXML` failed; `message` is MuJoCo's own error text.
    #[error("cannot load MuJoCo model '{path}': {message}")]
    Load { path: String, message: String },
    /// MuJoCo called its error handler (`mju_error`), e.g. when its stack overflows.
    #[error("MuJoCo error in {during}: {message}")]
    Fatal {
        during: &'static str,
        message: String,
    },
    /// A name, or XML text, that cannot be handed to C (interior NUL, too long, ...).
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// A slice given to a setter has the wrong length.
    #[error("{field}: expected {expected} values, got {got}")]
    Length {
        field: &'static str,
        expected: usize,
        got: usize,
    },
}
