//! Benchmarks of the 2D mobile agent world: one world step, and generating set `a`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tglean_rs::world::mobile2d::Mobile2D;
use tglean_rs::world::mobile2d_dataset::dataset;

fn world_step(c: &mut Criterion) {
    let mut w = Mobile2D::new();
    let mut k = 0u32;
    c.bench_function("mobile2d world step (free, 0.025)", |b| {
        b.iter(|| {
            k += 1;
            if k.is_multiple_of(20) {
                w.reset([0.5, 0.1], 0.0).unwrap();
            }
            w.step_heading(black_box(0.3), black_box(0.025)).unwrap();
        })
    });
    let mut w = Mobile2D::new();
    w.reset([0.5, 0.46], 0.0).unwrap();
    c.bench_function("mobile2d world step (blocked)", |b| {
        b.iter(|| w.step_heading(black_box(0.0), black_box(0.025)).unwrap())
    });
}

fn generate_a(c: &mut Criterion) {
    c.bench_function("mobile2d generate set a (27 x 70)", |b| {
        b.iter(|| dataset(black_box("a"), 0).unwrap())
    });
}

criterion_group!(benches, world_step, generate_a);
criterion_main!(benches);
