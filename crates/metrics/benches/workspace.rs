//! Workspace coverage (eqs. 27-29) on the default sim scene, truth against the oracle model:
//! the issue asks for ≤ 2 s on 2 cores with the default params (m = 40, Y = 10).

use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let out = asfm_sim::run(
        &asfm_sim::Input::default(),
        &asfm_sim::Params::default(),
        &asfm_types::NoProgress,
    )
    .expect("default sim scene");
    let model = asfm_metrics::oracle_model(&out.truth).expect("oracle model");
    let p = asfm_metrics::Params::default();
    let mut g = c.benchmark_group("workspace");
    g.sample_size(10);
    g.bench_function("default_scene_m40_y10", |b| {
        b.iter(|| {
            asfm_metrics::workspace::workspace(
                &out.truth,
                &model,
                p.grid_m,
                p.sweep_steps,
                p.grid_padding,
            )
            .expect("workspace")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
