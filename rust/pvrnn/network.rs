//! A network: its configuration, weights, the trained posterior of its training sequences and,
//! while it trains, the optimiser state. This is what a checkpoint holds.

use super::adam::{Adam, AdamConfig};
use super::params::Arch;
use super::softmax::Coding;
use crate::config::NetworkConfig;
use crate::error::{Error, Result};

/// The posterior adaptive variables A of the training sequences (eq. 5).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedLatent {
    pub n_seq: usize,
    pub steps: usize,
    /// The sequences' lengths when some were shorter than `steps` (the rows after an end are
    /// padding); `None`: all of length `steps`.
    pub lengths: Option<Vec<usize>>,
    /// Flat latent vector, time-major rows (t * n_seq + s), see [`Arch::latent_slots`].
    pub a: Vec<f32>,
}

/// Optimiser state of a network in training: Adam over the weights and over A.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainState {
    pub adam_w: Adam<f32>,
    pub adam_a: Adam<f32>,
}

/// A PV-RNN with everything needed to use it, train it further, and save it.
#[derive(Debug, Clone)]
pub struct Network {
    pub config: NetworkConfig,
    pub arch: Arch,
    pub coding: Coding,
    /// Flat weights, layout [`Arch::tensors`].
    pub weights: Vec<f32>,
    pub posterior: Option<TrainedLatent>,
    pub train_state: Option<TrainState>,
    /// The seed of initialisation and of the training noise.
    pub seed: u64,
    /// Epochs trained so far by this package (an imported network starts at 0).
    pub epoch: u64,
    /// Where the weights came from when not from [`Network::new`]: an imported checkpoint of
    /// the authors' library names its directory. Kept through training and checkpoints.
    pub provenance: Option<String>,
}

impl Network {
    /// A freshly initialised network (Glorot-normal weights, zero biases; spec/model.md).
    pub fn new(config: NetworkConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let arch = Arch::new(&config);
        let coding = Coding::new(&config.output);
        let weights = arch.init_weights(seed);
        Ok(Network {
            config,
            arch,
            coding,
            weights,
            posterior: None,
            train_state: None,
            seed,
            epoch: 0,
            provenance: None,
        })
    }

    /// Takes `config`'s training settings (`[train]`: Adam's, the default epochs, the
    /// checkpoint period) for later training, e.g. a lower lr to fine-tune; Adam's moments
    /// carry on. Its layers and output coding must be the network's.
    pub fn set_config(&mut self, config: &NetworkConfig) -> Result<()> {
        if config.layers != self.config.layers || config.output != self.config.output {
            return Err(Error::Config(
                "only the [train] settings of a network's config can change: its [layers] and \
                 [output] are the network's"
                    .into(),
            ));
        }
        self.config = self.config.with_train(config.train.clone())?;
        Ok(())
    }

    /// Adam settings of the config's training section.
    pub fn adam_config(&self) -> AdamConfig {
        let t = &self.config.train;
        AdamConfig {
            lr: t.lr,
            beta1: t.beta1,
            beta2: t.beta2,
            eps: t.adam_eps,
        }
    }

    /// The trained posterior or an error saying there is none.
    pub fn trained_posterior(&self) -> Result<&TrainedLatent> {
        self.posterior.as_ref().ok_or_else(|| {
            Error::InvalidArgument(
                "this network has no trained posterior (A): train it or load a trained checkpoint"
                    .into(),
            )
        })
    }

    /// A of layer `l` as (n_seq, steps, z) arrays (A_mu, A_sigma), sequence-major.
    pub fn latent_arrays(&self, l: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        let p = self.trained_posterior()?;
        let (rm, rs) = self.arch.latent_slots(p.steps * p.n_seq, l);
        let z = self.arch.layers[l].z;
        Ok((
            super::data::to_batch_major(&p.a[rm], p.steps, p.n_seq, z),
            super::data::to_batch_major(&p.a[rs], p.steps, p.n_seq, z),
        ))
    }
}
