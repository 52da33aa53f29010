//! Criterion benchmarks of the hot loops (spec/performance.md): one training epoch at
//! Experiment 1 size (27 x 70), one planning iteration (window 70, batch 1), batched planning
//! (32 samples, on 1 and 2 threads), and the scaling in sequences and window length. Run: `cargo bench --bench engine`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::data::Dataset;
use tglean_rs::pvrnn::train::Trainer;
use tglean_rs::pvrnn::Network;
use tglean_rs::regress::modes::{Planner, Roles};
use tglean_rs::regress::RegressConfig;

/// Smooth in-range training data of the Experiment 1 shape (no file needed).
fn data(n_seq: usize, steps: usize, net: &Network) -> Dataset {
    let raw: Vec<f64> = (0..n_seq * steps * 5)
        .map(|i| {
            0.9 * ((i % 5) as f64 + 0.07 * (i / 5) as f64 + 0.3 * (i / (5 * steps)) as f64).sin()
        })
        .collect();
    Dataset::new(raw, [n_seq, steps, 5], &net.coding).unwrap()
}

fn train_epoch(c: &mut Criterion) {
    let mut g = c.benchmark_group("train_epoch");
    g.sample_size(30);
    for (n_seq, steps) in [(27, 70), (54, 70), (108, 70)] {
        let mut net = Network::new(NetworkConfig::experiment1(), 0).unwrap();
        let d = data(n_seq, steps, &net);
        let mut trainer = Trainer::new(&mut net, &d).unwrap();
        g.bench_with_input(
            BenchmarkId::new("exp1", format!("{n_seq}x{steps}")),
            &(),
            |b, _| b.iter(|| trainer.epoch(&mut net).unwrap()),
        );
    }
    g.finish();
}

fn planner(window: usize, samples: usize, iterations: usize, threads: usize) -> Planner {
    let mut net = Network::new(NetworkConfig::experiment1(), 0).unwrap();
    let d = data(27, 70, &net);
    let mut t = Trainer::new(&mut net, &d).unwrap();
    for _ in 0..5 {
        t.epoch(&mut net).unwrap();
    }
    let cfg = RegressConfig {
        window,
        samples,
        iterations,
        threads,
        ..RegressConfig::experiment1()
    };
    // Uncommitted: a committed planner optimises only its chosen sample after the first call.
    Planner::new(&net, cfg, Roles::experiment1())
        .unwrap()
        .with_commitment(false)
}

fn plan_iteration(c: &mut Criterion) {
    let mut g = c.benchmark_group("plan_iteration");
    g.sample_size(30);
    // Criterion reports per call: divide by the call's iterations for one iteration. As in
    // benches/bench.py, a batch-1 call runs 100 iterations and a 32-sample one 30, so that a
    // call's set-up and its scored last pass (which decodes every output) weigh about as little
    // per iteration at both sizes.
    for (window, samples, iterations, threads) in [
        (70, 1, 100, 1),
        (35, 1, 100, 1),
        (140, 1, 100, 1),
        (70, 32, 30, 1),
        (70, 32, 30, 2),
    ] {
        let mut p = planner(window, samples, iterations, threads);
        let t = if threads > 1 {
            format!("_t{threads}")
        } else {
            String::new()
        };
        g.bench_with_input(
            BenchmarkId::new(
                format!("{iterations}_iterations"),
                format!("w{window}_b{samples}{t}"),
            ),
            &(),
            |b, _| b.iter(|| p.step(&[-0.6747, 0.6403], &[0.35, 1.0]).unwrap()),
        );
    }
    g.finish();
}

criterion_group!(benches, train_epoch, plan_iteration);
criterion_main!(benches);
