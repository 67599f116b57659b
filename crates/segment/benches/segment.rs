//! The segment stage on the default NMC scene (2 000 points) and how its time grows with the
//! point count: `cargo bench -p asfm-segment`. The rayspace input is computed once, outside the
//! timed loop; the timed call includes the affinity, the eigensolver and k-means.
use asfm_segment::{Input, Params, run};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("segment_nmc");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_millis(500));
    for points in [1000usize, 2000, 4000, 8000] {
        let sim = asfm_sim::Params {
            points,
            ..asfm_sim::Params::default()
        };
        let scene =
            asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
        let rs = asfm_rayspace::run(
            &asfm_rayspace::Input {
                observations: &scene.observations,
            },
            &asfm_rayspace::Params::default(),
            &asfm_types::NoProgress,
        )
        .unwrap();
        let input = Input {
            observations: &scene.observations,
            rayspace: Some(&rs),
        };
        let params = Params::default();
        group.bench_with_input(BenchmarkId::from_parameter(points), &points, |b, _| {
            b.iter(|| run(&input, &params, &asfm_types::NoProgress).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
