//! The segment stage on the default NMC scene (2 000 points) and how its time grows with the
//! point count: `cargo bench -p asfm-segment --bench segment`. The rayspace input is computed
//! once, outside the timed loop; `segment_nmc` times the whole stage (affinity, eigensolver,
//! k-means), `segment_steps` its two halves at 2 000 points: `affinity_graph` (main body and
//! the rigidity graph) and `spectral_labels` (Lanczos embedding and k-means per component).
use asfm_segment::{Input, Params, affinity_graph, run, spectral_labels};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::time::Duration;

fn scene(points: usize) -> (asfm_sim::Output, asfm_types::RaySpace) {
    let sim = asfm_sim::Params {
        points,
        ..asfm_sim::Params::default()
    };
    let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
    let rs = asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &asfm_types::NoProgress,
    )
    .unwrap();
    (scene, rs)
}

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let mut group = c.benchmark_group("segment_nmc");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_millis(500));
    for points in [1000usize, 2000, 4000, 8000] {
        let (scene, rs) = scene(points);
        let input = Input {
            observations: &scene.observations,
            rayspace: Some(&rs),
        };
        group.bench_with_input(BenchmarkId::from_parameter(points), &points, |b, _| {
            b.iter(|| run(&input, &params, &asfm_types::NoProgress).unwrap())
        });
    }
    group.finish();

    let mut steps = c.benchmark_group("segment_steps");
    steps
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    let (scene, rs) = scene(2000);
    let input = Input {
        observations: &scene.observations,
        rayspace: Some(&rs),
    };
    steps.bench_function("affinity_graph/2000", |b| {
        b.iter(|| affinity_graph(&input, &params).unwrap())
    });
    let graph = affinity_graph(&input, &params).unwrap();
    steps.bench_function("spectral_labels/2000", |b| {
        b.iter(|| spectral_labels(&graph, &params).unwrap())
    });

    // k-means alone on the largest component's embedding: ours (greedy k-means++, Lloyd,
    // the stage's restarts) against linfa-clustering's KMeans with the same restarts.
    let components = graph.components(&params);
    let big = components
        .iter()
        .max_by_key(|c| c.points.len())
        .expect("a component");
    let asfm_segment::SegmentCount::Fixed(k) = big.k else {
        panic!("fixed k")
    };
    let (_, emb) = asfm_segment::spectral_embedding(&graph, big, k, &params).unwrap();
    steps.bench_function("kmeans_ours/largest_component", |b| {
        b.iter(|| asfm_segment::kmeans_restarts(emb.as_ref(), k, big, &params).unwrap())
    });
    let rows = ndarray::Array2::from_shape_fn((emb.nrows(), k), |(i, j)| {
        let norm = (0..k).map(|c| emb[(i, c)].powi(2)).sum::<f64>().sqrt();
        emb[(i, j)] / norm
    });
    let dataset = linfa::DatasetBase::from(rows.clone());
    steps.bench_function("kmeans_linfa/largest_component", |b| {
        b.iter(|| {
            use linfa::prelude::Fit;
            use rand_xoshiro_06::rand_core::SeedableRng;
            linfa_clustering::KMeans::params_with_rng(
                k,
                rand_xoshiro_06::Xoshiro256Plus::seed_from_u64(1),
            )
            .n_runs(params.kmeans_restarts)
            .max_n_iterations(params.kmeans_max_iterations)
            .tolerance(1e-5)
            .fit(&dataset)
            .unwrap()
        })
    });
    // and the inertia each reaches (printed once)
    let ours = asfm_segment::kmeans_restarts(emb.as_ref(), k, big, &params)
        .unwrap()
        .into_iter()
        .map(|r| r.inertia)
        .fold(f64::INFINITY, f64::min);
    let linfa_model = {
        use linfa::prelude::Fit;
        use rand_xoshiro_06::rand_core::SeedableRng;
        linfa_clustering::KMeans::params_with_rng(
            k,
            rand_xoshiro_06::Xoshiro256Plus::seed_from_u64(1),
        )
        .n_runs(params.kmeans_restarts)
        .max_n_iterations(params.kmeans_max_iterations)
        .tolerance(1e-5)
        .fit(&dataset)
        .unwrap()
    };
    let linfa_inertia = {
        use linfa::prelude::Predict;
        let labels = linfa_model.predict(&rows);
        let mut total = 0.0;
        for c in 0..k {
            let members: Vec<usize> = (0..rows.nrows()).filter(|&i| labels[i] == c).collect();
            for j in 0..k {
                let mean = members.iter().map(|&i| rows[(i, j)]).sum::<f64>()
                    / members.len().max(1) as f64;
                total += members
                    .iter()
                    .map(|&i| (rows[(i, j)] - mean).powi(2))
                    .sum::<f64>();
            }
        }
        total
    };
    eprintln!(
        "k-means on {} rows, k = {k}, {} restarts: best inertia ours {ours:.4}, linfa {linfa_inertia:.4}",
        emb.nrows(),
        params.kmeans_restarts
    );
    steps.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
