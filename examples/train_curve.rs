//! Trains the Experiment 1 network on a .npy dataset and prints the learning curve:
//! `cargo run --release --example train_curve -- <data.npy> <epochs> <seed> [every]`.

use std::time::Instant;

use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::data::Dataset;
use tglean_rs::pvrnn::train::{train, Control};
use tglean_rs::pvrnn::Network;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = &args[1];
    let epochs: u64 = args[2].parse().unwrap();
    let seed: u64 = args[3].parse().unwrap();
    let every: u64 = args.get(4).map_or(100, |s| s.parse().unwrap());
    let f = std::fs::File::open(path).unwrap();
    let npy = npyz::NpyFile::new(f).unwrap();
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let raw: Vec<f64> = npy.into_vec().unwrap();
    let mut net = Network::new(NetworkConfig::experiment1(), seed).unwrap();
    let data = Dataset::new(raw, [shape[0], shape[1], shape[2]], &net.coding).unwrap();
    let t0 = Instant::now();
    let mut obs = |l: &tglean_rs::pvrnn::train::EpochLog| {
        if l.epoch.is_multiple_of(every) || l.epoch == 1 {
            println!(
                "{},{:.6e},{:.3e},{:.3e},{:.3e}",
                l.epoch, l.rec_err, l.kld[0], l.kld[1], l.kld[2]
            );
        }
        Control::Continue
    };
    train(&mut net, &data, epochs, None, &mut obs).unwrap();
    let dt = t0.elapsed().as_secs_f64();
    eprintln!(
        "{epochs} epochs in {dt:.2} s: {:.3} ms/epoch",
        1e3 * dt / epochs as f64
    );
}
