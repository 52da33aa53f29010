//! Times planning iterations (window 70, Experiment 1 network, authors' checkpoint):
//! `cargo run --release --example plan_iter -- [samples] [iterations] [calls] [threads]`.
use std::time::Instant;
use tglean_rs::checkpoint::libpvrnn;
use tglean_rs::config::NetworkConfig;
use tglean_rs::regress::modes::{Planner, Roles};
use tglean_rs::regress::RegressConfig;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let samples: usize = a.get(1).map_or(1, |s| s.parse().unwrap());
    let iters: usize = a.get(2).map_or(500, |s| s.parse().unwrap());
    let calls: usize = a.get(3).map_or(5, |s| s.parse().unwrap());
    let threads: usize = a.get(4).map_or(1, |s| s.parse().unwrap());
    let net = libpvrnn::load(
        "../shared/reference/libpvrnn-2dagent_1bc/parameters".as_ref(),
        NetworkConfig::experiment1(),
    )
    .unwrap();
    let cfg = RegressConfig {
        iterations: iters,
        samples,
        threads,
        ..RegressConfig::experiment1()
    };
    // Uncommitted: a committed planner optimises only its chosen sample after the first call.
    let mut p = Planner::new(&net, cfg, Roles::experiment1())
        .unwrap()
        .with_commitment(false);
    let mut times = Vec::new();
    for _ in 0..calls {
        let t0 = Instant::now();
        p.step(&[-0.6747, 0.6403], &[0.35, 1.0]).unwrap();
        times.push(t0.elapsed().as_secs_f64() / iters as f64 * 1e6);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "samples {samples}, threads {threads}: median {:.1} us/iteration (min {:.1})",
        times[times.len() / 2],
        times[0]
    );
}
