//! The project's own checkpoint: one safetensors file holding the weights (named per tensor),
//! the trained posterior A per layer as (sequences, steps, z), the Adam state, and metadata
//! (format version, package version, config as TOML, seed, epoch). Written atomically.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::atomic::write_atomic;
use crate::config::NetworkConfig;
use crate::error::{Error, Result};
use crate::pvrnn::adam::Adam;
use crate::pvrnn::data::to_time_major;
use crate::pvrnn::network::{Network, TrainState, TrainedLatent};

/// The value of the `format` metadata key.
pub const FORMAT: &str = "tglean_rs-checkpoint";
/// Version of the layout below.
pub const FORMAT_VERSION: &str = "1";

fn bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn floats(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Serialises a network to checkpoint bytes (with its optimiser state when it has one).
pub fn to_bytes(net: &Network) -> Result<Vec<u8>> {
    to_bytes_with(net, true)
}

/// Serialises a network; `optimizer = false` leaves the Adam state out (a smaller file for
/// shipping or planning; training resumes from it with fresh moments).
pub fn to_bytes_with(net: &Network, optimizer: bool) -> Result<Vec<u8>> {
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, range, shape) in net.arch.tensors() {
        owned.push((name, shape, bytes(&net.weights[range])));
    }
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), FORMAT.to_string());
    meta.insert("format_version".to_string(), FORMAT_VERSION.to_string());
    meta.insert("package_version".to_string(), crate::VERSION.to_string());
    meta.insert("config".to_string(), net.config.to_toml());
    meta.insert("seed".to_string(), net.seed.to_string());
    meta.insert("epoch".to_string(), net.epoch.to_string());
    if let Some(p) = &net.posterior {
        meta.insert("posterior_sequences".to_string(), p.n_seq.to_string());
        meta.insert("posterior_steps".to_string(), p.steps.to_string());
        for l in 0..net.arch.n_layers() {
            let (mu, sg) = net.latent_arrays(l)?;
            let shape = vec![p.n_seq, p.steps, net.arch.layers[l].z];
            owned.push((format!("layer{}.A_mu", l + 1), shape.clone(), bytes(&mu)));
            owned.push((format!("layer{}.A_sigma", l + 1), shape, bytes(&sg)));
        }
    }
    if let Some(ts) = net.train_state.as_ref().filter(|_| optimizer) {
        meta.insert("adam_weights_t".to_string(), ts.adam_w.t.to_string());
        meta.insert("adam_latent_t".to_string(), ts.adam_a.t.to_string());
        for (name, v) in [
            ("adam.weights.m", &ts.adam_w.m),
            ("adam.weights.v", &ts.adam_w.v),
            ("adam.latent.m", &ts.adam_a.m),
            ("adam.latent.v", &ts.adam_a.v),
        ] {
            owned.push((name.to_string(), vec![v.len()], bytes(v)));
        }
    }
    let views: Vec<(String, TensorView)> = owned
        .iter()
        .map(|(n, s, b)| {
            Ok((
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).map_err(st_err)?,
            ))
        })
        .collect::<Result<_>>()?;
    safetensors::serialize(views, Some(meta)).map_err(st_err)
}

fn st_err(e: safetensors::SafeTensorError) -> Error {
    Error::InvalidArgument(format!("safetensors: {e}"))
}

/// Writes a checkpoint atomically (the previous file survives a crash mid-save).
pub fn save(net: &Network, path: &Path) -> Result<()> {
    write_atomic(path, &to_bytes(net)?)
}

/// [`save`] with or without the optimiser state.
pub fn save_with(net: &Network, path: &Path, optimizer: bool) -> Result<()> {
    write_atomic(path, &to_bytes_with(net, optimizer)?)
}

/// Reads a checkpoint written by [`save`].
pub fn load(path: &Path) -> Result<Network> {
    let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(&data).map_err(|e| match e {
        Error::Format { reason, .. } | Error::Config(reason) => Error::format(path, reason),
        other => other,
    })
}

fn bad(reason: impl Into<String>) -> Error {
    Error::format("<bytes>", reason)
}

/// Parses checkpoint bytes.
pub fn from_bytes(data: &[u8]) -> Result<Network> {
    let (_, header) =
        SafeTensors::read_metadata(data).map_err(|e| bad(format!("not a checkpoint ({e})")))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let get = |k: &str| {
        meta.get(k)
            .ok_or_else(|| bad(format!("metadata key {k} missing")))
    };
    if get("format")? != FORMAT {
        return Err(bad("not a tglean_rs checkpoint (format key)"));
    }
    if get("format_version")? != FORMAT_VERSION {
        return Err(bad(format!(
            "unsupported format_version {}",
            get("format_version")?
        )));
    }
    let num = |k: &str| -> Result<u64> {
        get(k)?
            .parse()
            .map_err(|_| bad(format!("metadata {k} is not a number")))
    };
    let config = NetworkConfig::from_toml_str(get("config")?)?;
    let st = SafeTensors::deserialize(data).map_err(|e| bad(e.to_string()))?;
    let tensor = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
        let t = st
            .tensor(name)
            .map_err(|_| bad(format!("tensor {name} missing")))?;
        if t.dtype() != Dtype::F32 || t.shape() != shape {
            return Err(bad(format!(
                "tensor {name}: {:?} {:?}, expected F32 {shape:?}",
                t.dtype(),
                t.shape()
            )));
        }
        Ok(floats(t.data()))
    };
    let mut net = Network::new(config, num("seed")?)?;
    net.epoch = num("epoch")?;
    for (name, range, shape) in net.arch.tensors() {
        let v = tensor(&name, &shape)?;
        net.weights[range].copy_from_slice(&v);
    }
    crate::error::check_finite("checkpoint weights", &net.weights)?;
    if meta.contains_key("posterior_sequences") {
        let (n_seq, steps) = (
            num("posterior_sequences")? as usize,
            num("posterior_steps")? as usize,
        );
        let rows = n_seq * steps;
        let mut a = vec![0.0f32; net.arch.latent_len(rows)];
        for l in 0..net.arch.n_layers() {
            let z = net.arch.layers[l].z;
            let (rm, rs) = net.arch.latent_slots(rows, l);
            let mu = tensor(&format!("layer{}.A_mu", l + 1), &[n_seq, steps, z])?;
            let sg = tensor(&format!("layer{}.A_sigma", l + 1), &[n_seq, steps, z])?;
            a[rm].copy_from_slice(&to_time_major(&mu, steps, n_seq, z));
            a[rs].copy_from_slice(&to_time_major(&sg, steps, n_seq, z));
        }
        net.posterior = Some(TrainedLatent { n_seq, steps, a });
    }
    if meta.contains_key("adam_weights_t") {
        let nw = net.arch.n_params;
        let na = net.posterior.as_ref().map_or(0, |p| p.a.len());
        net.train_state = Some(TrainState {
            adam_w: Adam {
                m: tensor("adam.weights.m", &[nw])?,
                v: tensor("adam.weights.v", &[nw])?,
                t: num("adam_weights_t")?,
            },
            adam_a: Adam {
                m: tensor("adam.latent.m", &[na])?,
                v: tensor("adam.latent.v", &[na])?,
                t: num("adam_latent_t")?,
            },
        });
    }
    Ok(net)
}
