//! Import of checkpoints written by the authors' library, LibPvrnn (format: spec/model.md
//! "Checkpoints of the reference"): `layer1/` (bottom) .. `layerL/`, `smLayer/`, `metadata.toml`.
//! The time constants and meta-priors are not stored there; they come from the given config.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::config::NetworkConfig;
use crate::error::{Error, Result};
use crate::pvrnn::data::to_time_major;
use crate::pvrnn::network::{Network, TrainedLatent};
use crate::pvrnn::Tape;

/// Reads one float32 .npy array from any reader; returns (shape, values in C order). An array
/// stored in Fortran order (numpy writes a transposed view so) is reordered, not taken as is.
fn read_npy<R: Read>(reader: R, path: &Path, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
    let bad = |e: std::io::Error| Error::format(path, format!("{name}: {e}"));
    let npy = npyz::NpyFile::new(reader).map_err(bad)?;
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let fortran = npy.order() == npyz::Order::Fortran;
    let values = npy.into_vec::<f32>().map_err(bad)?;
    Ok(match fortran {
        true => (shape.clone(), fortran_to_c(&values, &shape)),
        false => (shape, values),
    })
}

/// The values of an array stored in Fortran (column-major) order, in C (row-major) order.
fn fortran_to_c(values: &[f32], shape: &[usize]) -> Vec<f32> {
    let mut out = vec![0.0; values.len()];
    let mut index = vec![0usize; shape.len()];
    for v in out.iter_mut() {
        // the Fortran offset of the C-order index: the first axis has stride 1
        let (mut at, mut stride) = (0, 1);
        for (&i, &n) in index.iter().zip(shape) {
            at += i * stride;
            stride *= n;
        }
        *v = values[at];
        for axis in (0..shape.len()).rev() {
            index[axis] += 1;
            if index[axis] < shape[axis] {
                break;
            }
            index[axis] = 0;
        }
    }
    out
}

/// An .npz archive (stored, uncompressed zip, as LibPvrnn and `numpy.savez` write it).
struct Npz {
    path: std::path::PathBuf,
    zip: zip::ZipArchive<File>,
}

impl Npz {
    fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let zip = zip::ZipArchive::new(file).map_err(|e| Error::format(path, e.to_string()))?;
        Ok(Npz {
            path: path.to_path_buf(),
            zip,
        })
    }

    fn has(&self, name: &str) -> bool {
        self.zip.index_for_name(&format!("{name}.npy")).is_some()
    }

    /// The array `name` with the expected shape.
    fn array(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let path = self.path.clone();
        let entry = self
            .zip
            .by_name(&format!("{name}.npy"))
            .map_err(|e| Error::format(&path, format!("array {name}: {e}")))?;
        let (got, values) = read_npy(entry, &path, name)?;
        if got != shape {
            return Err(Error::format(
                &path,
                format!("array {name} has shape {got:?}, the config needs {shape:?}"),
            ));
        }
        Ok(values)
    }
}

/// The `[data]` block of metadata.toml (the sizes of the training data).
#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
struct DataBlock {
    n_seq: usize,
    seq_len: usize,
    raw_dim: usize,
    raw_min: f64,
    raw_max: f64,
}

/// The `[save]` block of metadata.toml: how the weight matrices are laid out.
#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
struct SaveBlock {
    row_major_w: Option<bool>,
}

#[derive(Debug, serde::Deserialize)]
struct Metadata {
    data: DataBlock,
    save: Option<SaveBlock>,
}

/// Reads `metadata.toml` from the checkpoint directory or, as the authors' runs lay it out,
/// from its parent; returns its `[data]` block and the file read.
fn read_metadata(dir: &Path) -> Result<(DataBlock, PathBuf)> {
    let mut path = dir.join("metadata.toml");
    if !path.exists() {
        if let Some(parent) = dir
            .parent()
            .map(|p| p.join("metadata.toml"))
            .filter(|p| p.exists())
        {
            path = parent;
        }
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let m: Metadata = toml::from_str(&text).map_err(|e| Error::format(&path, e.to_string()))?;
    if m.save.and_then(|s| s.row_major_w) == Some(false) {
        // spec/model.md defines the layout of rowMajorW = true only
        return Err(Error::format(
            &path,
            "[save] rowMajorW = false: only checkpoints saved with rowMajorW = true (h-input = W @ x) can be read",
        ));
    }
    if m.data.n_seq == 0 || m.data.seq_len == 0 {
        return Err(Error::format(
            &path,
            format!(
                "[data] nSeq = {}, seqLen = {}: a trained checkpoint has at least one sequence of one step",
                m.data.n_seq, m.data.seq_len
            ),
        ));
    }
    Ok((m.data, path))
}

/// The directory holding `layer1/`: `dir`, or its `parameters/` (the authors' run directory:
/// metadata.toml beside `parameters/`); an error when `dir` is a file or missing.
fn checkpoint_dir(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        let (kind, why) = match dir.exists() {
            true => (
                std::io::ErrorKind::NotADirectory,
                "a file, not a checkpoint directory (a .tgl file loads with Network.load)",
            ),
            false => (
                std::io::ErrorKind::NotFound,
                "checkpoint directory not found",
            ),
        };
        return Err(Error::io(dir, std::io::Error::new(kind, why)));
    }
    let params = dir.join("parameters");
    Ok(
        match !dir.join("layer1").exists() && params.join("layer1").is_dir() {
            true => params,
            false => dir.to_path_buf(),
        },
    )
}

/// Loads a LibPvrnn checkpoint directory into a [`Network`] with the given config. `dir` may
/// also be the run directory that holds it as `parameters/`.
pub fn load(dir: &Path, config: NetworkConfig) -> Result<Network> {
    let dir = checkpoint_dir(dir)?;
    let dir = dir.as_path();
    let not_one = || {
        Error::format(
            dir,
            "not a checkpoint directory of the authors' library (no layer1/, nor parameters/layer1/)",
        )
    };
    let has_layers = dir.join("layer1").is_dir();
    let (meta, meta_path) = match read_metadata(dir) {
        Err(Error::Io { .. }) if !has_layers => return Err(not_one()),
        meta => meta?,
    };
    let o = &config.output;
    if meta.raw_dim != o.dims || meta.raw_min != o.raw_min || meta.raw_max != o.raw_max {
        return Err(Error::Config(format!(
            "the checkpoint's data block (rawDim {}, rawMin {}, rawMax {}) disagrees with output.dims {}, \
             output.raw_min {}, output.raw_max {}",
            meta.raw_dim, meta.raw_min, meta.raw_max, o.dims, o.raw_min, o.raw_max
        )));
    }
    let mut net = Network::new(config, 0)?;
    let (n_seq, steps) = (meta.n_seq, meta.seq_len);
    // a posterior no training tape could hold is refused before it is allocated
    let what = format!("nSeq x seqLen = {n_seq} x {steps}");
    Tape::<f32>::check_size(&net.arch, steps, n_seq, &what)
        .map_err(|e| Error::format(&meta_path, e.to_string()))?;
    if !has_layers {
        return Err(not_one());
    }
    let rows = n_seq * steps;
    let mut latent = vec![0.0f32; net.arch.latent_len(rows)];
    for l in 0..net.arch.n_layers() {
        load_layer(
            &mut net,
            &dir.join(format!("layer{}", l + 1)),
            l,
            (n_seq, steps),
            &mut latent,
        )?;
    }
    let extra = dir.join(format!("layer{}", net.arch.n_layers() + 1));
    if extra.exists() {
        return Err(Error::format(
            &extra,
            "the checkpoint has more layers than the config",
        ));
    }
    load_output_layer(&mut net, &dir.join("smLayer"))?;
    let damaged = |e: Error| Error::format(dir, e.to_string());
    crate::error::check_finite("checkpoint weights", &net.weights).map_err(damaged)?;
    crate::error::check_finite("checkpoint posterior A", &latent).map_err(damaged)?;
    net.posterior = Some(TrainedLatent {
        n_seq,
        steps,
        lengths: None,
        a: latent,
    });
    net.provenance = Some(provenance(dir));
    Ok(net)
}

/// What an imported network records of its origin: the directory, absolute where it resolves.
fn provenance(dir: &Path) -> String {
    let at = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    format!(
        "imported from the authors' library (LibPvrnn) checkpoint {}",
        at.display()
    )
}

/// Layer `l`'s weights and biases (`W.npz`, `B.npz`) into `net`, and its posterior A (`A.npz`,
/// one `AMu_k` / `ASigma_k` per sequence) into `latent`, time-major.
fn load_layer(
    net: &mut Network,
    ldir: &Path,
    l: usize,
    (n_seq, steps): (usize, usize),
    latent: &mut [f32],
) -> Result<()> {
    let rows = n_seq * steps;
    let (la, s) = (net.arch.layers[l].clone(), net.arch.slots[l].clone());
    let mut w = Npz::open(&ldir.join("W.npz"))?;
    let mut b = Npz::open(&ldir.join("B.npz"))?;
    let mut put =
        |range: std::ops::Range<usize>, v: Vec<f32>| net.weights[range].copy_from_slice(&v);
    put(s.w_dd, w.array("Wdh", &[la.d, la.d])?);
    put(s.w_zd, w.array("Wzh", &[la.d, la.z])?);
    if la.d_above > 0 {
        put(s.w_top, w.array("Whdh", &[la.d, la.d_above])?);
    } else if w.has("Whdh") {
        return Err(Error::format(
            ldir.join("W.npz"),
            "Whdh present in the top layer: the config has too few layers",
        ));
    }
    put(s.w_mu, w.array("Wdmp", &[la.z, la.d])?);
    put(s.w_sigma, w.array("Wdsp", &[la.z, la.d])?);
    put(s.b_h, b.array("Bh", &[la.d])?);
    put(s.b_mu, b.array("Bmp", &[la.z])?);
    put(s.b_sigma, b.array("Bsp", &[la.z])?);
    let mut a = Npz::open(&ldir.join("A.npz"))?;
    let (mut mu, mut sg) = (
        Vec::with_capacity(rows * la.z),
        Vec::with_capacity(rows * la.z),
    );
    for seq in 0..n_seq {
        mu.extend(a.array(&format!("AMu_{seq}"), &[steps, la.z])?);
        sg.extend(a.array(&format!("ASigma_{seq}"), &[steps, la.z])?);
    }
    if a.has(&format!("AMu_{n_seq}")) {
        return Err(Error::format(
            ldir.join("A.npz"),
            format!(
                "holds more sequences than metadata.toml's nSeq = {n_seq} (AMu_{n_seq} is there)"
            ),
        ));
    }
    let (rm, rs) = net.arch.latent_slots(rows, l);
    latent[rm].copy_from_slice(&to_time_major(&mu, steps, n_seq, la.z));
    latent[rs].copy_from_slice(&to_time_major(&sg, steps, n_seq, la.z));
    Ok(())
}

/// The softmax output layer (`smLayer/W.npy`, `b.npy`) into `net`.
fn load_output_layer(net: &mut Network, sm: &Path) -> Result<()> {
    let units = net.arch.units();
    let d0 = net.arch.layers[0].d;
    let wp = sm.join("W.npy");
    let bp = sm.join("b.npy");
    let (ws, wv) = read_npy(File::open(&wp).map_err(|e| Error::io(&wp, e))?, &wp, "W")?;
    let (bs, bv) = read_npy(File::open(&bp).map_err(|e| Error::io(&bp, e))?, &bp, "b")?;
    if ws != [units, d0] || bs != [units] {
        return Err(Error::format(
            sm,
            format!(
                "output layer shapes {ws:?}, {bs:?}; the config needs [{units}, {d0}], [{units}]"
            ),
        ));
    }
    net.weights[net.arch.w_out.clone()].copy_from_slice(&wv);
    net.weights[net.arch.b_out.clone()].copy_from_slice(&bv);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fortran_order_is_reordered_to_c_order() {
        // a 2 x 3 x 4 array with value 100 i + 10 j + k, stored with the first axis fastest
        let shape = [2, 3, 4];
        let mut fortran = Vec::new();
        for k in 0..4 {
            for j in 0..3 {
                for i in 0..2 {
                    fortran.push((100 * i + 10 * j + k) as f32);
                }
            }
        }
        let c = fortran_to_c(&fortran, &shape);
        let want: Vec<f32> = (0..2)
            .flat_map(|i| {
                (0..3).flat_map(move |j| (0..4).map(move |k| (100 * i + 10 * j + k) as f32))
            })
            .collect();
        assert_eq!(c, want);
        assert_eq!(fortran_to_c(&[1.0, 2.0], &[2]), [1.0, 2.0]);
    }
}
