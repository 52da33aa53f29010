//! The one error type of the core. The binding layer (`rust/py/`) maps each variant to a Python
//! exception; nothing in the core panics on user input.

use std::path::PathBuf;

/// Every failure the core can report to a caller.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration key or value is wrong (unknown key, out-of-range value, inconsistent sizes).
    #[error("invalid config: {0}")]
    Config(String),
    /// An array has the wrong shape; names the argument, the expected and the actual shape.
    #[error("wrong shape for {name}: expected {expected}, got {got}")]
    Shape {
        name: String,
        expected: String,
        got: String,
    },
    /// An input holds NaN or infinity.
    #[error("{name} contains a non-finite value (NaN or inf) at flat index {index}")]
    NonFinite { name: String, index: usize },
    /// An input value lies outside its allowed range (e.g. data outside the softmax range).
    #[error(
        "{name} value {value} at flat index {index} is outside the allowed range [{min}, {max}]"
    )]
    OutOfRange {
        name: String,
        value: f64,
        index: usize,
        min: f64,
        max: f64,
    },
    /// Any other invalid argument.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A file is missing or could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file exists but its content is not what it should be.
    #[error("malformed file {path}: {reason}")]
    Format { path: PathBuf, reason: String },
    /// Training met a non-finite loss or gradient at `epoch` (1-based) and stopped before
    /// applying it: the network keeps its state after epoch `epoch - 1`.
    #[error("training diverged at epoch {epoch}: its {what} is not finite; the network keeps its state after epoch {} ({})", .epoch - 1, diverged_hint(*.epoch))]
    Diverged { epoch: u64, what: &'static str },
    /// Planning or goal inference diverged: after `iterations` iterations no sample had a finite
    /// free energy and plan. Every sample's posterior is reset to A = 0 for the next call.
    #[error("regression diverged: after {iterations} iterations no sample (of {samples}) has a finite free energy and plan (a lower lr may help, or a lower ttm when planning); the posterior starts again from A = 0")]
    RegressionDiverged { iterations: usize, samples: usize },
    /// A long computation was stopped by its observer (e.g. Ctrl-C); the state is consistent.
    #[error("interrupted")]
    Interrupted,
}

/// Result with the core's error.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// A malformed-file error on `path`.
    pub fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// A shape mismatch on argument `name`.
    pub fn shape(name: &str, expected: impl std::fmt::Debug, got: impl std::fmt::Debug) -> Self {
        Error::Shape {
            name: name.to_string(),
            expected: format!("{expected:?}"),
            got: format!("{got:?}"),
        }
    }
}

/// What to try after [`Error::Diverged`] at network epoch `epoch`: at the first, no update has
/// been made yet, so the step size is not the cause.
fn diverged_hint(epoch: u64) -> &'static str {
    match epoch {
        1 => "before any update: not the step size; the config's weights (layers.w, w1) or the data's scale",
        _ => "a lower train.lr may help",
    }
}

/// A number for a message: plain, or in exponent form when plain would run to many digits
/// (1e300, not three hundred zeros).
pub fn show(v: f64) -> String {
    match v != 0.0 && !(1e-4..1e15).contains(&v.abs()) {
        true => format!("{v:e}"),
        false => format!("{v}"),
    }
}

/// Fails with [`Error::NonFinite`] when `values` holds NaN or inf.
pub fn check_finite<F: num_traits::Float>(name: &str, values: &[F]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            name: name.to_string(),
            index,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_divergence_before_any_update_does_not_blame_the_step_size() {
        let first = Error::Diverged {
            epoch: 1,
            what: "loss",
        }
        .to_string();
        assert!(
            first.contains("before any update") && !first.contains("lower train.lr"),
            "{first}"
        );
        let later = Error::Diverged {
            epoch: 7,
            what: "gradient",
        }
        .to_string();
        assert!(
            later.contains("state after epoch 6 (a lower train.lr may help)"),
            "{later}"
        );
    }
}
