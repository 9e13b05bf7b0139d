//! sparsedice-core: the learning half of sparsedice.
//!
//! Networks on faer (f32, row vectors `y = x·W + b`), the tanh-Gaussian actor, Adam, target
//! networks, and the BC / ValueDICE / SparseDice updates with hand-written backprop (double
//! backprop for the gradient penalty). The update math is generic over the float type so the
//! finite-difference checks run the very same code in f64.
//!
//! Entry point: [`Learner`]. The exact math is in `valuedice.rs`, `sparsedice.rs`, `bc.rs`,
//! and the stacked passes in `shard.rs`.

// Index loops over rows/columns read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod actor;
pub mod bc;
pub mod bn;
#[cfg(feature = "oracle")]
pub mod case;
pub mod config;
pub mod dac;
#[cfg(feature = "oracle")]
pub mod dac_case;
pub mod engine;
pub mod error;
pub mod learner;
pub mod linalg;
pub mod nn;
#[cfg(feature = "oracle")]
pub mod npz;
pub mod optim;
pub mod plan;
pub mod prof;
pub mod ratio;
pub mod real;
pub mod shard;
pub mod sparsedice;
pub mod valuedice;

pub use actor::Actor;
pub use config::{
    Algo, BatchNorm, BcLoss, ContrastActions, DacParams, DacReward, DiscRatioParams, GpOn,
    HyperParams, MAX_HIDDEN, SparseDiceWeights,
};
pub use dac::DacStats;
pub use error::CoreError;
pub use learner::{Batch, Learner, SyntheticBatch, UpdateStats};
pub use nn::Mlp;
pub use plan::{SD_TERM_NAMES, Term, Terms};
pub use ratio::RatioStats;
