//! Closed-loop reaching with the authors' network in the 2D world:
//! `cargo run --release --example reach -- <goal_x> [iterations] [samples]`.
use std::time::Instant;
use tglean_rs::checkpoint::libpvrnn;
use tglean_rs::config::NetworkConfig;
use tglean_rs::regress::modes::{Planner, Roles};
use tglean_rs::regress::RegressConfig;
use tglean_rs::world::mobile2d::{from_polar, Mobile2D};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let gx: f64 = a[1].parse().unwrap();
    let iters: usize = a.get(2).map_or(500, |s| s.parse().unwrap());
    let samples: usize = a.get(3).map_or(1, |s| s.parse().unwrap());
    let net = libpvrnn::load(
        "../shared/reference/libpvrnn-2dagent_1bc/parameters".as_ref(),
        NetworkConfig::experiment1(),
    )
    .unwrap();
    let cfg = RegressConfig {
        iterations: iters,
        samples,
        ..RegressConfig::experiment1()
    };
    let mut planner = Planner::new(&net, cfg, Roles::experiment1()).unwrap();
    let mut world = Mobile2D::new();
    let t0 = Instant::now();
    for step in 0..90 {
        let obs = world.observe();
        let s = planner.step(&obs, &[gx, 1.0]).unwrap();
        let r = &s.result;
        let b = r.best;
        let next = &r.plan[(b * r.window + r.past) * r.dims..];
        let target = from_polar([next[0], next[1]]);
        println!(
            "{step:3} pos {:.3},{:.3} distal {:?} stop {}",
            world.position()[0],
            world.position()[1],
            s.distal_step.map(|d| d.round()),
            s.stop
        );
        if s.stop {
            break;
        }
        world.step_toward(target, 0.025).unwrap();
    }
    let p = world.position();
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "final {:.4},{:.4} error {:.4} in {:.2}s",
        p[0],
        p[1],
        ((p[0] - gx).powi(2) + (p[1] - 0.9f64).powi(2)).sqrt(),
        dt
    );
}
