//! Configuration: network sizes, meta-priors, softmax coding and training settings, read from TOML
//! with serde. Unknown keys and invalid values are errors naming the key.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{show, Error, Result};

/// The PV-RNN's layers, bottom (next to the output) first (paper Sec. 3.1, eq. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayersConfig {
    /// Deterministic units per layer (bottom first).
    pub d: Vec<usize>,
    /// Stochastic units per layer.
    pub z: Vec<usize>,
    /// MTRNN time constants per layer (>= 1).
    pub tau: Vec<f64>,
    /// Meta-prior w per layer (weight of the KL term, eq. 8).
    pub w: Vec<f64>,
    /// Weight of the first step's KL (against N(0, 1)) in every layer.
    #[serde(default = "default_w1")]
    pub w1: f64,
}

/// The softmax quantisation of the raw output (eq. 7; spec/model.md "Softmax quantisation").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Raw dimensions of the output (and of the data).
    pub dims: usize,
    /// Softmax bins per raw dimension.
    #[serde(default = "default_bins")]
    pub bins: usize,
    /// Lower end of the raw range.
    #[serde(default = "default_raw_min")]
    pub raw_min: f64,
    /// Upper end of the raw range.
    #[serde(default = "default_raw_max")]
    pub raw_max: f64,
    /// Width of the target bumps (divides the squared distance directly).
    #[serde(default = "default_sigma")]
    pub sigma: f64,
}

/// Training settings (Adam, eq. 8 minimised once per epoch over all sequences).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    #[serde(default = "default_lr")]
    pub lr: f64,
    #[serde(default = "default_beta1")]
    pub beta1: f64,
    #[serde(default = "default_beta2")]
    pub beta2: f64,
    #[serde(default = "default_adam_eps")]
    pub adam_eps: f64,
    /// Epochs to train when none are given to the call.
    #[serde(default = "default_epochs")]
    pub epochs: u64,
    /// Write a checkpoint every this many epochs (0: never).
    #[serde(default)]
    pub save_every: u64,
}

/// A whole network configuration: what a TOML file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    pub layers: LayersConfig,
    pub output: OutputConfig,
    #[serde(default)]
    pub train: TrainConfig,
}

fn default_w1() -> f64 {
    1.0
}
fn default_bins() -> usize {
    10
}
fn default_raw_min() -> f64 {
    -1.25
}
fn default_raw_max() -> f64 {
    1.25
}
fn default_sigma() -> f64 {
    0.05
}
fn default_lr() -> f64 {
    0.001
}
fn default_beta1() -> f64 {
    0.9
}
fn default_beta2() -> f64 {
    0.999
}
fn default_adam_eps() -> f64 {
    1e-4
}
fn default_epochs() -> u64 {
    100_000
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            lr: default_lr(),
            beta1: default_beta1(),
            beta2: default_beta2(),
            adam_eps: default_adam_eps(),
            epochs: default_epochs(),
            save_every: 0,
        }
    }
}

/// The most weights and biases a network may have: 2^26 (with Adam's moments, gradients and
/// padded copies about 2 GiB). Larger sizes are refused rather than left to abort the process
/// when an allocation fails.
pub const MAX_PARAMS: usize = 1 << 26;

/// The largest meta-prior (w, w1): the KL terms are weighed and summed in f32, and a weight
/// near f32's limit turns a KL of order 1 into inf.
const MAX_WEIGHT: f64 = 1e30;

/// The largest Adam step (lr times its bound) training accepts (see `validate_train`).
const MAX_STEP: f64 = 1e6;

/// `v` is finite once rounded to the f32 the network computes in.
fn f32_finite(v: f64) -> bool {
    (v as f32).is_finite()
}

impl NetworkConfig {
    /// The paper's Experiment 1 network (Table 1): d 60/40/20, z 6/4/2, tau 2/4/8,
    /// w 1e-4/5e-4/1e-3, w1 1, 5 raw dims x 10 bins on [-1.25, 1.25], sigma 0.05.
    pub fn experiment1() -> Self {
        NetworkConfig {
            layers: LayersConfig {
                d: vec![60, 40, 20],
                z: vec![6, 4, 2],
                tau: vec![2.0, 4.0, 8.0],
                w: vec![1e-4, 5e-4, 1e-3],
                w1: 1.0,
            },
            output: OutputConfig {
                dims: 5,
                bins: 10,
                raw_min: -1.25,
                raw_max: 1.25,
                sigma: 0.05,
            },
            train: TrainConfig::default(),
        }
    }

    /// The paper's Experiment 2 network: Experiment 1's sizes, tau 2/10/20, 20 raw dims.
    pub fn experiment2() -> Self {
        let mut c = Self::experiment1();
        c.layers.tau = vec![2.0, 10.0, 20.0];
        c.output.dims = 20;
        c
    }

    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: NetworkConfig = toml::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text).map_err(|e| match e {
            Error::Config(msg) => Error::Config(format!("{}: {msg}", path.display())),
            other => other,
        })
    }

    /// Serialises to TOML (the form stored in checkpoints and results files).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("NetworkConfig always serialises")
    }

    /// Number of layers.
    pub fn n_layers(&self) -> usize {
        self.layers.d.len()
    }

    /// Softmax units of the output (dims x bins).
    pub fn n_units(&self) -> usize {
        self.output.dims * self.output.bins
    }

    /// The weights and biases these sizes make (in f64, so that no size overflows).
    fn params_estimate(&self) -> f64 {
        let (d, z) = (&self.layers.d, &self.layers.z);
        let layer = |i: usize| {
            let (n, k) = (d[i] as f64, z[i] as f64);
            let above = d.get(i + 1).map_or(0.0, |&a| a as f64);
            n * (n + k + above + 1.0) + 2.0 * k * (n + 1.0)
        };
        let units = self.output.dims as f64 * self.output.bins as f64;
        (0..d.len()).map(layer).sum::<f64>() + units * (d[0] as f64 + 1.0)
    }

    /// This config with `train` as its `[train]` settings, checked.
    pub fn with_train(&self, train: TrainConfig) -> Result<NetworkConfig> {
        let config = NetworkConfig {
            train,
            ..self.clone()
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every value, naming the offending key.
    pub fn validate(&self) -> Result<()> {
        self.validate_layers()?;
        let params = self.params_estimate();
        if params > MAX_PARAMS as f64 {
            return Err(Error::Config(format!(
                "layers.d / layers.z / output.dims x bins make {params:.3e} parameters; the \
                 limit is {MAX_PARAMS} (the Experiment 1 network has 13,674)"
            )));
        }
        self.validate_output()?;
        self.validate_train()
    }

    /// The `[layers]` table: one entry per layer in every list, sizes >= 1, tau >= 1, w >= 0.
    fn validate_layers(&self) -> Result<()> {
        let l = &self.layers;
        let n = l.d.len();
        if n == 0 {
            return Err(Error::Config(
                "layers.d must list at least one layer".into(),
            ));
        }
        for (key, len) in [
            ("layers.z", l.z.len()),
            ("layers.tau", l.tau.len()),
            ("layers.w", l.w.len()),
        ] {
            if len != n {
                return Err(Error::Config(format!(
                    "{key} has {len} entries but layers.d has {n} (one per layer, bottom first)"
                )));
            }
        }
        if let Some(i) = l.d.iter().position(|&v| v == 0) {
            return Err(Error::Config(format!("layers.d[{i}] must be >= 1")));
        }
        if let Some(i) = l.z.iter().position(|&v| v == 0) {
            return Err(Error::Config(format!("layers.z[{i}] must be >= 1")));
        }
        if let Some(i) = l.tau.iter().position(|&v| !(v >= 1.0 && f32_finite(v))) {
            return Err(Error::Config(format!(
                "layers.tau[{i}] = {} must be >= 1 and finite in f32 (< 3.4e38)",
                show(l.tau[i])
            )));
        }
        // The KL terms are weighed and summed in f32: a weight near f32's limit makes them inf
        if let Some(i) = l.w.iter().position(|&v| !(0.0..=MAX_WEIGHT).contains(&v)) {
            return Err(Error::Config(format!(
                "layers.w[{i}] = {} must be in [0, {MAX_WEIGHT:e}] (the KL terms are summed in f32)",
                show(l.w[i])
            )));
        }
        if !(0.0..=MAX_WEIGHT).contains(&l.w1) {
            return Err(Error::Config(format!(
                "layers.w1 = {} must be in [0, {MAX_WEIGHT:e}] (the KL terms are summed in f32)",
                show(l.w1)
            )));
        }
        Ok(())
    }

    /// The `[output]` table: dims, bins, the raw range and a sigma the encoding can represent.
    fn validate_output(&self) -> Result<()> {
        let o = &self.output;
        if o.dims == 0 {
            return Err(Error::Config("output.dims must be >= 1".into()));
        }
        if o.bins < 2 {
            return Err(Error::Config(format!(
                "output.bins = {} must be >= 2",
                o.bins
            )));
        }
        // Decoded values reach raw_min + n (raw_max - raw_min) for n in -0.1..1.1 (the bins'
        // references) and are returned as f32: that whole range must be finite there
        let span = o.raw_max - o.raw_min;
        let (lo, hi) = (o.raw_min - 0.1 * span, o.raw_max + 0.1 * span);
        if !(o.raw_min < o.raw_max && f32_finite(lo) && f32_finite(hi)) {
            return Err(Error::Config(format!(
                "output.raw_min = {} must be below output.raw_max = {}, and the decodable range (0.1 of the span beyond each) finite in f32 (within 3.4e38)",
                show(o.raw_min),
                show(o.raw_max)
            )));
        }
        // The bins' references span 1.2 (-0.1..1.1), so a value halfway between two bins has
        // (0.6 / (bins - 1))^2 / sigma in the encoding's exponent for the nearer: beyond ~745
        // exp underflows to 0 and the block is 0 / 0 (sigma 5e-6 for 10 bins: exponent 889,
        // NaN from the first epoch; 7e-6: 635, fine). The bound keeps the exponent <= 720.
        let sigma_min = (0.6 / (o.bins - 1) as f64).powi(2) / 720.0;
        if !(o.sigma > sigma_min && f32_finite(o.sigma)) {
            return Err(Error::Config(format!(
                "output.sigma = {} must be finite and above {sigma_min:.3e} for {} bins (a value between two bins would encode as 0 / 0)",
                o.sigma, o.bins
            )));
        }
        Ok(())
    }

    /// The `[train]` table: Adam's settings.
    fn validate_train(&self) -> Result<()> {
        let t = &self.train;
        for (key, v) in [("train.beta1", t.beta1), ("train.beta2", t.beta2)] {
            // Adam runs in f32: a beta within 2^-25 of 1 rounds to 1 there and its moment
            // never moves (beta2: every step divides by adam_eps alone)
            if !((0.0..1.0).contains(&v) && (v as f32) < 1.0) {
                return Err(Error::Config(format!(
                    "{key} = {v} must be in [0, 1), and below 1 in f32 (at most 1 - 2^-24)"
                )));
            }
        }
        // Adam moves a weight by at most lr x max(1, (1 - beta1) / sqrt(1 - beta2)) an epoch
        // (Kingma & Ba, sec. 2.1); past MAX_STEP the f32 weights could overflow to inf in one
        // update, which no later check could undo (the loss and gradient are checked before it)
        let step = t.lr * f64::max(1.0, (1.0 - t.beta1) / (1.0 - t.beta2).sqrt());
        if !(t.lr > 0.0 && step <= MAX_STEP) {
            return Err(Error::Config(format!(
                "train.lr = {} must be > 0, and Adam's largest step with it (lr x max(1, (1 - beta1) / sqrt(1 - beta2)) = {step:.3e}) at most {MAX_STEP:e}",
                show(t.lr)
            )));
        }
        if !(t.adam_eps > 0.0 && f32_finite(t.adam_eps)) {
            return Err(Error::Config(format!(
                "train.adam_eps = {} must be > 0 and finite in f32 (< 3.4e38)",
                show(t.adam_eps)
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
impl NetworkConfig {
    /// A two-layer Experiment 1 variant for unit tests: d and z per layer (bottom first), tau
    /// 2 / 4, meta-prior `w` in both layers.
    pub(crate) fn two_layers(d: [usize; 2], z: [usize; 2], w: f64) -> Self {
        let mut cfg = NetworkConfig::experiment1();
        cfg.layers.d = d.to_vec();
        cfg.layers.z = z.to_vec();
        cfg.layers.tau = vec![2.0, 4.0];
        cfg.layers.w = vec![w, w];
        cfg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oversized_networks_are_refused_before_any_allocation() {
        for c in [
            NetworkConfig::experiment1(),
            NetworkConfig::two_layers([6, 4], [2, 3], 0.1),
        ] {
            let arch = crate::pvrnn::Arch::new(&c);
            assert_eq!(c.params_estimate(), arch.n_params as f64);
        }
        let mut big = NetworkConfig::experiment1();
        big.layers.d[0] = 100_000_000;
        let err = big.validate().unwrap_err().to_string();
        assert!(err.contains("parameters; the limit is 67108864"), "{err}");
        big.layers.d[0] = 5000; // 5000^2 + ... = 2.6e7: allowed
        assert!(big.validate().is_ok());
    }

    #[test]
    fn experiment1_round_trips_through_toml() {
        let c = NetworkConfig::experiment1();
        let back = NetworkConfig::from_toml_str(&c.to_toml()).unwrap();
        assert_eq!(c, back);
    }

    #[test]
    fn unknown_key_is_named() {
        let mut text = NetworkConfig::experiment1().to_toml();
        text = text.replace("[output]", "[output]\nbinz = 3");
        let err = NetworkConfig::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("binz"), "{err}");
    }

    #[test]
    fn invalid_value_is_named() {
        let mut c = NetworkConfig::experiment1();
        c.layers.tau[1] = 0.5;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("layers.tau[1]"), "{err}");
        let mut c = NetworkConfig::experiment1();
        c.layers.w.pop();
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("layers.w"), "{err}");
    }

    /// Values finite in f64 but not in the f32 the network computes in passed, then failed
    /// later under another name (w = 1e300 as "a lower train.lr may help"), or not at all:
    /// lr = 1e39 left every weight NaN after an epoch that returned normally.
    #[test]
    fn values_past_f32_are_named_where_they_are_set() {
        let refused = |edit: &dyn Fn(&mut NetworkConfig), key: &str| {
            let mut c = NetworkConfig::experiment1();
            edit(&mut c);
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(key), "{key}: {err}");
        };
        refused(&|c| c.layers.w[2] = 1e300, "layers.w[2] = 1e300");
        refused(&|c| c.layers.w1 = 1e31, "layers.w1");
        refused(&|c| c.layers.tau[0] = 1e39, "layers.tau[0]");
        refused(&|c| c.output.raw_max = 1e39, "output.raw_min");
        refused(&|c| c.output.raw_min = -1e300, "output.raw_min");
        refused(&|c| c.output.sigma = 1e39, "output.sigma");
        refused(&|c| c.train.lr = 1e39, "train.lr = 1e39");
        refused(&|c| c.train.lr = 3.3e38, "train.lr");
        refused(
            &|c| c.train.adam_eps = 1e39,
            "train.adam_eps = 1e39 must be > 0 and finite in f32",
        );
        refused(&|c| c.train.beta2 = 1.0 - 1e-9, "train.beta2");
        // raw_max finite in f32 but the decodable range past it not
        refused(
            &|c| {
                c.output.raw_min = 1e38;
                c.output.raw_max = 3.3e38;
            },
            "decodable range",
        );
        // the step bound: lr x (1 - beta1) / sqrt(1 - beta2) = 1e5 x 316 with beta2 near 1
        refused(
            &|c| {
                c.train.lr = 1e5;
                c.train.beta2 = 1.0 - 1e-7;
            },
            "largest step",
        );
        let mut c = NetworkConfig::experiment1();
        c.train.lr = 1e5; // a step of 3.2e5 at the default betas: allowed, if unwise
        c.layers.w = vec![1e30, 0.0, 1.0];
        c.output.raw_max = 1e30;
        c.validate().unwrap();
    }
}
