//! Ctrl-C for long calls: a signal check that the core's loops call now and then (training's
//! observer, the planners' poll), and a process-wide stop request for calls running on worker
//! threads, where Python delivers no signals (`tglean_rs.experiments.common.parallel` sets it
//! when the main thread is interrupted).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

/// Set while every running call should end (see [`request_stop`]).
static STOP: AtomicBool = AtomicBool::new(false);
/// Python's ident of its main thread (`threading.main_thread().ident`), where alone it runs
/// signal handlers; 0 until [`init`].
static MAIN: AtomicU64 = AtomicU64::new(0);

/// Records Python's main thread (whichever thread imports the module).
pub fn init(py: Python<'_>) -> PyResult<()> {
    let main = py.import("threading")?.call_method0("main_thread")?;
    MAIN.store(main.getattr("ident")?.extract()?, Ordering::Relaxed);
    Ok(())
}

/// Python's ident of the calling thread.
fn this_thread() -> u64 {
    // SAFETY: PyThread_get_thread_ident needs no GIL and no arguments (stable ABI).
    unsafe { pyo3::ffi::PyThread_get_thread_ident() as u64 }
}

/// A KeyboardInterrupt when [`request_stop`] asked every call to end (one atomic load, no GIL):
/// the bindings check it at the start of each call (`interrupt::check_stop()?`), so that a loop
/// of short calls stops at its next one.
pub fn check_stop() -> PyResult<()> {
    match STOP.load(Ordering::Relaxed) {
        true => Err(PyKeyboardInterrupt::new_err("stop requested")),
        false => Ok(()),
    }
}

/// The error that should end a running call now, if any: a KeyboardInterrupt when a stop was
/// requested, else on the main thread whatever the signal handlers raise (the GIL is taken
/// only there: elsewhere it would be taken for nothing).
pub fn pending() -> Option<PyErr> {
    if let Err(e) = check_stop() {
        return Some(e);
    }
    if MAIN.load(Ordering::Relaxed) != this_thread() {
        return None;
    }
    Python::attach(|py| py.check_signals().err())
}

/// `_request_stop(on)`: asks every running training, planning and inference call to end after
/// its current epoch or iteration with KeyboardInterrupt, and every call that starts while it
/// is set to raise at once (on = True); or clears the request.
#[pyfunction]
#[pyo3(name = "_request_stop")]
fn request_stop(on: bool) {
    STOP.store(on, Ordering::Relaxed);
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(request_stop, m)?)
}
