//! Criterion bench of the sim stage: the default scene and a large one.

use asfm_sim::{Input, Params, run};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench_sim(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    let default = Params::default();
    group.bench_function("default_nmc_2000x100", |b| {
        b.iter(|| {
            run(
                &Input::default(),
                black_box(&default),
                &asfm_types::NoProgress,
            )
            .unwrap()
        })
    });
    let flyby = Params {
        route: asfm_sim::Route::Flyby,
        ..Params::default()
    };
    group.bench_function("default_flyby_2000x100", |b| {
        b.iter(|| {
            run(
                &Input::default(),
                black_box(&flyby),
                &asfm_types::NoProgress,
            )
            .unwrap()
        })
    });
    let large = Params {
        points: 20_000,
        frames: 500,
        ..Params::default()
    };
    group.bench_function("nmc_20000x500", |b| {
        b.iter(|| {
            run(
                &Input::default(),
                black_box(&large),
                &asfm_types::NoProgress,
            )
            .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_sim);
criterion_main!(benches);
