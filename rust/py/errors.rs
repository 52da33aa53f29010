//! Mapping of the core's [`Error`] to Python exceptions.
//!
//! Shape, range, NaN and config problems are `ValueError`s (subclasses named for the problem),
//! missing files `FileNotFoundError`, malformed files `CheckpointError` (a `ValueError`),
//! interruption `KeyboardInterrupt`.

use pyo3::exceptions::{
    PyFileNotFoundError, PyIOError, PyIsADirectoryError, PyKeyboardInterrupt, PyNotADirectoryError,
    PyPermissionError, PyValueError,
};
use pyo3::prelude::*;

use crate::error::Error;

pyo3::create_exception!(
    tglean_rs._core,
    ConfigError,
    PyValueError,
    "An invalid or unknown configuration key or value."
);
pyo3::create_exception!(
    tglean_rs._core,
    ShapeError,
    PyValueError,
    "An array of the wrong shape."
);
pyo3::create_exception!(
    tglean_rs._core,
    NonFiniteError,
    PyValueError,
    "An input holding NaN or infinity, or training or a planning/inference call that diverged."
);
pyo3::create_exception!(
    tglean_rs._core,
    RangeError,
    PyValueError,
    "An input value outside its allowed range."
);
pyo3::create_exception!(
    tglean_rs._core,
    CheckpointError,
    PyValueError,
    "A malformed checkpoint or data file."
);

/// Converts a core error into the matching Python exception.
pub fn to_py(err: Error) -> PyErr {
    let msg = err.to_string();
    match err {
        Error::Config(_) => ConfigError::new_err(msg),
        Error::Shape { .. } => ShapeError::new_err(msg),
        Error::NonFinite { .. } | Error::Diverged { .. } | Error::RegressionDiverged { .. } => {
            NonFiniteError::new_err(msg)
        }
        Error::OutOfRange { .. } => RangeError::new_err(msg),
        Error::InvalidArgument(_) => PyValueError::new_err(msg),
        Error::Io { ref source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        Error::Io { ref source, .. } if source.kind() == std::io::ErrorKind::IsADirectory => {
            PyIsADirectoryError::new_err(msg)
        }
        Error::Io { ref source, .. } if source.kind() == std::io::ErrorKind::NotADirectory => {
            PyNotADirectoryError::new_err(msg)
        }
        Error::Io { ref source, .. } if source.kind() == std::io::ErrorKind::PermissionDenied => {
            PyPermissionError::new_err(msg)
        }
        Error::Io { .. } => PyIOError::new_err(msg),
        Error::Format { .. } => CheckpointError::new_err(msg),
        Error::Interrupted => PyKeyboardInterrupt::new_err(msg),
    }
}

/// `Result<T, Error>` -> `PyResult<T>`.
pub trait IntoPy<T> {
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for crate::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("ShapeError", py.get_type::<ShapeError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("RangeError", py.get_type::<RangeError>())?;
    m.add("CheckpointError", py.get_type::<CheckpointError>())?;
    Ok(())
}
