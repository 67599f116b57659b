//! All segments of the default NMC scene (oracle segmentation), and the Schur LM against the
//! dense LM on one segment. Run with `cargo bench -p asfm-rigid`.

use asfm_rigid::{Input, LinearSolver, Params, fit_body, testing};
use asfm_types::NoProgress;
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let sim = asfm_sim::run(
        &asfm_sim::Input::default(),
        &asfm_sim::Params::default(),
        &NoProgress,
    )
    .unwrap();
    let (obs, truth) = (sim.observations, sim.truth);
    let rs = testing::rayspace_from_truth(&obs, &truth, 0.3, 1);
    let seg = testing::segmentation_from_truth(&truth);
    let input = Input {
        observations: &obs,
        rayspace: &rs,
        segmentation: &seg,
    };
    let mut g = c.benchmark_group("rigid");
    g.sample_size(10);
    g.bench_function("all_segments_default_nmc", |b| {
        b.iter(|| asfm_rigid::run(&input, &Params::default(), &NoProgress).unwrap())
    });
    // One moving segment, fixed λ, no rejection: the two linear solvers on the same problem.
    let part = (0..seg.segments)
        .filter(|&s| Some(s) != seg.main_body)
        .min_by_key(|&s| seg.members(s).len())
        .unwrap();
    let pts = seg.members(part);
    let base = Params {
        adapt_smoothness: false,
        reject_outliers: false,
        smoothness_weight_init: 50.0,
        cost_tolerance: 1e-14,
        max_rounds: 1,
        round_iterations: 200,
        ..Default::default()
    };
    let dense = Params {
        linear_solver: LinearSolver::Dense,
        ..base.clone()
    };
    let t = std::time::Instant::now();
    let a = fit_body(&obs, &rs, part, &pts, false, &base, &NoProgress).unwrap();
    let t_schur = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let d = fit_body(&obs, &rs, part, &pts, false, &dense, &NoProgress).unwrap();
    let t_dense = t.elapsed().as_secs_f64();
    eprintln!(
        "segment {part}: {} points, {} frames; Schur cost {:.10e} ({} it, {t_schur:.3} s), dense \
         cost {:.10e} ({} it, {t_dense:.3} s), relative {:.2e}, dense/Schur time {:.1}",
        pts.len(),
        a.frames.len(),
        a.cost,
        a.iterations,
        d.cost,
        d.iterations,
        (a.cost - d.cost).abs() / d.cost,
        t_dense / t_schur
    );
    g.bench_function("one_segment_schur", |b| {
        b.iter(|| fit_body(&obs, &rs, part, &pts, false, &base, &NoProgress).unwrap())
    });
    g.bench_function("one_segment_dense", |b| {
        b.iter(|| fit_body(&obs, &rs, part, &pts, false, &dense, &NoProgress).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
