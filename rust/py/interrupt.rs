//! Ctrl-C for long calls: a signal check that the core's loops call now and then (training's
//! observer, the planners' poll), and a process-wide stop request for calls running on worker
//! threads, where Python delivers no signals (`tglean_rs.experiments.common.parallel` sets it
//! when the main thread is interrupted).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::thread::ThreadId;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

/// Set while every running call should end (see [`request_stop`]).
static STOP: AtomicBool = AtomicBool::new(false);
/// The thread that imported the module: Python runs signal handlers there only.
static MAIN: OnceLock<ThreadId> = OnceLock::new();

/// Records the importing thread as the one whose signals count.
pub fn init() {
    let _ = MAIN.set(std::thread::current().id());
}

/// The error that should end a running call now, if any: a KeyboardInterrupt when a stop was
/// requested, else on the main thread whatever the signal handlers raise (the GIL is taken
/// only there: elsewhere it would be taken for nothing).
pub fn pending() -> Option<PyErr> {
    if STOP.load(Ordering::Relaxed) {
        return Some(PyKeyboardInterrupt::new_err("stop requested"));
    }
    if MAIN.get() != Some(&std::thread::current().id()) {
        return None;
    }
    Python::attach(|py| py.check_signals().err())
}

/// `_request_stop(on)`: asks every running training, planning and inference call to end after
/// its current epoch or iteration with KeyboardInterrupt (on = True), or clears the request.
#[pyfunction]
#[pyo3(name = "_request_stop")]
fn request_stop(on: bool) {
    STOP.store(on, Ordering::Relaxed);
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(request_stop, m)?)
}
