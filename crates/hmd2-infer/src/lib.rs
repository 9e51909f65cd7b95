//! # hmd2-infer
//!
//! (placeholder; written below)

pub mod error;
pub mod npy;
pub mod package;
pub mod runtime;
pub mod schedule;
pub mod session;

pub use error::{InferError, Result};
pub mod engine;
pub mod sampler;
pub mod scene;
pub mod tracker;
