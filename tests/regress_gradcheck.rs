//! Finite-difference check (f64, fixed noise) of the plan objective's gradient with respect to A:
//! masked targets per raw dim, kappa-scaled complexity, the travel-time cost (eq. 14), initial
//! and slid windows, two samples in one batch. And the planner's partial passes (each run of
//! rows computes only its span of output units, forwards and backwards) give the full pass's
//! gradient to the bit, in f64 here and in f32 on the SIMD kernels this machine runs: batch 1
//! (the lone-row products) and batch 3 (the tiled ones), spans starting at even and odd units.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::objective::neg_entropy;
use tglean_rs::pvrnn::softmax::Coding;
use tglean_rs::pvrnn::{forward_posterior, Arch, Objective, Real, Tape};
use tglean_rs::regress::objective::{plan_grad, plan_loss, PlanObjective, Ttm};

/// The plan objective over `targets` and `mask`: rec_scale 1, kappa 1/steps, and the
/// travel-time cost on the last dim when k > 0.
fn plan_objective<'a, F: Real>(
    arch: &Arch,
    targets: &'a [F],
    mask: &'a [F],
    ylogy: &'a [F],
    steps: usize,
    k: f64,
) -> PlanObjective<'a, F> {
    PlanObjective {
        obj: Objective {
            targets,
            mask,
            ylogy,
            row_weight: None,
            rec_scale: F::one(),
            kl_scale: F::c(1.0 / steps as f64),
        },
        ttm: (k > 0.0).then_some(Ttm {
            k,
            marker_dim: arch.dims - 1,
        }),
    }
}

fn run(cfg: &NetworkConfig, steps: usize, batch: usize, initial: bool, k: f64, seed: u64) -> f64 {
    let arch = Arch::new(cfg);
    let coding = Coding::new(&cfg.output);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w: Vec<f64> = arch.init_weights(seed);
    w.iter_mut()
        .for_each(|v| *v += 0.2 * (rng.random::<f64>() - 0.5));
    let mut wt = vec![0.0; w.len()];
    arch.transpose_weights(&w, &mut wt);
    let rows = steps * batch;
    let latent: Vec<f64> = (0..arch.latent_len(rows))
        .map(|_| rng.random::<f64>() - 0.5)
        .collect();
    let mut tape = Tape::<f64>::new(&arch, steps, batch);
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
    let mut targets = vec![0.0; rows * arch.units()];
    let mut block = vec![0.0; arch.bins];
    for blk in targets.chunks_exact_mut(arch.bins) {
        coding.encode_value(2.0 * rng.random::<f64>() - 1.0, &mut block);
        blk.copy_from_slice(&block);
    }
    // Past rows observe every dim but the marker; future rows only the goal dims. Observed
    // dims carry unequal weights (RegressConfig::dim_weights, a per-dim precision).
    let past = steps / 2;
    let marker = arch.dims - 1;
    let mask: Vec<f64> = (0..rows * arch.dims)
        .map(|i| {
            let (r, d) = (i / arch.dims, i % arch.dims);
            let t = r / batch;
            if d == marker || (t >= past && d < 2) {
                0.0
            } else {
                1.0 + 0.75 * d as f64
            }
        })
        .collect();
    let ylogy = neg_entropy(arch.bins, &targets);
    let po = plan_objective(&arch, &targets, &mask, &ylogy, steps, k);
    let f = |lat: &[f64], tape: &mut Tape<f64>| {
        forward_posterior(&arch, &wt, lat, tape);
        plan_loss(&arch, &coding, tape, &po)
    };
    f(&latent, &mut tape);
    let mut g = vec![0.0; latent.len()];
    let (mut gx, mut p, mut m) = (
        vec![0.0; rows * arch.units()],
        vec![0.0; steps],
        vec![0.0; steps],
    );
    plan_grad(
        &arch, &coding, &w, &mut tape, &po, &mut g, &mut gx, &mut p, &mut m,
    );
    let gmax = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(gmax > 0.0);
    // The planner's partial passes (each row's masked blocks, and the marker's under TTM) give
    // the same gradient to the bit; also with dim 0 unobserved everywhere (every span then
    // starts past unit 0). The partial tape starts with NaN logits, outputs and errors, so a
    // read of a value it did not compute shows.
    let mut mask0 = mask.clone();
    mask0.iter_mut().step_by(arch.dims).for_each(|m| *m = 0.0);
    for mk in [&mask, &mask0] {
        let pm = PlanObjective {
            obj: Objective { mask: mk, ..po.obj },
            ..po
        };
        let grad = |partial: bool, gx: &mut Vec<f64>, p: &mut Vec<f64>, m: &mut Vec<f64>| {
            let mut t = tape.clone();
            t.set_out_spans(&arch, mk, (k > 0.0).then_some(marker));
            t.partial = partial;
            if partial {
                assert!(t.out_spans().iter().any(|s| s.len() < arch.units()));
                t.logits.fill(f64::NAN);
                t.x.fill(f64::NAN);
                t.go.fill(f64::NAN);
            }
            forward_posterior(&arch, &wt, &latent, &mut t);
            let mut g = vec![0.0; latent.len()];
            plan_grad(&arch, &coding, &w, &mut t, &pm, &mut g, gx, p, m);
            g
        };
        let full = grad(false, &mut gx, &mut p, &mut m);
        let part = grad(true, &mut gx, &mut p, &mut m);
        for (a, b) in full.iter().zip(&part) {
            assert_eq!(a.to_bits(), b.to_bits(), "partial pass gradient {b} != {a}");
        }
    }
    let h = 1e-3;
    let mut worst = 0.0f64;
    let mut probe = tape.clone();
    for i in 0..latent.len() {
        let mut at = |d: f64| {
            let mut l = latent.clone();
            l[i] += d;
            f(&l, &mut probe)
        };
        let num = (8.0 * (at(h) - at(-h)) - (at(2.0 * h) - at(-2.0 * h))) / (12.0 * h);
        let rel = (g[i] - num).abs() / g[i].abs().max(num.abs()).max(1e-3 * gmax);
        worst = worst.max(rel);
    }
    worst
}

fn small() -> NetworkConfig {
    let mut c = NetworkConfig::experiment1();
    c.layers.d = vec![7, 5, 4];
    c.layers.z = vec![3, 2, 2];
    c.layers.tau = vec![2.0, 3.0, 5.0];
    c.layers.w = vec![0.3, 0.5, 0.8];
    c.output.bins = 6;
    c
}

#[test]
fn plan_objective_gradient_initial_window_with_ttm() {
    let e = run(&small(), 8, 2, true, 0.1, 1);
    eprintln!("max rel err {e:.2e}");
    assert!(e <= 1e-6, "{e}");
}

#[test]
fn plan_objective_gradient_slid_window_strong_ttm() {
    let e = run(&small(), 7, 2, false, 2.0, 2);
    eprintln!("max rel err {e:.2e}");
    assert!(e <= 1e-6, "{e}");
}

#[test]
fn plan_objective_gradient_without_ttm_experiment1_sizes() {
    let e = run(&NetworkConfig::experiment1(), 6, 1, true, 0.0, 3);
    eprintln!("max rel err {e:.2e}");
    assert!(e <= 1e-6, "{e}");
}

/// dF/dA of one pass, full or partial, over a window of 12 steps whose first `n_past` observe
/// dims `past` and the rest `future`.
fn gradients(
    cfg: &NetworkConfig,
    (batch, n_past): (usize, usize),
    past: &[usize],
    future: &[usize],
    k: f64,
) {
    let arch = Arch::new(cfg);
    let coding = Coding::new(&cfg.output);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut w: Vec<f32> = arch.init_weights(3);
    w.iter_mut()
        .for_each(|v| *v += 0.2 * (rng.random::<f32>() - 0.5));
    let mut wt = vec![0.0; w.len()];
    arch.transpose_weights(&w, &mut wt);
    let steps = 12;
    let rows = steps * batch;
    let latent: Vec<f32> = (0..arch.latent_len(rows))
        .map(|_| rng.random::<f32>() - 0.5)
        .collect();
    let mut tape = Tape::<f32>::new(&arch, steps, batch);
    tape.use_padded_weights(&arch, &w, &wt);
    tape.fill_noise(&mut rng, 1.0);
    let mut targets = vec![0.0f32; rows * arch.units()];
    let mut block = vec![0.0f64; arch.bins];
    for blk in targets.chunks_exact_mut(arch.bins) {
        coding.encode_value(2.0 * rng.random::<f64>() - 1.0, &mut block);
        blk.iter_mut().zip(&block).for_each(|(t, &v)| *t = v as f32);
    }
    let mask: Vec<f32> = (0..rows * arch.dims)
        .map(|i| {
            let (t, d) = (i / arch.dims / batch, i % arch.dims);
            let dims = if t < n_past { past } else { future };
            if dims.contains(&d) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let marker = arch.dims - 1;
    let ylogy = neg_entropy(arch.bins, &targets);
    let po = plan_objective(&arch, &targets, &mask, &ylogy, steps, k);
    let (mut gx, mut p, mut m) = (
        vec![0.0; rows * arch.units()],
        vec![0.0; steps],
        vec![0.0; steps],
    );
    let mut grad = |partial: bool| {
        let mut t = tape.clone();
        t.set_out_spans(&arch, &mask, (k > 0.0).then_some(marker));
        t.partial = partial;
        if partial {
            let groups = t.out_groups();
            assert!(groups.iter().all(|(r, _)| r.len() >= 2), "{groups:?}");
            assert!(groups.len() >= 2 || n_past != 6, "{groups:?}");
            t.logits.fill(f32::NAN);
            t.x.fill(f32::NAN);
            t.go.fill(f32::NAN);
        }
        forward_posterior(&arch, &wt, &latent, &mut t);
        let mut g = vec![0.0; latent.len()];
        plan_grad(
            &arch, &coding, &w, &mut t, &po, &mut g, &mut gx, &mut p, &mut m,
        );
        g
    };
    let full = grad(false);
    let part = grad(true);
    assert!(full.iter().any(|&g| g != 0.0));
    for (i, (a, b)) in full.iter().zip(&part).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "A[{i}]: partial {b} != full {a}");
    }
}

#[test]
fn partial_passes_match_full_ones_at_experiment1_sizes() {
    let cfg = NetworkConfig::experiment1();
    for batch in [1, 3] {
        for k in [0.0, 0.1] {
            // past: observations and goal; future: the goal (spans from unit 20, even)
            // a first call (1 past row), a slid window (6) and 1 future row: single rows run
            // with a neighbour's product (a product of one row rounds differently)
            for n_past in [1, 6, 11] {
                gradients(&cfg, (batch, n_past), &[0, 1, 2, 3], &[2, 3], k);
            }
        }
    }
}

#[test]
fn partial_passes_match_full_ones_with_spans_at_odd_units() {
    let mut cfg = NetworkConfig::experiment1();
    cfg.output.bins = 5;
    for batch in [1, 3] {
        for k in [0.0, 0.1] {
            // spans from unit 5 and 10: odd and even starts
            for n_past in [1, 6, 11] {
                gradients(&cfg, (batch, n_past), &[1, 2, 3], &[2, 3], k);
            }
        }
    }
}
