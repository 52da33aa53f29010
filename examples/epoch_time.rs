//! Times training epochs at Experiment 1 size (27 x 70) on synthetic data:
//! `cargo run --release --example epoch_time -- [epochs] [repeats]` prints the median and min
//! of `repeats` runs of `epochs` epochs each, in ms per epoch.
use std::time::Instant;
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::data::Dataset;
use tglean_rs::pvrnn::train::Trainer;
use tglean_rs::pvrnn::Network;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let epochs: usize = a.get(1).map_or(200, |s| s.parse().unwrap());
    let repeats: usize = a.get(2).map_or(5, |s| s.parse().unwrap());
    let (n_seq, steps) = (27, 70);
    let mut net = Network::new(NetworkConfig::experiment1(), 0).unwrap();
    let raw: Vec<f64> = (0..n_seq * steps * 5)
        .map(|i| {
            0.9 * ((i % 5) as f64 + 0.07 * (i / 5) as f64 + 0.3 * (i / (5 * steps)) as f64).sin()
        })
        .collect();
    let d = Dataset::new(raw, [n_seq, steps, 5], &net.coding).unwrap();
    let mut t = Trainer::new(&mut net, &d).unwrap();
    let mut times = Vec::new();
    for _ in 0..repeats {
        let t0 = Instant::now();
        for _ in 0..epochs {
            t.epoch(&mut net).unwrap();
        }
        times.push(t0.elapsed().as_secs_f64() / epochs as f64 * 1e3);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "epoch 27x70: median {:.3} ms (min {:.3})",
        times[times.len() / 2],
        times[0]
    );
}
