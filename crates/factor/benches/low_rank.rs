//! Criterion bench: one restart of the missing-data solver on a 72 × 319 rank-4 matrix with
//! 70 % of the entries missing and σ = 1 noise (the size of the trimmed Dino problem), and on
//! the planted banded (track-shaped) 72 × 5 000 rank-4 problem at 9 % fill of
//! `asfm_factor::planted::banded_tracks` (the size of the full Dinosaur sequence).
use asfm_factor::planted::{BandedParams, banded_tracks};
use asfm_factor::{LowRankParams, MatrixWithMask, low_rank_missing};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn planted(rows: usize, cols: usize, rank: usize, missing: f64, sigma: f64) -> MatrixWithMask {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let u = DMatrix::from_fn(rows, rank, |_, _| rng.sample::<f64, _>(StandardNormal));
    let v = DMatrix::from_fn(cols, rank, |_, _| {
        10.0 * rng.sample::<f64, _>(StandardNormal)
    });
    let clean = &u * v.transpose();
    let mut m = MatrixWithMask::full(clean.map(|x| x));
    for j in 0..cols {
        for i in 0..rows {
            m.values[(i, j)] += sigma * rng.sample::<f64, _>(StandardNormal);
            if rng.random_range(0.0..1.0) < missing {
                m.mask[(i, j)] = false;
                m.values[(i, j)] = 0.0;
            }
        }
    }
    m
}

fn bench(c: &mut Criterion) {
    let m = planted(72, 319, 4, 0.7, 1.0);
    let params = LowRankParams {
        restarts: 1,
        ..LowRankParams::default()
    };
    let mut group = c.benchmark_group("low_rank_missing");
    group.sample_size(10);
    group.bench_function("72x319_rank4_70pct_missing_one_restart", |b| {
        b.iter(|| low_rank_missing(&m, 4, &params).unwrap())
    });
    let banded = banded_tracks(&BandedParams::default()).unwrap().observed;
    group.bench_function("72x5000_rank4_banded_9pct_fill_one_restart", |b| {
        b.iter(|| low_rank_missing(&banded, 4, &params).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
