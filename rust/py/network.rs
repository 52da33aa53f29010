//! Python classes of the PV-RNN: `NetworkConfig` and `Network` (training, generation,
//! checkpoints, the authors' checkpoint import).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict};

use super::convert::{
    array_f32, array_f64, count_list, dict, exclusive, f64_array, int_arg, nonneg, nonneg_u64,
    opt_int_arg, opt_real_arg, positive, real_arg, shared, BUSY,
};
use super::errors::{to_py, IntoPy};
use super::interrupt;
use crate::checkpoint::{self, libpvrnn};
use crate::config::{NetworkConfig, TrainConfig};
use crate::error::Error;
use crate::pvrnn::data::Dataset;
use crate::pvrnn::generate::{self, Generation};
use crate::pvrnn::train::{train, Checkpointing, Control, EpochLog};
use crate::pvrnn::Network;

/// A network configuration (sizes, meta-priors, softmax coding, training settings).
#[pyclass(name = "NetworkConfig", module = "tglean_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyNetworkConfig {
    pub inner: NetworkConfig,
}

#[pymethods]
impl PyNetworkConfig {
    /// The paper's Experiment 1 network (Table 1).
    #[staticmethod]
    fn experiment1() -> Self {
        Self {
            inner: NetworkConfig::experiment1(),
        }
    }

    /// The paper's Experiment 2 network (Table 4): tau 2/10/20, 20 raw dims.
    #[staticmethod]
    fn experiment2() -> Self {
        Self {
            inner: NetworkConfig::experiment2(),
        }
    }

    /// Reads a TOML file; unknown keys and invalid values raise ConfigError naming the key.
    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: NetworkConfig::from_toml_file(&path).py_err()?,
        })
    }

    /// Parses a TOML document.
    #[staticmethod]
    fn from_toml_str(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: NetworkConfig::from_toml_str(text).py_err()?,
        })
    }

    /// The configuration as a TOML document.
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// Deterministic units per layer, bottom first.
    #[getter]
    fn d(&self) -> Vec<usize> {
        self.inner.layers.d.clone()
    }
    /// Stochastic (z) units per layer, bottom first.
    #[getter]
    fn z(&self) -> Vec<usize> {
        self.inner.layers.z.clone()
    }
    /// Time constants per layer, bottom first.
    #[getter]
    fn tau(&self) -> Vec<f64> {
        self.inner.layers.tau.clone()
    }
    /// Meta-priors per layer (the KL weights from t = 2), bottom first.
    #[getter]
    fn w(&self) -> Vec<f64> {
        self.inner.layers.w.clone()
    }
    /// The meta-prior at the first step.
    #[getter]
    fn w1(&self) -> f64 {
        self.inner.layers.w1
    }
    /// Raw output dims.
    #[getter]
    fn dims(&self) -> usize {
        self.inner.output.dims
    }
    /// Softmax bins per raw dim.
    #[getter]
    fn bins(&self) -> usize {
        self.inner.output.bins
    }
    /// (raw_min, raw_max): the range the softmax coding covers.
    #[getter]
    fn raw_range(&self) -> (f64, f64) {
        (self.inner.output.raw_min, self.inner.output.raw_max)
    }

    /// The `[train]` settings: {"lr", "beta1", "beta2", "adam_eps", "epochs", "save_every"}.
    #[getter]
    fn train<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        train_dict(py, &self.inner.train)
    }

    /// A copy with the given `[train]` settings changed (the others kept); bad values raise
    /// ConfigError naming the key.
    #[pyo3(signature = (lr = None, beta1 = None, beta2 = None, adam_eps = None, epochs = None, save_every = None))]
    fn with_train(
        &self,
        #[pyo3(from_py_with = opt_real_arg)] lr: Option<f64>,
        #[pyo3(from_py_with = opt_real_arg)] beta1: Option<f64>,
        #[pyo3(from_py_with = opt_real_arg)] beta2: Option<f64>,
        #[pyo3(from_py_with = opt_real_arg)] adam_eps: Option<f64>,
        #[pyo3(from_py_with = opt_int_arg)] epochs: Option<i128>,
        #[pyo3(from_py_with = opt_int_arg)] save_every: Option<i128>,
    ) -> PyResult<Self> {
        let train = changed_train(
            &self.inner.train,
            (lr, beta1, beta2, adam_eps),
            (epochs, save_every),
        )?;
        Ok(Self {
            inner: self.inner.with_train(train).py_err()?,
        })
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    /// Pickling, `copy.copy` and `copy.deepcopy` go through the TOML text (a plain value).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let rebuild = slf.get_type().getattr("from_toml_str")?;
        Ok((rebuild, (slf.borrow().to_toml(),)))
    }

    fn __repr__(&self) -> String {
        let (l, t) = (&self.inner.layers, &self.inner.train);
        format!(
            "NetworkConfig(d={:?}, z={:?}, tau={:?}, w={:?}, w1={}, dims={}, bins={}, lr={}, epochs={})",
            l.d, l.z, l.tau, l.w, l.w1, self.inner.output.dims, self.inner.output.bins, t.lr, t.epochs
        )
    }
}

/// A `[train]` block as a dict.
fn train_dict<'py>(py: Python<'py>, t: &TrainConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in [
        ("lr", t.lr),
        ("beta1", t.beta1),
        ("beta2", t.beta2),
        ("adam_eps", t.adam_eps),
    ] {
        d.set_item(k, v)?;
    }
    d.set_item("epochs", t.epochs)?;
    d.set_item("save_every", t.save_every)?;
    Ok(d)
}

/// `base` with the given (lr, beta1, beta2, adam_eps) and (epochs, save_every) changed.
fn changed_train(
    base: &TrainConfig,
    adam: (Option<f64>, Option<f64>, Option<f64>, Option<f64>),
    counts: (Option<i128>, Option<i128>),
) -> PyResult<TrainConfig> {
    let mut t = base.clone();
    let (lr, beta1, beta2, eps) = adam;
    t.lr = lr.unwrap_or(t.lr);
    t.beta1 = beta1.unwrap_or(t.beta1);
    t.beta2 = beta2.unwrap_or(t.beta2);
    t.adam_eps = eps.unwrap_or(t.adam_eps);
    let count = |key: &str, v: i128| {
        u64::try_from(v).map_err(|_| {
            to_py(Error::Config(format!(
                "train.{key} = {v} must be a whole number in [0, {}]",
                u64::MAX
            )))
        })
    };
    if let Some(e) = counts.0 {
        t.epochs = count("epochs", e)?;
    }
    if let Some(e) = counts.1 {
        t.save_every = count("save_every", e)?;
    }
    Ok(t)
}

/// (A_mu, A_sigma) of one layer.
type LatentPair<'py> = (
    Bound<'py, numpy::PyArrayDyn<f32>>,
    Bound<'py, numpy::PyArrayDyn<f32>>,
);

/// A PV-RNN: train it, generate from it, save and load it.
#[pyclass(name = "Network", module = "tglean_rs._core")]
pub struct PyNetwork {
    pub inner: Network,
}

/// The learning curve {"epoch", "rec_err", "kld" (epochs x layers)} of `Network.train`.
fn curve_dict<'py>(
    py: Python<'py>,
    curve: &[EpochLog],
    layers: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let n = curve.len();
    let out = dict(py);
    out.set_item("epoch", curve.iter().map(|l| l.epoch).collect::<Vec<_>>())?;
    let rec = curve.iter().map(|l| l.rec_err).collect();
    out.set_item("rec_err", array_f64(py, rec, &[n])?)?;
    let kld = curve.iter().flat_map(|l| l.kld.clone()).collect();
    out.set_item("kld", array_f64(py, kld, &[n, layers])?)?;
    Ok(out)
}

/// A progress bar over `total` epochs: tqdm's when it is installed, else
/// `tglean_rs._extras.TextProgress` (a line on stderr every few seconds).
fn progress_bar(py: Python<'_>, total: u64) -> PyResult<Py<PyAny>> {
    let class = match py.import("tqdm") {
        Ok(m) => m.getattr("tqdm")?,
        Err(_) => py.import("tglean_rs._extras")?.getattr("TextProgress")?,
    };
    let kw = [("total", total)].into_py_dict(py)?;
    Ok(class.call((), Some(&kw))?.unbind())
}

/// Calls the Python side of a training run every so often, with the GIL taken only then.
struct TrainObserver {
    callback: Option<Py<PyAny>>,
    callback_every: u64,
    bar: Option<Py<PyAny>>,
    last_poll: Instant,
    pending: u64,
    /// The last epoch's rec_err, for the bar's last update.
    last_rec_err: f64,
    interrupted: Option<PyErr>,
}

impl TrainObserver {
    /// Hands the epochs since the last update and the last rec_err to the bar.
    fn update_bar(&mut self, py: Python<'_>) {
        if let Some(bar) = &self.bar {
            let _ = bar.call_method1(py, "update", (self.pending,));
            let postfix = format!("rec_err={:.3e}", self.last_rec_err);
            let _ = bar.call_method1(py, "set_postfix_str", (postfix,));
            self.pending = 0;
        }
    }

    /// The bar's last update (the epochs since the last poll) and its close.
    fn close_bar(&mut self, py: Python<'_>) {
        if self.pending > 0 {
            self.update_bar(py);
        }
        if let Some(bar) = &self.bar {
            let _ = bar.call_method0(py, "close");
        }
    }

    fn observe(&mut self, log: &EpochLog) -> Control {
        self.pending += 1;
        self.last_rec_err = log.rec_err;
        let due_callback = self.callback.is_some() && log.epoch.is_multiple_of(self.callback_every);
        let due_poll = self.last_poll.elapsed() >= Duration::from_millis(100);
        if !due_callback && !due_poll {
            return Control::Continue;
        }
        self.last_poll = Instant::now();
        if let Some(e) = interrupt::pending() {
            self.interrupted = Some(e);
            return Control::Stop;
        }
        Python::attach(|py| {
            self.update_bar(py);
            if due_callback {
                if let Some(cb) = &self.callback {
                    match cb.call1(py, (log.epoch, log.rec_err, log.kld.clone())) {
                        Ok(r) if r.bind(py).is(pyo3::types::PyBool::new(py, false)) => {
                            return Control::Stop
                        }
                        Ok(_) => {}
                        Err(e) => {
                            self.interrupted = Some(callback_error(py, e));
                            return Control::Stop;
                        }
                    }
                }
            }
            Control::Continue
        })
    }
}

/// The training callback's exception; PyO3's "Already mutably borrowed" (the callback read or
/// used the Network being trained, which `train` holds until it returns) becomes a
/// RuntimeError saying so, with PyO3's as its cause.
fn callback_error(py: Python<'_>, e: PyErr) -> PyErr {
    // PyO3's own borrow error, or ours from a method that reads the network (`shared`)
    let borrow = e.is_instance_of::<pyo3::exceptions::PyRuntimeError>(py)
        && e.value(py).str().is_ok_and(|m| {
            let m = m.to_string_lossy();
            m.starts_with("Already mutably borrowed") || m.contains(BUSY)
        });
    if !borrow {
        return e;
    }
    let clear = pyo3::exceptions::PyRuntimeError::new_err(
        "the training callback used the Network being trained (an attribute, save, parameters, \
         a Planner on it, ...): train() holds it until it returns; use the callback's \
         arguments (epoch, rec_err, kld), or return False to stop training and use it after",
    );
    clear.set_cause(py, Some(e));
    clear
}

fn generation_dict<'py>(
    py: Python<'py>,
    g: Generation,
    net: &Network,
    with_q: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (b, t) = (g.batch, g.steps);
    let out = dict(py);
    out.set_item("x", array_f32(py, g.x, &[b, t, net.arch.dims])?)?;
    out.set_item("softmax", array_f32(py, g.sm, &[b, t, net.arch.units()])?)?;
    let layers = pyo3::types::PyList::empty(py);
    for (lt, la) in g.layers.into_iter().zip(&net.arch.layers) {
        let l = dict(py);
        l.set_item("d", array_f32(py, lt.d, &[b, t, la.d])?)?;
        l.set_item("mu_p", array_f32(py, lt.mu_p, &[b, t, la.z])?)?;
        l.set_item("sigma_p", array_f32(py, lt.sigma_p, &[b, t, la.z])?)?;
        if with_q {
            l.set_item("mu_q", array_f32(py, lt.mu_q, &[b, t, la.z])?)?;
            l.set_item("sigma_q", array_f32(py, lt.sigma_q, &[b, t, la.z])?)?;
            l.set_item("kl", array_f32(py, lt.kl, &[b, t])?)?;
        }
        layers.append(l)?;
    }
    out.set_item("layers", layers)?;
    Ok(out)
}

#[pymethods]
impl PyNetwork {
    /// A freshly initialised network (Glorot-normal weights, zero biases).
    #[new]
    #[pyo3(signature = (config, seed = 0))]
    fn new(config: &PyNetworkConfig, #[pyo3(from_py_with = int_arg)] seed: i128) -> PyResult<Self> {
        let seed = nonneg_u64("seed", seed)?;
        Ok(Self {
            inner: Network::new(config.inner.clone(), seed).py_err()?,
        })
    }

    /// Imports a checkpoint directory of the authors' library (LibPvrnn): its `parameters/`
    /// or the run directory holding it. tau, w and the epochs trained are not stored there:
    /// tau and w come from `config` (default: Experiment 1's), and `epoch` starts at 0.
    #[staticmethod]
    #[pyo3(signature = (directory, config = None))]
    fn from_libpvrnn(directory: PathBuf, config: Option<PyNetworkConfig>) -> PyResult<Self> {
        let cfg = config.map_or_else(NetworkConfig::experiment1, |c| c.inner);
        Ok(Self {
            inner: libpvrnn::load(&directory, cfg).py_err()?,
        })
    }

    /// Writes the checkpoint (config, weights, A, optimiser state, epoch, seed, version, and a
    /// CRC-32 of it all) atomically: a crash mid-save leaves the previous file intact.
    /// `optimizer=False` leaves the Adam state out (a third of the size; further training
    /// restarts its moments); `posterior=False` the trained A and with it the Adam state
    /// (weights and config only: enough to plan and infer, the file to ship; `train` on a
    /// network loaded from it starts new A and moments, on any data, from its epoch count).
    #[pyo3(signature = (path, optimizer = true, posterior = true))]
    fn save(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        path: PathBuf,
        optimizer: bool,
        posterior: bool,
    ) -> PyResult<()> {
        let this = shared(slf, "Network")?;
        let net = &this.inner;
        py.detach(|| checkpoint::native::save_with(net, &path, optimizer, posterior))
            .py_err()
    }

    /// Reads a checkpoint written by `save`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let net = py.detach(|| checkpoint::load(&path)).py_err()?;
        Ok(Self { inner: net })
    }

    /// Trains on `data` (sequences, steps, dims) for `epochs` more epochs (default: the config's).
    ///
    /// Returns the learning curve {"epoch", "rec_err", "kld" (epochs x layers)}. The GIL is
    /// released; `callback(epoch, rec_err, kld)` runs every `callback_every` epochs and may
    /// return False to stop; `progress=True` shows a tqdm bar (without tqdm, a line on stderr
    /// every few seconds). Ctrl-C stops after the current epoch with the trained state kept (and
    /// saved, with `checkpoint`), then raises KeyboardInterrupt, whose `curve` holds the epochs
    /// that ran. With `checkpoint` (its directory must exist: checked before the first epoch),
    /// saves every `save_every` epochs (default: the config's `train.save_every`; 0: only at
    /// the end) and at the end. A non-finite loss or gradient stops it
    /// with NonFiniteError before that epoch's update: the network (and the checkpoint) keeps
    /// the last finite state, and the error's `curve` holds the epochs that ran. A checkpoint
    /// that cannot be written (a full disk, a directory made read-only) stops it with the
    /// OSError, whose `curve` holds the epochs that ran; the network keeps their state.
    ///
    /// `lengths` (one int per sequence, each 1..=steps) trains on sequences of different
    /// lengths padded to a common one: the rows after each end may hold anything (NaN too)
    /// and are left out of the free energy. Give the same lengths when resuming.
    #[pyo3(signature = (data, epochs = None, callback = None, callback_every = 100, progress = false, checkpoint = None, save_every = None, lengths = None))]
    #[allow(clippy::too_many_arguments)]
    fn train<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        data: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = opt_int_arg)] epochs: Option<i128>,
        callback: Option<Py<PyAny>>,
        #[pyo3(from_py_with = int_arg)] callback_every: i128,
        progress: bool,
        checkpoint: Option<PathBuf>,
        #[pyo3(from_py_with = opt_int_arg)] save_every: Option<i128>,
        lengths: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut guard = exclusive(slf, "Network")?;
        let this = &mut *guard;
        let epochs = epochs.map(|v| nonneg_u64("epochs", v)).transpose()?;
        let callback_every = positive("callback_every", callback_every)? as u64;
        let given_every = save_every
            .map(|v| nonneg_u64("save_every", v))
            .transpose()?;
        interrupt::check_stop()?;
        let (raw, shape) = f64_array(data, "data", Some(3))?;
        let lengths = lengths.map(|v| count_list("lengths", &v)).transpose()?;
        let dataset = Dataset::with_lengths(
            raw,
            [shape[0], shape[1], shape[2]],
            lengths,
            &this.inner.coding,
        )
        .py_err()?;
        let epochs = epochs.unwrap_or(this.inner.config.train.epochs);
        if let Some(n) = given_every.filter(|&n| n > 0 && checkpoint.is_none()) {
            return Err(to_py(Error::InvalidArgument(format!(
                "save_every = {n} needs a checkpoint path to save to"
            ))));
        }
        let save_every = given_every.unwrap_or(this.inner.config.train.save_every);
        let bar = match progress {
            true => Some(progress_bar(py, epochs)?),
            false => None,
        };
        let mut obs = TrainObserver {
            callback,
            callback_every,
            bar,
            last_poll: Instant::now(),
            pending: 0,
            last_rec_err: f64::NAN,
            interrupted: None,
        };
        let net = &mut this.inner;
        let every = if save_every > 0 { save_every } else { u64::MAX };
        // the epochs seen, for a divergence's error (train returns no curve with it)
        let mut seen = Vec::new();
        let result = py.detach(|| {
            let ck = checkpoint
                .as_deref()
                .map(|path| Checkpointing { path, every });
            train(net, &dataset, epochs, ck, &mut |log| {
                seen.push(log.clone());
                obs.observe(log)
            })
        });
        obs.close_bar(py);
        let (n_layers, epoch) = (this.inner.arch.n_layers(), this.inner.epoch);
        training_outcome(py, result, &seen, obs.interrupted.take(), (n_layers, epoch))
    }

    /// Regenerates every training sequence from its trained posterior A. Returns {"x" (decoded),
    /// "softmax", "layers": [{"d", "mu_p", "sigma_p", "mu_q", "sigma_q", "kl"} per layer, bottom
    /// first], "lengths"}, arrays (sequences, steps, ...). `eps_scale=0` gives z = mu.
    /// "lengths": each sequence's trained length when some were shorter (rows past an end come
    /// from an A that training never updates: 0, or an imported network's), else None.
    #[pyo3(signature = (eps_scale = 1.0, seed = 0))]
    fn posterior<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        #[pyo3(from_py_with = real_arg)] eps_scale: f64,
        #[pyo3(from_py_with = int_arg)] seed: i128,
    ) -> PyResult<Bound<'py, PyDict>> {
        let seed = nonneg_u64("seed", seed)?;
        let this = shared(slf, "Network")?;
        let net = &this.inner;
        let g = py
            .detach(|| generate::posterior(net, eps_scale, seed))
            .py_err()?;
        let out = generation_dict(py, g, net, true)?;
        let lengths = net.posterior.as_ref().and_then(|p| p.lengths.clone());
        out.set_item("lengths", lengths)?;
        Ok(out)
    }

    /// Generates `steps` steps from the prior for `samples` samples. Returns {"x", "softmax",
    /// "layers": [{"d", "mu_p", "sigma_p"}]}, arrays (samples, steps, ...).
    #[pyo3(signature = (steps, eps_scale = 1.0, seed = 0, samples = 1))]
    fn prior<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        #[pyo3(from_py_with = int_arg)] steps: i128,
        #[pyo3(from_py_with = real_arg)] eps_scale: f64,
        #[pyo3(from_py_with = int_arg)] seed: i128,
        #[pyo3(from_py_with = int_arg)] samples: i128,
    ) -> PyResult<Bound<'py, PyDict>> {
        let steps = nonneg("steps", steps)?;
        let seed = nonneg_u64("seed", seed)?;
        let samples = nonneg("samples", samples)?;
        let this = shared(slf, "Network")?;
        let net = &this.inner;
        let g = py
            .detach(|| generate::prior(net, steps, samples, eps_scale, seed))
            .py_err()?;
        generation_dict(py, g, net, false)
    }

    /// Every weight tensor by name ("layer1.W_dd", ..., "out.W", "out.b"), as float32 copies.
    fn parameters<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let this = shared(slf, "Network")?;
        let out = dict(py);
        for (name, range, shape) in this.inner.arch.tensors() {
            out.set_item(
                name,
                array_f32(py, this.inner.weights[range].to_vec(), &shape)?,
            )?;
        }
        Ok(out)
    }

    /// The trained posterior A per layer: [(A_mu, A_sigma)] each (sequences, steps, z).
    fn latent<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Vec<LatentPair<'py>>> {
        let this = shared(slf, "Network")?;
        let net = &this.inner;
        let p = net.trained_posterior().py_err()?;
        (0..net.arch.n_layers())
            .map(|l| {
                let (mu, sg) = net.latent_arrays(l).py_err()?;
                let shape = [p.n_seq, p.steps, net.arch.layers[l].z];
                Ok((array_f32(py, mu, &shape)?, array_f32(py, sg, &shape)?))
            })
            .collect()
    }

    /// The network's configuration. Setting it changes the training settings for later
    /// training (`net.config = net.config.with_train(lr=1e-4)` to fine-tune; Adam's moments
    /// carry on, and the checkpoint keeps them); its layers and output coding must be the
    /// network's (ConfigError otherwise).
    #[getter]
    fn config(slf: &Bound<'_, Self>) -> PyResult<PyNetworkConfig> {
        Ok(PyNetworkConfig {
            inner: shared(slf, "Network")?.inner.config.clone(),
        })
    }
    #[setter(config)]
    fn set_config(slf: &Bound<'_, Self>, config: PyNetworkConfig) -> PyResult<()> {
        exclusive(slf, "Network")?
            .inner
            .set_config(&config.inner)
            .py_err()
    }
    /// Training epochs run so far by this package (over every `train` call and resume; an
    /// imported network starts at 0).
    #[getter]
    fn epoch(slf: &Bound<'_, Self>) -> PyResult<u64> {
        Ok(shared(slf, "Network")?.inner.epoch)
    }
    /// The lengths of the sequences its posterior A was trained on, when some were shorter than
    /// the data's steps (`train(lengths=...)`); None otherwise.
    #[getter]
    fn trained_lengths(slf: &Bound<'_, Self>) -> PyResult<Option<Vec<usize>>> {
        let this = shared(slf, "Network")?;
        Ok(this
            .inner
            .posterior
            .as_ref()
            .and_then(|p| p.lengths.clone()))
    }
    /// Where its weights came from when not from `Network(config, seed)`: for a network
    /// imported by `from_libpvrnn` (and its checkpoints), a line naming the authors'
    /// checkpoint directory ("imported from the authors' library (LibPvrnn) checkpoint DIR").
    #[getter]
    fn provenance(slf: &Bound<'_, Self>) -> PyResult<Option<String>> {
        Ok(shared(slf, "Network")?.inner.provenance.clone())
    }
    /// The seed of its initial weights and training noise.
    #[getter]
    fn seed(slf: &Bound<'_, Self>) -> PyResult<u64> {
        Ok(shared(slf, "Network")?.inner.seed)
    }
    /// Weights and biases.
    #[getter]
    fn n_params(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(shared(slf, "Network")?.inner.arch.n_params)
    }

    /// Never raises (a debugger or a log line may ask while the network trains).
    fn __repr__(slf: &Bound<'_, Self>) -> String {
        match slf.try_borrow() {
            Ok(net) => {
                let net = &net.inner;
                format!(
                    "Network(d={:?}, z={:?}, epoch={}, seed={})",
                    net.config.layers.d, net.config.layers.z, net.epoch, net.seed
                )
            }
            Err(_) => format!("Network({BUSY})"),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNetworkConfig>()?;
    m.add_class::<PyNetwork>()?;
    Ok(())
}

/// A training run's outcome for Python: its learning curve, or the exception (divergence, a
/// callback's, Ctrl-C, a checkpoint that could not be written) with the epochs that did run as
/// its `curve`.
fn training_outcome<'py>(
    py: Python<'py>,
    result: crate::error::Result<Vec<EpochLog>>,
    seen: &[EpochLog],
    interrupted: Option<PyErr>,
    (n_layers, epoch): (usize, u64),
) -> PyResult<Bound<'py, PyDict>> {
    let curve = match result {
        Ok(curve) => curve,
        Err(e @ Error::Diverged { .. }) => {
            let err = to_py(e);
            err.value(py)
                .setattr("curve", curve_dict(py, seen, n_layers)?)?;
            return Err(err);
        }
        Err(Error::Io { path, source }) if !seen.is_empty() => {
            // a checkpoint that could not be written: the run stops, its state and curve stay
            let why = format!(
                "{source} (writing the checkpoint at epoch {epoch}; the Network keeps its trained state: save it elsewhere)"
            );
            let err = to_py(Error::io(path, std::io::Error::new(source.kind(), why)));
            let curve = curve_dict(py, seen, n_layers)?;
            err.value(py).setattr("curve", &curve)?;
            // what stopped that epoch too (Ctrl-C, the callback's error) comes first
            return Err(match interrupted {
                Some(first) => {
                    first.value(py).setattr("curve", &curve)?;
                    first.set_context(py, Some(err));
                    first
                }
                None => err,
            });
        }
        Err(e) => return Err(to_py(e)),
    };
    let out = curve_dict(py, &curve, n_layers)?;
    if let Some(err) = interrupted {
        if err.is_instance_of::<PyKeyboardInterrupt>(py) {
            eprintln!(
                "tglean_rs: training stopped at epoch {epoch} (Ctrl-C); the trained state is kept"
            );
        }
        err.value(py).setattr("curve", &out)?;
        return Err(err);
    }
    Ok(out)
}
