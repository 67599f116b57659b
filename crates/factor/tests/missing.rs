//! The missing-data solver on planted rank-4 problems (70 % missing, σ = 1).

use asfm_factor::{Error, LowRankParams, MatrixWithMask, low_rank_missing};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A planted rank-r matrix (U ~ N(0,1), V ~ N(0,100)), noise σ, each entry missing with
/// probability `missing`; returns the observed matrix and the clean one.
fn planted(
    rows: usize,
    cols: usize,
    rank: usize,
    missing: f64,
    sigma: f64,
    seed: u64,
) -> (MatrixWithMask, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let u = DMatrix::from_fn(rows, rank, |_, _| rng.sample::<f64, _>(StandardNormal));
    let v = DMatrix::from_fn(cols, rank, |_, _| {
        10.0 * rng.sample::<f64, _>(StandardNormal)
    });
    let clean = &u * v.transpose();
    let mut m = MatrixWithMask::full(clean.clone());
    for j in 0..cols {
        for i in 0..rows {
            m.values[(i, j)] += sigma * rng.sample::<f64, _>(StandardNormal);
            if rng.random_range(0.0..1.0) < missing {
                m.mask[(i, j)] = false;
                m.values[(i, j)] = 0.0;
            }
        }
    }
    (m, clean)
}

fn rms_observed(m: &MatrixWithMask, x: &DMatrix<f64>) -> f64 {
    let mut s = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if m.mask[(i, j)] {
                s += (m.values[(i, j)] - x[(i, j)]).powi(2);
            }
        }
    }
    (s / m.observed() as f64).sqrt()
}

fn check_planted(rows: usize, cols: usize, seed: u64) {
    let (m, clean) = planted(rows, cols, 4, 0.7, 1.0, seed);
    let params = LowRankParams {
        restarts: 20,
        seed,
        ..LowRankParams::default()
    };
    let rep = low_rank_missing(&m, 4, &params).unwrap();
    eprintln!(
        "{rows}x{cols}: best rms {:.6}, planted rms {:.6}, share at best {:.2}",
        rep.best_rms,
        rms_observed(&m, &clean),
        rep.share_at_best
    );
    // the planted matrix itself is a feasible point: the optimum is at least as good
    let truth_rms = rms_observed(&m, &clean);
    assert!(
        rep.best_rms <= truth_rms,
        "best rms {} above the planted matrix's {}",
        rep.best_rms,
        truth_rms
    );
    // and it is the planted optimum: the completion is close to the clean matrix everywhere
    let completed = rep.completed();
    let err = ((completed - &clean).norm_squared() / (rows * cols) as f64).sqrt();
    // a wrong local minimum misses by the size of the entries (about 20), the optimum by less than σ
    assert!(
        err < 1.0,
        "completion rms error {err} against the planted matrix (σ = 1)"
    );
    assert!(
        rep.share_at_best >= 0.9,
        "only {:.0} % of 20 restarts reached the best rms {}: {:?}",
        100.0 * rep.share_at_best,
        rep.best_rms,
        rep.outcomes.iter().map(|o| o.rms).collect::<Vec<_>>()
    );
}

#[test]
fn planted_rank4_70pct_missing_is_reached_from_90pct_of_restarts_small() {
    check_planted(40, 120, 1);
}

#[test]
fn planted_rank4_70pct_missing_is_reached_from_90pct_of_restarts_72x319() {
    check_planted(72, 319, 2);
}

#[test]
fn nan_dense_input_and_an_all_missing_row() {
    let (m, _) = planted(10, 30, 2, 0.3, 0.0, 3);
    let dense = DMatrix::from_fn(10, 30, |i, j| {
        if m.mask[(i, j)] {
            m.values[(i, j)]
        } else {
            f64::NAN
        }
    });
    let back = MatrixWithMask::from_nan(&dense).unwrap();
    assert_eq!(back, m);
    let mut holes = dense.clone();
    holes.row_mut(4).fill(f64::NAN);
    let e = low_rank_missing(
        &MatrixWithMask::from_nan(&holes).unwrap(),
        2,
        &LowRankParams::default(),
    )
    .unwrap_err();
    assert!(matches!(e, Error::Degenerate(_)), "{e}");
    assert!(e.to_string().contains("row 4"), "{e}");
    let e = low_rank_missing(&back, 0, &LowRankParams::default()).unwrap_err();
    assert!(matches!(e, Error::BadInput(_)), "{e}");
    let e = low_rank_missing(
        &back,
        2,
        &LowRankParams {
            restarts: 0,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("restarts"), "{e}");
}

#[test]
fn restarts_are_deterministic() {
    let (m, _) = planted(20, 40, 3, 0.5, 0.5, 4);
    let p = LowRankParams {
        restarts: 4,
        seed: 11,
        ..Default::default()
    };
    let a = low_rank_missing(&m, 3, &p).unwrap();
    let b = low_rank_missing(&m, 3, &p).unwrap();
    assert_eq!(a, b);
}
