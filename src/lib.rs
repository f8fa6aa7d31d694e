//! rbrlg: static angular rate and noise of rate-biased ring laser gyros.
//!
//! The numerical core, free of Python: estimators (`estimate`), their exact variances and
//! the optimal estimators (`theory`). `python` (feature "python") is the only binding layer.

pub mod allan;
pub mod curve;
pub mod dd;
pub mod error;
pub mod estimate;
pub mod fit;
pub mod normal;
pub mod par;
pub mod simulate;
pub mod theory;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
