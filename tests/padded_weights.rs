//! Passes over a tape with padded weights (`Tape::use_padded_weights`) give the same bits as
//! over the plain weights: outputs, states and the plan gradient (full and partial passes), in
//! f32 (the planning engine's float), at batch 1 and 3, for layer widths that are and are not
//! multiples of 16.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::objective::neg_entropy;
use tglean_rs::pvrnn::softmax::Coding;
use tglean_rs::pvrnn::{forward_posterior, Arch, Objective, Tape};
use tglean_rs::regress::objective::{plan_grad, PlanObjective, Ttm};

/// Runs one forward pass and the plan gradient (TTM on) from a random start state, with or
/// without the padded weights; returns the tape and dF/dA. `partial`: only the masked blocks
/// (the planner's iterations; dims 1 and 3 are then unobserved).
fn pass(
    cfg: &NetworkConfig,
    batch: usize,
    partial: bool,
    padded: bool,
    seed: u64,
) -> (Tape<f32>, Vec<f32>) {
    let (steps, arch) = (12, Arch::new(cfg));
    let rows = steps * batch;
    let coding = Coding::new(&cfg.output);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w: Vec<f32> = arch
        .init_weights(seed)
        .iter()
        .map(|&v: &f64| (v + 0.2 * (rng.random::<f64>() - 0.5)) as f32)
        .collect();
    let mut wt = vec![0.0; w.len()];
    arch.transpose_weights(&w, &mut wt);
    let latent: Vec<f32> = (0..arch.latent_len(rows))
        .map(|_| rng.random::<f32>() - 0.5)
        .collect();
    let mut tape = Tape::<f32>::new(&arch, steps, batch);
    if padded {
        tape.use_padded_weights(&arch, &w, &wt);
    }
    tape.initial = false;
    tape.fill_noise(&mut rng, 1.0);
    for (lt, la) in tape.layers.iter_mut().zip(&arch.layers) {
        for i in 0..batch * la.d {
            lt.h[i] = rng.random::<f32>() - 0.5;
            lt.d[i] = lt.h[i].tanh();
        }
    }
    let mut targets = vec![0.0f32; rows * arch.units()];
    let mut block = vec![0.0; arch.bins];
    for blk in targets.chunks_exact_mut(arch.bins) {
        coding.encode_value(2.0 * rng.random::<f64>() - 1.0, &mut block);
        blk.iter_mut().zip(&block).for_each(|(t, &b)| *t = b as f32);
    }
    let mask: Vec<f32> = (0..rows * arch.dims)
        .map(|i| match (partial, i % arch.dims) {
            (true, 1 | 3) => 0.0,
            _ => 1.0,
        })
        .collect();
    let marker = arch.dims - 1;
    tape.set_out_spans(&arch, &mask, Some(marker));
    tape.partial = partial;
    let ylogy = neg_entropy(arch.bins, &targets);
    let po = PlanObjective {
        obj: Objective {
            targets: &targets,
            mask: &mask,
            ylogy: &ylogy,
            rec_scale: 1.0,
            kl_scale: 1.0 / steps as f32,
        },
        ttm: Some(Ttm {
            k: 0.1,
            marker_dim: marker,
        }),
    };
    forward_posterior(&arch, &wt, &latent, &mut tape);
    let mut g = vec![0.0; latent.len()];
    let (mut gx, mut p, mut m) = (
        vec![0.0; rows * arch.units()],
        vec![0.0; steps],
        vec![0.0; steps],
    );
    plan_grad(
        &arch, &coding, &w, &mut tape, &po, &mut g, &mut gx, &mut p, &mut m,
    );
    (tape, g)
}

fn same_bits(what: &str, a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.to_bits(), y.to_bits(), "{what}[{i}]: {x} != {y}");
    }
}

fn check(cfg: &NetworkConfig) {
    for (seed, batch, partial) in [(1, 1, false), (2, 1, true), (3, 3, false), (4, 3, true)] {
        let (plain, g_plain) = pass(cfg, batch, partial, false, seed);
        let (padded, g_padded) = pass(cfg, batch, partial, true, seed);
        same_bits("logits", &plain.logits, &padded.logits);
        for (l, (a, b)) in plain.layers.iter().zip(&padded.layers).enumerate() {
            same_bits(&format!("layer {l} d"), &a.d, &b.d);
            same_bits(&format!("layer {l} du"), &a.du, &b.du);
        }
        same_bits("dF/dA", &g_plain, &g_padded);
        assert!(g_plain.iter().any(|&v| v != 0.0));
    }
}

#[test]
fn experiment1_network_same_bits_with_padded_weights() {
    check(&NetworkConfig::experiment1());
}

#[test]
fn odd_layer_widths_same_bits_with_padded_weights() {
    let mut c = NetworkConfig::experiment1();
    // 33 spans three 16-lane lines, 17 two, 16 exactly one, 8 half of one
    c.layers.d = vec![33, 17, 16, 8];
    c.layers.z = vec![3, 2, 2, 1];
    c.layers.tau = vec![2.0, 4.0, 8.0, 16.0];
    c.layers.w = vec![1e-4, 5e-4, 1e-3, 1e-3];
    check(&c);
}
