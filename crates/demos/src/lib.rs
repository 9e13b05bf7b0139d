//! Expert demonstrations for sparsedice: the [`Trajectory`] type, the ValueDICE npz reader and
//! writer (over the project's one strict `.npy` reader, [`read_npz_arrays`]), the sparse
//! samplers (Uniform, Periodic, Snippets, diversity), the learner-ready [`ExpertArrays`]
//! (normalized, with absorbing states) and the sha256 [`manifest`].
//!
//! Typical use (the trainer):
//! ```no_run
//! use demos::*;
//! # fn main() -> Result<(), DemoError> {
//! let spec = EnvSpec::known("Hopper").expect("known env");
//! let (trajs, _sha) = manifest::load_verified(std::path::Path::new("data/demos/Hopper-v2.npz"), &spec)?;
//! let trajs = choose_trajectories(&trajs, 10, 0)?;
//! let set = subsample(&trajs, &Sampler::Periodic { t: 20, offset: Offset::Fixed(0) }, 0)?;
//! let norm = set.normalizer()?;
//! let arrays = set.to_training(&norm)?;
//! # Ok(()) }
//! ```

pub mod count;
mod env_name;
mod error;
mod expert;
pub mod manifest;
mod npy;
mod npz;
mod sampler;
mod trajectory;

pub use env_name::{ENV_NAMES, KNOWN_ENVS, UnknownEnv, base_name, canonical_name};
pub use error::DemoError;
pub use expert::{ExpertArrays, ExpertSet, Normalizer, stacked_states};
pub use npy::{NpyArray, Values};
pub use npz::{read_npz, read_npz_arrays, read_npz_from, write_npz, write_npz_arrays};
pub use sampler::{
    CHOOSE_STREAM, KEEP_STREAM, Offset, Sampler, SamplerError, Selection, below,
    choose_and_subsample, choose_indices, choose_trajectories, diversity, rng, select, subsample,
    unit,
};
pub use trajectory::{End, EnvSpec, Trajectory};
