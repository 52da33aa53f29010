//! numpy <-> Rust conversions shared by the bindings.

use numpy::prelude::*;
use numpy::{PyArray1, PyArrayDyn, PyReadonlyArrayDyn};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use pyo3::PyClass;

use super::errors::to_py;
use crate::error::Error;

/// Any array-like as a float64 array: (values in C order, shape). Fails with a ShapeError naming
/// `name` when it is not `ndim`-dimensional (ndim = None: any).
pub fn f64_array(
    obj: &Bound<'_, PyAny>,
    name: &str,
    ndim: Option<usize>,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    match odd_inside(obj)? {
        Some((at, Odd::Bool)) => {
            return Err(PyTypeError::new_err(format!(
                "{name}: want numbers, not bools ({name}{at} is one)"
            )))
        }
        Some((at, Odd::Masked)) => {
            return Err(PyTypeError::new_err(format!(
                "{name}: a masked array with masked values ({name}{at}) is not read with its mask; fill them first"
            )))
        }
        None => {}
    }
    let np = obj.py().import("numpy")?;
    let not_floats = |e: PyErr| {
        to_py(Error::InvalidArgument(format!(
            "{name} is not a float array: {e}"
        )))
    };
    let given = np.call_method1("asarray", (obj,)).map_err(not_floats)?;
    real_kind(&given, name)?;
    let arr = np
        .call_method1("ascontiguousarray", (given, "float64"))
        .map_err(not_floats)?;
    let arr: PyReadonlyArrayDyn<f64> = arr.extract()?;
    let shape = arr.shape().to_vec();
    if let Some(n) = ndim {
        if shape.len() != n {
            return Err(to_py(Error::shape(
                name,
                format!("{n}-dimensional array"),
                &shape,
            )));
        }
    }
    Ok((arr.as_array().iter().copied().collect(), shape))
}

/// A TypeError naming `name` unless `given` (numpy's reading of an argument) holds real numbers:
/// numpy would parse strings ("0.5"), drop an imaginary part with a warning and turn None into
/// NaN. An object array (large ints, Fractions, Decimals, a frame's nullable floats) passes
/// when none of its entries is one of those.
fn real_kind(given: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    let dtype = given.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let bent = match kind.as_str() {
        "f" | "i" | "u" => return Ok(()),
        "O" => match bent_entry(given)? {
            None => return Ok(()),
            Some(entry) if given.getattr("ndim")?.extract::<usize>()? == 0 => {
                format!("{}", entry.repr()?)
            }
            Some(entry) => format!("{} in it", entry.repr()?),
        },
        _ => format!("an array of {}", dtype.str()?),
    };
    Err(PyTypeError::new_err(format!(
        "{name}: want real numbers, got {bent}"
    )))
}

/// The first entry of an object array that numpy would bend into a float (a string, bytes,
/// None, a complex or a bool), if any.
fn bent_entry<'py>(given: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyAny>>> {
    for entry in given.getattr("flat")?.try_iter()? {
        let entry = entry?;
        let odd = entry.is_none()
            || entry.is_instance_of::<pyo3::types::PyString>()
            || entry.is_instance_of::<pyo3::types::PyBytes>()
            || entry.is_instance_of::<pyo3::types::PyComplex>()
            || is_bool(&entry)?
            || matches!(
                entry.get_type().name()?.to_string().as_str(),
                "complex64" | "complex128" | "clongdouble"
            );
        if odd {
            return Ok(Some(entry));
        }
    }
    Ok(None)
}

/// Loads numpy's C API at import. rust-numpy loads it at the first array made, importing
/// numpy modules; a Ctrl-C pending then (a long first call interrupted) failed that import
/// and rust-numpy panicked. Made here, the first array meets no pending signal.
pub fn init(py: Python<'_>) {
    PyArray1::<f64>::zeros(py, 1, false);
}

/// A flat f32 vector as a numpy array of `shape`.
pub fn array_f32<'py>(
    py: Python<'py>,
    v: Vec<f32>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    PyArray1::from_vec(py, v).reshape(shape.to_vec())
}

/// A flat f64 vector as a numpy array of `shape`.
pub fn array_f64<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    PyArray1::from_vec(py, v).reshape(shape.to_vec())
}

/// The wrapper `slf` borrowed for a call that releases the GIL or calls back into Python (the
/// long calls and `reset`). A second such call into the same object meanwhile gets a
/// RuntimeError saying so (PyO3's own says "Already borrowed"; getters and read-only methods
/// still give PyO3's); `what` names the class.
pub fn exclusive<'py, T: PyClass<Frozen = pyo3::pyclass::boolean_struct::False>>(
    slf: &Bound<'py, T>,
    what: &str,
) -> PyResult<PyRefMut<'py, T>> {
    slf.try_borrow_mut().map_err(|_| busy(what))
}

/// `slf` borrowed to read, or the error saying that a call (another thread's, or the one
/// whose callback this is) has it: [`exclusive`]'s message, not PyO3's "Already mutably
/// borrowed".
pub fn shared<'py, T: PyClass>(slf: &Bound<'py, T>, what: &str) -> PyResult<PyRef<'py, T>> {
    slf.try_borrow().map_err(|_| busy(what))
}

/// What [`exclusive`] and [`shared`] say of an object in use (and how a training callback's
/// error is recognised as one).
pub const BUSY: &str = "is in use by another call";

fn busy(what: &str) -> PyErr {
    PyRuntimeError::new_err(format!(
        "this {what} {BUSY} (another thread, or a callback inside its own call): use one {what} \
         per thread"
    ))
}

/// A new dict.
pub fn dict(py: Python<'_>) -> Bound<'_, PyDict> {
    PyDict::new(py)
}

/// An int argument (`#[pyo3(from_py_with = int_arg)] seed: i128`): an int or a numpy int,
/// not a bool. PyO3's own conversion takes `True` as 1, so `samples=True` would run one
/// sample; this raises a TypeError, which PyO3 notes with the argument's name. Counts, seeds
/// and dims are taken so, then checked by [`nonneg`], [`positive`] or [`at_least`]. Taken
/// through `from_py_with`, an argument's default stays a literal that `help()` shows.
pub fn int_arg(obj: &Bound<'_, PyAny>) -> PyResult<i128> {
    refuse_bool(obj, "an int")?;
    obj.extract::<i128>().map_err(|e| wanted(obj, e, "an int"))
}

/// A float argument, as [`int_arg`]: a float, an int or a numpy number, not a bool (`lr=True`
/// would be a step size of 1).
pub fn real_arg(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    refuse_bool(obj, "a number")?;
    obj.extract::<f64>().map_err(|e| wanted(obj, e, "a number"))
}

/// PyO3's TypeError for an argument of the wrong type ("'float' object cannot be interpreted
/// as an integer") restated with what was given (`want an int, got 1.7`); other errors (an
/// int too large: OverflowError) kept.
fn wanted(obj: &Bound<'_, PyAny>, err: PyErr, want: &str) -> PyErr {
    if !err.is_instance_of::<PyTypeError>(obj.py()) {
        return err;
    }
    let got = obj
        .repr()
        .map_or_else(|_| "?".to_string(), |r| r.to_string());
    PyTypeError::new_err(format!("want {want}, got {got}"))
}

/// `_core._real_array(value, name)`: `value` as a float64 array under the bindings' own
/// checks ([`f64_array`]), for the Python wrappers that must convert an array themselves
/// (`run_episode`'s trajectory, the humanoid's joint targets) before the bindings see it.
#[pyfunction]
#[pyo3(name = "_real_array")]
fn real_array<'py>(value: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (v, shape) = f64_array(value, name, None)?;
    array_f64(value.py(), v, &shape)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(real_array, m)?)
}

/// An optional int argument (`iterations=None`): None kept, else [`int_arg`].
pub fn opt_int_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<i128>> {
    optional(obj, int_arg)
}

/// An optional float argument (`kappa=None`): None kept, else [`real_arg`].
pub fn opt_real_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    optional(obj, real_arg)
}

/// An optional list of ints (`sensory_dims=None`): None kept, else each entry by [`int_arg`].
pub fn opt_int_list_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<i128>>> {
    optional(obj, |o| list_of(o, int_arg))
}

/// A list of floats (positions, joint targets), each entry by [`real_arg`].
pub fn real_list_arg(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    list_of(obj, real_arg)
}

/// An optional list of floats (`dim_weights=None`): None kept, else [`real_list_arg`].
pub fn opt_real_list_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<f64>>> {
    optional(obj, real_list_arg)
}

fn optional<T>(
    obj: &Bound<'_, PyAny>,
    take: impl Fn(&Bound<'_, PyAny>) -> PyResult<T>,
) -> PyResult<Option<T>> {
    match obj.is_none() {
        true => Ok(None),
        false => take(obj).map(Some),
    }
}

/// Every entry of a sequence (PyO3's `Vec` extraction: a str is refused) by `take`.
fn list_of<T>(
    obj: &Bound<'_, PyAny>,
    take: impl Fn(&Bound<'_, PyAny>) -> PyResult<T>,
) -> PyResult<Vec<T>> {
    let items: Vec<Bound<'_, PyAny>> = obj.extract()?;
    items.iter().map(take).collect()
}

/// A TypeError for a Python bool or numpy bool where `want` (an int, a number) is expected.
fn refuse_bool(obj: &Bound<'_, PyAny>, want: &str) -> PyResult<()> {
    if is_bool(obj)? {
        return Err(PyTypeError::new_err(format!(
            "want {want}, not a bool ({obj})"
        )));
    }
    Ok(())
}

/// Whether `obj` is a Python bool, a numpy bool (`numpy.bool_`, named `bool` in numpy 2) or a
/// numpy bool array. Only an ndarray's dtype is read, so that the entries of a long list cost
/// no failed attribute lookup each.
fn is_bool(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(match obj.get_type().name()?.to_string().as_str() {
        "bool" | "bool_" => true,
        "ndarray" => obj.getattr("dtype")?.getattr("kind")?.extract::<String>()? == "b",
        _ => false,
    })
}

/// What numpy's float conversion would bend without a word: a bool (cast to 1.0 or 0.0) or a
/// masked array with masked values (read as if they were data).
enum Odd {
    Bool,
    Masked,
}

/// Where an array-like holds an [`Odd`] entry: "" for the array itself (a bool array, a bool,
/// a masked array), "[i, j]" for an entry of nested lists or tuples; None when it holds none.
fn odd_inside(obj: &Bound<'_, PyAny>) -> PyResult<Option<(String, Odd)>> {
    if is_bool(obj)? {
        return Ok(Some((String::new(), Odd::Bool)));
    }
    if obj.get_type().name()? == "MaskedArray" {
        let masked = obj.getattr("mask")?.call_method0("any")?.is_truthy()?;
        return Ok(masked.then(|| (String::new(), Odd::Masked)));
    }
    let items: Vec<Bound<'_, PyAny>> = if let Ok(list) = obj.cast::<PyList>() {
        list.iter().collect()
    } else if let Ok(tuple) = obj.cast::<PyTuple>() {
        tuple.iter().collect()
    } else {
        return Ok(None);
    };
    for (i, item) in items.iter().enumerate() {
        if let Some((at, odd)) = odd_inside(item)? {
            let inner = at.trim_start_matches('[').trim_end_matches(']');
            let at = match inner.is_empty() {
                true => format!("[{i}]"),
                false => format!("[{i}, {inner}]"),
            };
            return Ok(Some((at, odd)));
        }
    }
    Ok(None)
}

/// A count or seed from Python (an int >= 0). The bindings take these as i128: a negative or
/// too large one is then a ValueError naming `name`, where PyO3's conversion to an unsigned
/// type raises an OverflowError that names nothing.
pub fn nonneg(name: &str, v: i128) -> PyResult<usize> {
    usize::try_from(v).map_err(|_| out_of_range(name, v, usize::MAX as u128))
}

/// A count that must be at least 1 (iterations, samples, threads): as [`nonneg`], with a message
/// that says so for 0 and negative values.
pub fn positive(name: &str, v: i128) -> PyResult<usize> {
    at_least(name, v, 1)
}

/// A count that must be at least `least` (a window: 2): as [`nonneg`], with a message that
/// names the least value for every value below it.
pub fn at_least(name: &str, v: i128, least: usize) -> PyResult<usize> {
    if v < least as i128 {
        return Err(to_py(Error::InvalidArgument(format!(
            "{name} = {v} must be >= {least}"
        ))));
    }
    nonneg(name, v)
}

/// A list of counts (each >= 1) from any iterable of whole numbers: ints, numpy ints, whole
/// floats (np.loadtxt's). Bools, strings and bytes are refused; each error names `name[i]`.
pub fn count_list(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
    let kind = obj.get_type().name()?.to_string();
    let invalid = |what: String| to_py(Error::InvalidArgument(what));
    if ["str", "bytes", "bytearray"].contains(&kind.as_str()) {
        return Err(invalid(format!(
            "{name} must be a sequence of ints, not {kind}"
        )));
    }
    let items = obj
        .try_iter()
        .map_err(|_| invalid(format!("{name} must be a sequence of ints, not {kind}")))?;
    let mut out = Vec::new();
    for (i, item) in items.enumerate() {
        out.push(count_entry(&format!("{name}[{i}]"), &item?)?);
    }
    Ok(out)
}

/// One entry of [`count_list`].
fn count_entry(entry: &str, item: &Bound<'_, PyAny>) -> PyResult<usize> {
    let kind = item.get_type().name()?.to_string();
    let invalid = |what: String| to_py(Error::InvalidArgument(what));
    if is_bool(item)? {
        return Err(invalid(format!(
            "{entry} = {item}: want an int, not a bool"
        )));
    }
    if let Ok(v) = item.extract::<i128>() {
        return positive(entry, v);
    }
    match item.extract::<f64>() {
        // whole floats up to 2^53 are exact
        Ok(f) if f.fract() == 0.0 && f.abs() <= 9.007_199_254_740_992e15 => {
            positive(entry, f as i128)
        }
        Ok(f) => Err(invalid(format!(
            "{entry} = {} must be a whole number below 2^53",
            crate::error::show(f)
        ))),
        Err(_) => Err(invalid(format!("{entry}: want an int, got {kind}"))),
    }
}

/// A list of raw dims from Python (each an int >= 0), None kept: a negative entry is a
/// ValueError naming `name[i]` (PyO3's conversion to usize raises an OverflowError naming
/// nothing).
pub fn dim_list(name: &str, v: Option<Vec<i128>>) -> PyResult<Option<Vec<usize>>> {
    v.map(|v| {
        v.into_iter()
            .enumerate()
            .map(|(i, d)| nonneg(&format!("{name}[{i}]"), d))
            .collect()
    })
    .transpose()
}

/// One optional raw dim from Python: None kept, a negative value a ValueError naming `name`.
pub fn opt_dim(name: &str, v: Option<i128>) -> PyResult<Option<usize>> {
    v.map(|d| nonneg(name, d)).transpose()
}

/// [`nonneg`] as u64 (seeds, epochs: up to 2^64 - 1).
pub fn nonneg_u64(name: &str, v: i128) -> PyResult<u64> {
    u64::try_from(v).map_err(|_| out_of_range(name, v, u64::MAX as u128))
}

fn out_of_range(name: &str, v: i128, max: u128) -> PyErr {
    let why = if v < 0 {
        "must be >= 0".to_string()
    } else {
        format!("must be at most {max}")
    };
    to_py(Error::InvalidArgument(format!("{name} = {v} {why}")))
}
