//! The project's own checkpoint: one safetensors file holding the weights (named per tensor),
//! the trained posterior A per layer as (sequences, steps, z), the Adam state, and metadata
//! (format version, package version, config as TOML, seed, epoch, and a CRC-32 of all of it:
//! a damaged file is an error, not a network with other weights). Written atomically.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::atomic::write_atomic;
use crate::config::NetworkConfig;
use crate::error::{Error, Result};
use crate::pvrnn::adam::Adam;
use crate::pvrnn::data::to_time_major;
use crate::pvrnn::network::{Network, TrainState, TrainedLatent};
use crate::pvrnn::Tape;

/// The value of the `format` metadata key.
pub const FORMAT: &str = "tglean_rs-checkpoint";
/// Version of the layout below.
pub const FORMAT_VERSION: &str = "1";
/// The version of a checkpoint whose posterior was trained on sequences of several lengths
/// (`posterior_lengths`): builds that read only version 1 refuse it instead of resuming
/// without the lengths (and learning the padding).
pub const FORMAT_VERSION_RAGGED: &str = "2";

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
    to_bytes_with(net, true, true)
}

/// Serialises a network; `optimizer = false` leaves the Adam state out (a smaller file for
/// shipping or planning; training resumes from it with fresh moments), `posterior = false`
/// the trained A too (weights and config only: enough to plan and infer, not to resume).
pub fn to_bytes_with(net: &Network, optimizer: bool, posterior: bool) -> Result<Vec<u8>> {
    // what load would refuse is never written
    crate::error::check_finite("the weights to save", &net.weights)?;
    if let Some(p) = net.posterior.as_ref().filter(|_| posterior) {
        crate::error::check_finite("the posterior A to save", &p.a)?;
    }
    if let Some(ts) = net.train_state.as_ref().filter(|_| optimizer && posterior) {
        check_moments(ts)?;
    }
    serialize(net, optimizer, posterior)
}

/// [`to_bytes_with`] without its checks.
fn serialize(net: &Network, optimizer: bool, posterior: bool) -> Result<Vec<u8>> {
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, range, shape) in net.arch.tensors() {
        owned.push((name, shape, bytes(&net.weights[range])));
    }
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), FORMAT.to_string());
    let ragged = posterior && net.posterior.as_ref().is_some_and(|p| p.lengths.is_some());
    let version = if ragged {
        FORMAT_VERSION_RAGGED
    } else {
        FORMAT_VERSION
    };
    meta.insert("format_version".to_string(), version.to_string());
    meta.insert("package_version".to_string(), crate::VERSION.to_string());
    meta.insert("package_build".to_string(), crate::BUILD.to_string());
    meta.insert("config".to_string(), net.config.to_toml());
    meta.insert("seed".to_string(), net.seed.to_string());
    meta.insert("epoch".to_string(), net.epoch.to_string());
    if let Some(p) = &net.provenance {
        meta.insert("provenance".to_string(), p.clone());
    }
    if let Some(p) = net.posterior.as_ref().filter(|_| posterior) {
        meta.insert("posterior_sequences".to_string(), p.n_seq.to_string());
        meta.insert("posterior_steps".to_string(), p.steps.to_string());
        if let Some(l) = &p.lengths {
            let list: Vec<String> = l.iter().map(|n| n.to_string()).collect();
            meta.insert("posterior_lengths".to_string(), list.join(","));
        }
        for l in 0..net.arch.n_layers() {
            let (mu, sg) = net.latent_arrays(l)?;
            let shape = vec![p.n_seq, p.steps, net.arch.layers[l].z];
            owned.push((format!("layer{}.A_mu", l + 1), shape.clone(), bytes(&mu)));
            owned.push((format!("layer{}.A_sigma", l + 1), shape, bytes(&sg)));
        }
    }
    // Adam's latent moments belong to the A they train: without A, no optimiser state.
    if let Some(ts) = net.train_state.as_ref().filter(|_| optimizer && posterior) {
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
    let crc = checksum(
        &meta,
        owned
            .iter()
            .map(|(n, sh, b)| (n.as_str(), sh.as_slice(), b.as_slice())),
    );
    meta.insert(CRC_KEY.to_string(), crc);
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

/// The metadata key of the checksum.
const CRC_KEY: &str = "crc32";

/// CRC-32 over the metadata (but the checksum) and every tensor's name, shape and bytes, each
/// in name order, so that it does not depend on how the file lays them out.
fn checksum<'a>(
    meta: &HashMap<String, String>,
    tensors: impl Iterator<Item = (&'a str, &'a [usize], &'a [u8])>,
) -> String {
    let mut h = crc32fast::Hasher::new();
    let mut keys: Vec<_> = meta.keys().filter(|k| *k != CRC_KEY).collect();
    keys.sort();
    for k in keys {
        h.update(k.as_bytes());
        h.update(&[0]);
        h.update(meta[k].as_bytes());
        h.update(&[0]);
    }
    let mut ts: Vec<_> = tensors.collect();
    ts.sort_by_key(|t| t.0);
    for (name, shape, data) in ts {
        h.update(name.as_bytes());
        for d in shape {
            h.update(&(*d as u64).to_le_bytes());
        }
        h.update(data);
    }
    format!("{:08x}", h.finalize())
}

fn st_err(e: safetensors::SafeTensorError) -> Error {
    Error::InvalidArgument(format!("safetensors: {e}"))
}

/// Writes a checkpoint atomically (the previous file survives a crash mid-save).
pub fn save(net: &Network, path: &Path) -> Result<()> {
    write_atomic(path, &to_bytes(net)?)
}

/// [`save`] with or without the optimiser state and the trained A ([`to_bytes_with`]).
pub fn save_with(net: &Network, path: &Path, optimizer: bool, posterior: bool) -> Result<()> {
    write_atomic(path, &to_bytes_with(net, optimizer, posterior)?)
}

/// Reads a checkpoint written by [`save`].
pub fn load(path: &Path) -> Result<Network> {
    if path.is_dir() {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "a directory, not a checkpoint file (a directory of the authors' library loads with from_libpvrnn)",
            ),
        ));
    }
    let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(&data).map_err(|e| match e {
        Error::Format { reason, .. } | Error::Config(reason) => Error::format(path, reason),
        // a NaN weight in a file without a crc32 (an old or hand-made one): the file is damaged
        e @ Error::NonFinite { .. } => Error::format(path, e.to_string()),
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
    check_format(&meta)?;
    let r = Reader {
        meta,
        st: SafeTensors::deserialize(data).map_err(|e| bad(e.to_string()))?,
    };
    r.check_crc()?;
    let config = NetworkConfig::from_toml_str(r.get("config")?)?;
    let mut net = Network::new(config, r.num("seed")?)?;
    net.epoch = r.num("epoch")?;
    net.provenance = r.meta.get("provenance").cloned();
    for (name, range, shape) in net.arch.tensors() {
        let v = r.tensor(&name, &shape)?;
        net.weights[range].copy_from_slice(&v);
    }
    crate::error::check_finite("checkpoint weights", &net.weights)?;
    if r.meta.contains_key("posterior_sequences") {
        let p = r.posterior(&net)?;
        crate::error::check_finite("checkpoint posterior A", &p.a)?;
        net.posterior = Some(p);
    }
    if r.meta.contains_key("adam_weights_t") {
        let ts = r.train_state(&net)?;
        check_moments(&ts)?;
        net.train_state = Some(ts);
    }
    Ok(net)
}

/// Adam's moments as training can leave them: the first finite, the second >= 0 (+inf, from a
/// squared gradient past f32's range, only freezes its parameter; NaN or a negative one would
/// give the next step a NaN, reported as training diverging).
fn check_moments(ts: &TrainState) -> Result<()> {
    for (name, adam) in [("weights", &ts.adam_w), ("latent", &ts.adam_a)] {
        crate::error::check_finite(&format!("checkpoint adam.{name}.m"), &adam.m)?;
        if let Some(i) = adam.v.iter().position(|&v| v.is_nan() || v < 0.0) {
            return Err(bad(format!(
                "adam.{name}.v[{i}] = {} must be >= 0 (a second moment)",
                adam.v[i]
            )));
        }
    }
    Ok(())
}

fn meta_get<'m>(meta: &'m HashMap<String, String>, k: &str) -> Result<&'m str> {
    meta.get(k)
        .map(String::as_str)
        .ok_or_else(|| bad(format!("metadata key {k} missing")))
}

/// The format keys, checked before the tensors are read.
fn check_format(meta: &HashMap<String, String>) -> Result<()> {
    if meta_get(meta, "format")? != FORMAT {
        return Err(bad("not a tglean_rs checkpoint (format key)"));
    }
    let version = meta_get(meta, "format_version")?;
    if version != FORMAT_VERSION && version != FORMAT_VERSION_RAGGED {
        return Err(bad(format!("unsupported format_version {version}")));
    }
    Ok(())
}

/// A checkpoint's metadata and tensors, read with errors that name what is wrong.
struct Reader<'a> {
    meta: HashMap<String, String>,
    st: SafeTensors<'a>,
}

impl Reader<'_> {
    fn get(&self, k: &str) -> Result<&str> {
        meta_get(&self.meta, k)
    }

    fn num(&self, k: &str) -> Result<u64> {
        self.get(k)?
            .parse()
            .map_err(|_| bad(format!("metadata {k} is not a number")))
    }

    /// An F32 tensor of exactly `shape`.
    fn tensor(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let t = self
            .st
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
    }

    /// The recorded checksum, where there is one, against the file's metadata and tensors.
    fn check_crc(&self) -> Result<()> {
        let Some(want) = self.meta.get(CRC_KEY) else {
            return Ok(());
        };
        let tensors = self.st.tensors();
        let got = checksum(
            &self.meta,
            tensors
                .iter()
                .map(|(n, t)| (n.as_str(), t.shape(), t.data())),
        );
        if &got != want {
            return Err(bad(format!(
                "damaged: its checksum is {got}, the file records {want}"
            )));
        }
        Ok(())
    }

    /// The trained posterior A (stored sequence-major, held time-major).
    fn posterior(&self, net: &Network) -> Result<TrainedLatent> {
        let (n_seq, steps) = (
            self.num("posterior_sequences")? as usize,
            self.num("posterior_steps")? as usize,
        );
        // a posterior no training tape could hold is refused before it is allocated
        let what = format!("its posterior of {n_seq} x {steps} steps");
        Tape::<f32>::check_size(&net.arch, steps, n_seq, &what).map_err(|e| bad(e.to_string()))?;
        let rows = n_seq * steps;
        let mut a = vec![0.0f32; net.arch.latent_len(rows)];
        for l in 0..net.arch.n_layers() {
            let z = net.arch.layers[l].z;
            let (rm, rs) = net.arch.latent_slots(rows, l);
            let mu = self.tensor(&format!("layer{}.A_mu", l + 1), &[n_seq, steps, z])?;
            let sg = self.tensor(&format!("layer{}.A_sigma", l + 1), &[n_seq, steps, z])?;
            a[rm].copy_from_slice(&to_time_major(&mu, steps, n_seq, z));
            a[rs].copy_from_slice(&to_time_major(&sg, steps, n_seq, z));
        }
        let lengths = self.lengths(n_seq, steps)?;
        Ok(TrainedLatent {
            n_seq,
            steps,
            lengths,
            a,
        })
    }

    /// The posterior's sequence lengths, when the network trained on sequences of several.
    fn lengths(&self, n_seq: usize, steps: usize) -> Result<Option<Vec<usize>>> {
        let Some(list) = self.meta.get("posterior_lengths") else {
            return Ok(None);
        };
        let l: Vec<usize> = list
            .split(',')
            .map(|v| v.parse().ok().filter(|&n| (1..=steps).contains(&n)))
            .collect::<Option<_>>()
            .filter(|l: &Vec<usize>| l.len() == n_seq)
            .ok_or_else(|| {
                bad(format!(
                    "metadata posterior_lengths {list:?} does not fit {n_seq} x {steps}"
                ))
            })?;
        // all full: as if none were stored (a resume without lengths fits)
        Ok(Some(l).filter(|l| l.iter().any(|&n| n < steps)))
    }

    /// Adam's moments and step counts for the weights and the posterior.
    fn train_state(&self, net: &Network) -> Result<TrainState> {
        let nw = net.arch.n_params;
        let na = net.posterior.as_ref().map_or(0, |p| p.a.len());
        Ok(TrainState {
            adam_w: Adam {
                m: self.tensor("adam.weights.m", &[nw])?,
                v: self.tensor("adam.weights.v", &[nw])?,
                t: self.num("adam_weights_t")?,
            },
            adam_a: Adam {
                m: self.tensor("adam.latent.m", &[na])?,
                v: self.tensor("adam.latent.v", &[na])?,
                t: self.num("adam_latent_t")?,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    fn bytes_of_a_net() -> (Network, Vec<u8>) {
        let net = Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 3).unwrap();
        let b = to_bytes(&net).unwrap();
        (net, b)
    }

    #[test]
    fn provenance_is_kept_and_none_stays_none() {
        let (mut net, b) = bytes_of_a_net();
        assert_eq!(from_bytes(&b).unwrap().provenance, None);
        net.provenance = Some("imported from somewhere".into());
        let back = from_bytes(&to_bytes(&net).unwrap()).unwrap();
        assert_eq!(back.provenance.as_deref(), Some("imported from somewhere"));
    }

    #[test]
    fn a_checkpoint_names_its_version_and_build() {
        let (_, b) = bytes_of_a_net();
        let (_, header) = SafeTensors::read_metadata(&b).unwrap();
        let meta = header.metadata().clone().unwrap();
        assert_eq!(meta["package_version"], crate::VERSION);
        assert_eq!(meta["package_build"], crate::BUILD);
        let commit = crate::BUILD.trim_end_matches("+dirty");
        let hex = commit.len() == 12 && commit.chars().all(|c| c.is_ascii_hexdigit());
        assert!(crate::BUILD == "unknown" || hex, "{}", crate::BUILD);
    }

    #[test]
    fn a_damaged_byte_anywhere_is_an_error() {
        let (net, good) = bytes_of_a_net();
        assert_eq!(from_bytes(&good).unwrap().weights, net.weights);
        // the last byte (tensor data) and a digit of the seed in the header's metadata
        let mut tail = good.clone();
        *tail.last_mut().unwrap() ^= 0x01;
        let err = from_bytes(&tail).unwrap_err().to_string();
        assert!(err.contains("damaged: its checksum is"), "{err}");
        let header_len = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&good[8..8 + header_len]).unwrap();
        let at = 8 + header.find("\"seed\":\"3\"").unwrap() + "\"seed\":\"".len();
        let mut seed = good.clone();
        seed[at] = b'4';
        assert!(from_bytes(&seed)
            .unwrap_err()
            .to_string()
            .contains("damaged"));
    }

    #[test]
    fn a_non_finite_posterior_or_bad_moments_are_refused() {
        let mut net = Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 3).unwrap();
        let n = net.arch.latent_len(2);
        net.posterior = Some(TrainedLatent {
            n_seq: 1,
            steps: 2,
            lengths: None,
            a: vec![0.0; n],
        });
        net.train_state = Some(TrainState {
            adam_w: Adam::new(net.arch.n_params),
            adam_a: Adam::new(n),
        });
        assert!(from_bytes(&to_bytes(&net).unwrap()).is_ok());
        // +inf in v (a squared gradient past f32's range) only freezes its parameter
        let mut inf_v = net.clone();
        inf_v.train_state.as_mut().unwrap().adam_w.v[0] = f32::INFINITY;
        assert!(from_bytes(&to_bytes(&inf_v).unwrap()).is_ok());
        // each refused at load (written unchecked, as a damaged file without a crc could be)
        // and at save, so that no checkpoint written can be refused later
        let mut bad_a = net.clone();
        bad_a.posterior.as_mut().unwrap().a[1] = f32::NAN;
        let mut bad_v = net.clone();
        bad_v.train_state.as_mut().unwrap().adam_a.v[0] = -1.0;
        let mut bad_m = net;
        bad_m.train_state.as_mut().unwrap().adam_w.m[2] = f32::INFINITY;
        for (bad, why) in [
            (bad_a, "posterior A"),
            (bad_v, "adam.latent.v[0] = -1 must be >= 0"),
            (bad_m, "adam.weights.m"),
        ] {
            let err = from_bytes(&serialize(&bad, true, true).unwrap()).unwrap_err();
            assert!(err.to_string().contains(why), "{err}");
            let err = to_bytes(&bad).unwrap_err();
            assert!(err.to_string().contains(why), "{err}");
        }
    }

    #[test]
    fn the_posterior_keeps_its_sequence_lengths() {
        let mut net = Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 3).unwrap();
        let n = net.arch.latent_len(4);
        net.posterior = Some(TrainedLatent {
            n_seq: 2,
            steps: 2,
            lengths: Some(vec![2, 1]),
            a: vec![0.0; n],
        });
        let b = to_bytes(&net).unwrap();
        let (_, header) = SafeTensors::read_metadata(&b).unwrap();
        assert_eq!(header.metadata().as_ref().unwrap()["format_version"], "2");
        let back = from_bytes(&b).unwrap();
        assert_eq!(back.posterior.unwrap().lengths, Some(vec![2, 1]));
        net.posterior.as_mut().unwrap().lengths = Some(vec![2, 2]);
        let full = from_bytes(&to_bytes(&net).unwrap()).unwrap();
        assert_eq!(full.posterior.unwrap().lengths, None);
        for bad in [vec![2, 3], vec![2], vec![0, 1]] {
            net.posterior.as_mut().unwrap().lengths = Some(bad.clone());
            let err = from_bytes(&serialize(&net, true, true).unwrap()).unwrap_err();
            assert!(
                err.to_string().contains("posterior_lengths"),
                "{bad:?}: {err}"
            );
        }
    }

    #[test]
    fn a_checkpoint_without_a_checksum_still_loads() {
        // as written before checksums: the same layout, no crc32 key
        let (net, _) = bytes_of_a_net();
        let mut meta = HashMap::new();
        for (k, v) in [
            ("format", FORMAT.to_string()),
            ("format_version", FORMAT_VERSION.to_string()),
            ("package_version", crate::VERSION.to_string()),
            ("config", net.config.to_toml()),
            ("seed", net.seed.to_string()),
            ("epoch", net.epoch.to_string()),
        ] {
            meta.insert(k.to_string(), v);
        }
        let owned: Vec<_> = net
            .arch
            .tensors()
            .into_iter()
            .map(|(n, r, s)| (n, s, bytes(&net.weights[r])))
            .collect();
        let views: Vec<_> = owned
            .iter()
            .map(|(n, s, b)| {
                (
                    n.clone(),
                    TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
                )
            })
            .collect();
        let old = safetensors::serialize(views, Some(meta)).unwrap();
        assert_eq!(from_bytes(&old).unwrap().weights, net.weights);
    }
}
