//! The rayspace stage on the default NMC and fly-by scenes (2 000 points, 100 frames).

use asfm_rayspace::{Input, Params, run};
use asfm_types::NoProgress;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    for route in [asfm_sim::Route::Nmc, asfm_sim::Route::Flyby] {
        let sim = asfm_sim::Params {
            route,
            ..asfm_sim::Params::default()
        };
        let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
        let input = Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        };
        let params = Params::default();
        c.bench_function(&format!("rayspace_default_{}", route.name()), |b| {
            b.iter(|| run(black_box(&input), &params, &NoProgress).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
