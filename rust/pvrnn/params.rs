//! The network's architecture and its parameters, stored in one flat vector (so that Adam and the
//! checkpoint see one array) with named slices per tensor (spec/model.md "Parameters").

use std::ops::Range;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::real::Real;
use crate::config::NetworkConfig;

/// Sizes and constants of one layer.
#[derive(Debug, Clone)]
pub struct LayerArch {
    /// Deterministic units.
    pub d: usize,
    /// Stochastic units.
    pub z: usize,
    /// Time constant (eq. 3).
    pub tau: f64,
    /// Meta-prior of steps after the first.
    pub w: f64,
    /// Units of the layer above (0 in the top layer).
    pub d_above: usize,
}

/// Where each tensor of one layer lives in the flat parameter vector.
#[derive(Debug, Clone)]
pub struct LayerSlots {
    /// W_dd (d x d): d_{t-1} -> h.
    pub w_dd: Range<usize>,
    /// W_zd (d x z): z_t -> h.
    pub w_zd: Range<usize>,
    /// W_top (d x d_above): d^{l+1}_t -> h (empty in the top layer).
    pub w_top: Range<usize>,
    /// b_h (d).
    pub b_h: Range<usize>,
    /// W_mu (z x d), b_mu (z): prior mean (eq. 4).
    pub w_mu: Range<usize>,
    pub b_mu: Range<usize>,
    /// W_sigma (z x d), b_sigma (z): prior log-sigma (eq. 4).
    pub w_sigma: Range<usize>,
    pub b_sigma: Range<usize>,
}

/// The whole architecture: layers bottom first, the output layer, and the parameter layout.
#[derive(Debug, Clone)]
pub struct Arch {
    pub layers: Vec<LayerArch>,
    pub slots: Vec<LayerSlots>,
    /// Output weights (units x d_bottom) and bias (eq. 6).
    pub w_out: Range<usize>,
    pub b_out: Range<usize>,
    /// Raw output dims and bins per dim (eq. 7).
    pub dims: usize,
    pub bins: usize,
    /// Weight of the first step's KL.
    pub w1: f64,
    /// Length of the flat parameter vector.
    pub n_params: usize,
}

impl Arch {
    pub fn new(cfg: &NetworkConfig) -> Self {
        let n = cfg.n_layers();
        let l = &cfg.layers;
        let layers: Vec<LayerArch> = (0..n)
            .map(|i| LayerArch {
                d: l.d[i],
                z: l.z[i],
                tau: l.tau[i],
                w: l.w[i],
                d_above: if i + 1 < n { l.d[i + 1] } else { 0 },
            })
            .collect();
        let mut off = 0;
        let mut take = |len: usize| {
            let r = off..off + len;
            off += len;
            r
        };
        let slots = layers
            .iter()
            .map(|la| LayerSlots {
                w_dd: take(la.d * la.d),
                w_zd: take(la.d * la.z),
                w_top: take(la.d * la.d_above),
                b_h: take(la.d),
                w_mu: take(la.z * la.d),
                b_mu: take(la.z),
                w_sigma: take(la.z * la.d),
                b_sigma: take(la.z),
            })
            .collect();
        let units = cfg.n_units();
        let w_out = take(units * l.d[0]);
        let b_out = take(units);
        Arch {
            layers,
            slots,
            w_out,
            b_out,
            dims: cfg.output.dims,
            bins: cfg.output.bins,
            w1: l.w1,
            n_params: off,
        }
    }

    /// Softmax units of the output.
    pub fn units(&self) -> usize {
        self.dims * self.bins
    }

    /// Number of layers.
    pub fn n_layers(&self) -> usize {
        self.layers.len()
    }

    /// Named tensors: (name, slice range, shape). Layer names count from 1 (bottom).
    pub fn tensors(&self) -> Vec<(String, Range<usize>, Vec<usize>)> {
        let mut out = Vec::new();
        for (i, (la, s)) in self.layers.iter().zip(&self.slots).enumerate() {
            let p = format!("layer{}", i + 1);
            out.push((format!("{p}.W_dd"), s.w_dd.clone(), vec![la.d, la.d]));
            out.push((format!("{p}.W_zd"), s.w_zd.clone(), vec![la.d, la.z]));
            if la.d_above > 0 {
                out.push((
                    format!("{p}.W_top"),
                    s.w_top.clone(),
                    vec![la.d, la.d_above],
                ));
            }
            out.push((format!("{p}.b_h"), s.b_h.clone(), vec![la.d]));
            out.push((format!("{p}.W_mu"), s.w_mu.clone(), vec![la.z, la.d]));
            out.push((format!("{p}.b_mu"), s.b_mu.clone(), vec![la.z]));
            out.push((format!("{p}.W_sigma"), s.w_sigma.clone(), vec![la.z, la.d]));
            out.push((format!("{p}.b_sigma"), s.b_sigma.clone(), vec![la.z]));
        }
        let d0 = self.layers[0].d;
        out.push(("out.W".into(), self.w_out.clone(), vec![self.units(), d0]));
        out.push(("out.b".into(), self.b_out.clone(), vec![self.units()]));
        out
    }

    /// Glorot-normal weights N(0, 2 / (fan_in + fan_out)), zero biases (spec/model.md).
    pub fn init_weights<F: Real>(&self, seed: u64) -> Vec<F> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = vec![F::zero(); self.n_params];
        for (name, range, shape) in self.tensors() {
            if shape.len() != 2 || name.ends_with(".b") {
                continue;
            }
            let sd = (2.0 / (shape[0] + shape[1]) as f64).sqrt();
            for v in &mut p[range] {
                let e: f64 = StandardNormal.sample(&mut rng);
                *v = F::c(sd * e);
            }
        }
        p
    }

    /// Writes every weight matrix transposed into `wt` (same layout, each (r x c) tensor stored
    /// as (c x r)); biases are copied. The forward pass applies layers through these.
    ///
    /// Except the prior of each layer: its region (W_mu, b_mu, W_sigma, b_sigma) holds instead
    /// [W_mu^T | W_sigma^T] (d x 2z) and then [b_mu | b_sigma] (2z), see [`Arch::prior_slots_t`],
    /// so the forward pass computes both halves of eq. 4 in one product (two narrow products of
    /// n = z ran at a third of the kernel's rate). Each output is computed as before.
    pub fn transpose_weights<F: Real>(&self, w: &[F], wt: &mut [F]) {
        for (_, range, shape) in self.tensors() {
            if shape.len() == 2 {
                super::kernels::transpose(shape[0], shape[1], &w[range.clone()], &mut wt[range]);
            } else {
                wt[range.clone()].copy_from_slice(&w[range]);
            }
        }
        for l in 0..self.n_layers() {
            let (la, s) = (&self.layers[l], &self.slots[l]);
            let (z, d) = (la.z, la.d);
            let (wp, bp) = self.prior_slots_t(l);
            for i in 0..d {
                for j in 0..z {
                    wt[wp.start + i * 2 * z + j] = w[s.w_mu.start + j * d + i];
                    wt[wp.start + i * 2 * z + z + j] = w[s.w_sigma.start + j * d + i];
                }
            }
            wt[bp.start..bp.start + z].copy_from_slice(&w[s.b_mu.clone()]);
            wt[bp.start + z..bp.end].copy_from_slice(&w[s.b_sigma.clone()]);
        }
    }

    /// In the transposed weights of [`Arch::transpose_weights`]: the ranges of layer `l`'s
    /// merged prior matrix [W_mu^T | W_sigma^T] (d x 2z, row-major) and bias [b_mu | b_sigma].
    /// They fill the prior's region of the parameter layout (W_mu, b_mu, W_sigma, b_sigma).
    pub fn prior_slots_t(&self, l: usize) -> (Range<usize>, Range<usize>) {
        let (la, s) = (&self.layers[l], &self.slots[l]);
        debug_assert_eq!(s.b_sigma.end - s.w_mu.start, 2 * la.z * (la.d + 1));
        let w = s.w_mu.start..s.w_mu.start + 2 * la.z * la.d;
        (w.clone(), w.end..w.end + 2 * la.z)
    }

    /// Length of the flat posterior vector (A_mu and A_sigma of every layer) for `rows` rows.
    pub fn latent_len(&self, rows: usize) -> usize {
        self.layers.iter().map(|l| 2 * l.z * rows).sum()
    }

    /// (A_mu range, A_sigma range) of layer `l` in a flat posterior vector of `rows` rows.
    /// Each is time-major: index (t * batch + b) * z + j, rows = steps * batch.
    pub fn latent_slots(&self, rows: usize, l: usize) -> (Range<usize>, Range<usize>) {
        let off: usize = self.layers[..l].iter().map(|x| 2 * x.z * rows).sum();
        let n = self.layers[l].z * rows;
        (off..off + n, off + n..off + 2 * n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_dense_and_sized() {
        let a = Arch::new(&NetworkConfig::experiment1());
        let total: usize = a.tensors().iter().map(|(_, r, _)| r.len()).sum();
        assert_eq!(total, a.n_params);
        // bottom: 60*60 + 60*6 + 60*40 + 60 + 2*(6*60 + 6)
        assert_eq!(a.slots[0].b_sigma.end, 3600 + 360 + 2400 + 60 + 2 * 366);
        assert_eq!(a.latent_len(70 * 27), 2 * 12 * 70 * 27);
    }
}
