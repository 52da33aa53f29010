//! The PyO3 binding layer: `#[pyclass]` wrappers, numpy conversions and the exception mapping.
//! The only code in the crate that knows Python. Each submodule registers its classes here.

use pyo3::prelude::*;

mod convert;
mod errors;
mod humanoid;
mod interrupt;
mod network;
mod offline;
mod regress;
mod world2d;

/// The extension module `tglean_rs._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", crate::VERSION)?;
    m.add("__build__", crate::BUILD)?;
    convert::init(m.py());
    convert::register(m)?;
    interrupt::init(m.py())?;
    interrupt::register(m)?;
    errors::register(m)?;
    network::register(m)?;
    regress::register(m)?;
    offline::register(m)?;
    world2d::register(m)?;
    humanoid::register(m)?;
    Ok(())
}
