//! Generation: regenerate the training sequences from their trained posterior, or free-run from
//! the prior (paper Sec. 3.2, eqs. 3-7). `eps_scale = 0` gives z = mu (exactly reproducible).
//!
//! Generation runs the engine's own f32 forward pass (the one training and planning use).
//! Against the authors' outputs it agrees to their f32 rounding; the largest absolute
//! difference is on the layer-1 prior sigma, whose values reach 36 (see tests/reference.rs).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::data::to_batch_major;
use super::forward::{forward_posterior, forward_prior};
use super::network::Network;
use super::real::Real;
use super::tape::Tape;
use crate::error::{check_finite, Error, Result};

/// One layer's trace, batch-major arrays (batch, steps, n).
#[derive(Debug, Clone)]
pub struct LayerTrace {
    /// d after each step.
    pub d: Vec<f32>,
    pub mu_p: Vec<f32>,
    pub sigma_p: Vec<f32>,
    /// Posterior mean and sigma (posterior generation only; empty in prior generation).
    pub mu_q: Vec<f32>,
    pub sigma_q: Vec<f32>,
    /// KL[q || p] per step, summed over units (zeros in prior generation).
    pub kl: Vec<f32>,
}

/// What a generation returns; batch-major arrays.
#[derive(Debug, Clone)]
pub struct Generation {
    pub batch: usize,
    pub steps: usize,
    /// Decoded raw output (batch, steps, dims).
    pub x: Vec<f32>,
    /// Softmax output (batch, steps, dims * bins).
    pub sm: Vec<f32>,
    pub layers: Vec<LayerTrace>,
}

/// The noise generator of a generation call.
fn rng(seed: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(0x0067_656e);
    r
}

fn check_scale(eps_scale: f64) -> Result<()> {
    if !(eps_scale.is_finite() && eps_scale >= 0.0) {
        return Err(Error::InvalidArgument(format!(
            "eps_scale = {eps_scale} must be finite and >= 0"
        )));
    }
    Ok(())
}

/// Posterior generation of every training sequence with its trained A.
pub fn posterior(net: &Network, eps_scale: f64, seed: u64) -> Result<Generation> {
    check_scale(eps_scale)?;
    let p = net.trained_posterior()?;
    let what = format!("posterior generation of {} x {} steps", p.n_seq, p.steps);
    let mut tape = Tape::<f32>::try_new(&net.arch, p.steps, p.n_seq, &what)?;
    tape.fill_noise(&mut rng(seed), eps_scale);
    forward_posterior(&net.arch, &transposed(net), &p.a, &mut tape);
    finite(collect(net, &tape, true), eps_scale)
}

/// Free generation of `steps` steps from the prior for `batch` independent samples.
pub fn prior(
    net: &Network,
    steps: usize,
    batch: usize,
    eps_scale: f64,
    seed: u64,
) -> Result<Generation> {
    check_scale(eps_scale)?;
    if let Some((name, _)) = [("steps", steps), ("samples", batch)]
        .into_iter()
        .find(|&(_, n)| n == 0)
    {
        return Err(Error::InvalidArgument(format!("{name} = 0 must be >= 1")));
    }
    let what = format!("prior generation of {batch} samples x {steps} steps");
    let mut tape = Tape::<f32>::try_new(&net.arch, steps, batch, &what)?;
    tape.fill_noise(&mut rng(seed), eps_scale);
    forward_prior(&net.arch, &transposed(net), &mut tape);
    finite(collect(net, &tape, false), eps_scale)
}

/// The generation, unless its output overflowed f32 (a huge `eps_scale` makes z infinite).
fn finite(g: Generation, eps_scale: f64) -> Result<Generation> {
    check_finite(
        &format!("the output generated at eps_scale = {eps_scale:?}"),
        &g.x,
    )?;
    Ok(g)
}

fn transposed(net: &Network) -> Vec<f32> {
    let mut wt = vec![0.0; net.arch.n_params];
    net.arch.transpose_weights(&net.weights, &mut wt);
    wt
}

/// Decodes softmax rows (rows x dims*bins) into raw values (rows x dims).
pub fn decode_rows<F: Real>(net: &Network, x: &[F]) -> Vec<f64> {
    decode_rows_with(&net.coding, x)
}

/// [`decode_rows`] with a coding.
pub fn decode_rows_with<F: Real>(coding: &super::softmax::Coding, x: &[F]) -> Vec<f64> {
    let bins = coding.bins;
    let mut block = vec![0.0f64; bins];
    x.chunks_exact(bins)
        .map(|b| {
            for (o, v) in block.iter_mut().zip(b) {
                *o = v.f64();
            }
            coding.decode_block(&block)
        })
        .collect()
}

fn collect(net: &Network, tape: &Tape<f32>, with_q: bool) -> Generation {
    let (steps, batch) = (tape.steps, tape.batch);
    let bm = |v: &[f32], n: usize| to_batch_major(v, steps, batch, n);
    let layers = net
        .arch
        .layers
        .iter()
        .zip(&tape.layers)
        .map(|(la, lt)| LayerTrace {
            d: bm(&lt.d[batch * la.d..], la.d),
            mu_p: bm(&lt.mu_p, la.z),
            sigma_p: bm(&lt.sigma_p, la.z),
            mu_q: if with_q {
                bm(&lt.mu_q, la.z)
            } else {
                Vec::new()
            },
            sigma_q: if with_q {
                bm(&lt.sigma_q, la.z)
            } else {
                Vec::new()
            },
            kl: bm(&lt.kl, 1),
        })
        .collect();
    Generation {
        batch,
        steps,
        x: to_batch_major(&decode_rows(net, &tape.x), steps, batch, net.arch.dims)
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        sm: bm(&tape.x, net.arch.units()),
        layers,
    }
}
