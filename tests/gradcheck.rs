//! Finite-difference checks (f64, fixed noise) of the free energy's hand-written gradient with
//! respect to every parameter group of every layer and to A_mu, A_sigma (spec/model.md).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::objective::neg_entropy;
use tglean_rs::pvrnn::{backward, energy, forward_posterior, Arch, Objective, Tape};

struct Case {
    arch: Arch,
    w: Vec<f64>,
    latent: Vec<f64>,
    tape: Tape<f64>,
    targets: Vec<f64>,
    mask: Vec<f64>,
    ylogy: Vec<f64>,
    /// Per row KL weight (the rows after a sequence's end: 0), when the case has one.
    row_weight: Option<Vec<f64>>,
    rec_scale: f64,
    kl_scale: f64,
}

impl Case {
    fn new(cfg: &NetworkConfig, steps: usize, batch: usize, initial: bool, seed: u64) -> Self {
        let arch = Arch::new(cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Random biases too (init makes them zero, which would hide bias-gradient bugs).
        let mut w: Vec<f64> = arch.init_weights(seed);
        for v in &mut w {
            *v += 0.1 * (rng.random::<f64>() - 0.5);
        }
        let rows = steps * batch;
        let latent: Vec<f64> = (0..arch.latent_len(rows))
            .map(|_| 0.8 * (rng.random::<f64>() - 0.5))
            .collect();
        let mut tape = Tape::new(&arch, steps, batch);
        tape.initial = initial;
        tape.fill_noise(&mut rng, 1.0);
        if !initial {
            for (lt, la) in tape.layers.iter_mut().zip(&arch.layers) {
                for i in 0..batch * la.d {
                    lt.h[i] = rng.random::<f64>() - 0.5;
                    lt.d[i] = lt.h[i].tanh();
                }
            }
        }
        let units = arch.units();
        let mut targets = vec![0.0; rows * units];
        for blk in targets.chunks_exact_mut(arch.bins) {
            let s: f64 = blk
                .iter_mut()
                .map(|v| {
                    *v = rng.random::<f64>() + 1e-3;
                    *v
                })
                .sum();
            blk.iter_mut().for_each(|v| *v /= s);
        }
        let mask = (0..rows * arch.dims)
            .map(|_| if rng.random::<f64>() < 0.7 { 1.0 } else { 0.0 })
            .collect();
        let ylogy = neg_entropy(arch.bins, &targets);
        Case {
            arch,
            w,
            latent,
            tape,
            targets,
            mask,
            ylogy,
            row_weight: None,
            rec_scale: 0.37,
            kl_scale: 0.9,
        }
    }

    fn f(&mut self, w: &[f64], latent: &[f64]) -> f64 {
        let mut wt = vec![0.0; w.len()];
        self.arch.transpose_weights(w, &mut wt);
        forward_posterior(&self.arch, &wt, latent, &mut self.tape);
        let obj = Objective {
            targets: &self.targets,
            mask: &self.mask,
            ylogy: &self.ylogy,
            row_weight: self.row_weight.as_deref(),
            rec_scale: self.rec_scale,
            kl_scale: self.kl_scale,
        };
        energy(&self.arch, &self.tape, &obj).total
    }

    fn grads(&mut self) -> (Vec<f64>, Vec<f64>) {
        let (w, latent) = (self.w.clone(), self.latent.clone());
        self.f(&w, &latent);
        let obj = Objective {
            targets: &self.targets,
            mask: &self.mask,
            ylogy: &self.ylogy,
            row_weight: self.row_weight.as_deref(),
            rec_scale: self.rec_scale,
            kl_scale: self.kl_scale,
        };
        let mut gl = vec![0.0; latent.len()];
        let mut gw = vec![0.0; w.len()];
        backward(
            &self.arch,
            &w,
            &mut self.tape,
            &obj,
            &mut gl,
            Some(&mut gw),
            None,
        );
        (gw, gl)
    }
}

/// Relative error of an analytic gradient against the central difference, with the scale of the
/// whole group as the floor of the denominator (entries that are exactly zero compare absolutely).
fn rel_err(a: f64, n: f64, floor: f64) -> f64 {
    (a - n).abs() / a.abs().max(n.abs()).max(floor)
}

fn check(case: &mut Case, max_per_group: usize, tol: f64) {
    let (gw, gl) = case.grads();
    let h = 1e-3;
    let mut groups: Vec<(String, std::ops::Range<usize>, bool)> = case
        .arch
        .tensors()
        .into_iter()
        .map(|(n, r, _)| (n, r, true))
        .collect();
    let rows = case.tape.rows();
    for l in 0..case.arch.n_layers() {
        let (m, s) = case.arch.latent_slots(rows, l);
        groups.push((format!("layer{}.A_mu", l + 1), m, false));
        groups.push((format!("layer{}.A_sigma", l + 1), s, false));
    }
    for (name, range, is_w) in groups {
        let g = if is_w { &gw } else { &gl };
        let gmax = g[range.clone()].iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(gmax > 0.0, "{name}: gradient is identically zero");
        let stride = (range.len() / max_per_group).max(1);
        let mut worst = 0.0f64;
        for i in range.clone().step_by(stride) {
            // Fourth-order central difference: truncation O(h^4), rounding O(eps / h).
            let mut at = |delta: f64| {
                let (mut wp, mut lp) = (case.w.clone(), case.latent.clone());
                if is_w {
                    wp[i] += delta
                } else {
                    lp[i] += delta
                }
                case.f(&wp, &lp)
            };
            let num = (8.0 * (at(h) - at(-h)) - (at(2.0 * h) - at(-2.0 * h))) / (12.0 * h);
            worst = worst.max(rel_err(g[i], num, 1e-3 * gmax));
        }
        eprintln!("{name:16} max rel err {worst:.2e} (|g|max {gmax:.2e})");
        assert!(
            worst <= tol,
            "{name}: max relative error {worst:.3e} > {tol:e}"
        );
    }
}

fn small_cfg() -> NetworkConfig {
    let mut c = NetworkConfig::experiment1();
    c.layers.d = vec![7, 5, 4];
    c.layers.z = vec![3, 2, 2];
    c.layers.tau = vec![1.5, 3.0, 6.0];
    c.layers.w = vec![0.3, 0.5, 0.8];
    c.layers.w1 = 0.7;
    c.output.dims = 3;
    c.output.bins = 4;
    c
}

#[test]
fn small_three_layer_network_initial_window() {
    let mut case = Case::new(&small_cfg(), 6, 3, true, 1);
    check(&mut case, usize::MAX, 1e-6);
}

#[test]
fn small_three_layer_network_sliding_window_start_state() {
    let mut case = Case::new(&small_cfg(), 5, 2, false, 2);
    check(&mut case, usize::MAX, 1e-6);
}

#[test]
fn experiment1_sizes() {
    let mut case = Case::new(&NetworkConfig::experiment1(), 8, 2, true, 3);
    check(&mut case, 40, 1e-6);
}

/// Sequences of different lengths (rows after a sequence's end: mask 0 and KL weight 0): the
/// gradient is checked as above, and the rows past each end neither change F nor get gradient.
#[test]
fn sequences_of_different_lengths() {
    let (steps, batch) = (6, 3);
    let lengths = [6, 4, 2];
    let mut case = Case::new(&small_cfg(), steps, batch, true, 4);
    let ended = |r: usize| r / batch >= lengths[r % batch];
    let dims = case.arch.dims;
    for r in (0..steps * batch).filter(|&r| ended(r)) {
        case.mask[r * dims..(r + 1) * dims].fill(0.0);
    }
    case.row_weight = Some(
        (0..steps * batch)
            .map(|r| if ended(r) { 0.0 } else { 1.0 })
            .collect(),
    );
    check(&mut case, usize::MAX, 1e-6);
    let (_, gl) = case.grads();
    let (w, latent) = (case.w.clone(), case.latent.clone());
    let f0 = case.f(&w, &latent);
    let rows = steps * batch;
    for l in 0..case.arch.n_layers() {
        let z = case.arch.layers[l].z;
        let (m, s) = case.arch.latent_slots(rows, l);
        for slot in [m, s] {
            for r in (0..rows).filter(|&r| ended(r)) {
                for i in slot.start + r * z..slot.start + (r + 1) * z {
                    assert_eq!(gl[i], 0.0, "layer {l} row {r}: gradient past the end");
                    let mut lp = latent.clone();
                    lp[i] += 0.5;
                    assert_eq!(case.f(&w, &lp), f0, "layer {l} row {r}: F depends on it");
                }
            }
        }
    }
}
