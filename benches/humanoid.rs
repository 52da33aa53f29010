//! Physics-step benchmark of the Experiment 2 world (issue 6 must-show 4): one control step
//! (0.1 s = 10 substeps of 10 ms) with the robot idle, and while holding the object.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tglean_rs::world::humanoid::dataset::{generate, GenConfig};
use tglean_rs::world::humanoid::robot::N_CMD;
use tglean_rs::world::humanoid::sim::HOME;
use tglean_rs::world::humanoid::{Goal, HumanoidWorld, WorldConfig};

fn bench(c: &mut Criterion) {
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.3, 0.0], Goal::Swing).unwrap();
    c.bench_function("humanoid control step (10 substeps), idle", |b| {
        b.iter(|| w.step(black_box(&HOME[..N_CMD])).unwrap())
    });
    // a swing trajectory's targets, replayed to the lifted pose (object held)
    let ds = generate(&GenConfig {
        n_place: 0,
        n_swing: 1,
        threads: 1,
        ..Default::default()
    })
    .unwrap();
    let t = &ds.trajectories[0];
    let mut w =
        HumanoidWorld::new(WorldConfig::default(), t.outcome.object_start, Goal::Swing).unwrap();
    for tgt in &t.episode.targets[..40] {
        w.step(tgt).unwrap();
    }
    assert!(w.observe().grasped);
    let hold = t.episode.targets[39];
    c.bench_function(
        "humanoid control step (10 substeps), holding the object",
        |b| b.iter(|| w.step(black_box(&hold)).unwrap()),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
