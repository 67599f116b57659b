//! Times the missing-data solver on a planted 72 × 319 rank-4 matrix, 70 % missing, σ = 1:
//! `cargo run --release -p asfm-factor --example low_rank_timing -- [restarts]`. The
//! environment variables `RIDGE_START`, `RIDGE_DECAY`, `RIDGE_END`, `RIDGE_STAGE_TOL` and
//! `MAX_ITER` override the solver's parameters.
use asfm_factor::{LowRankParams, MatrixWithMask, low_rank_missing};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

#[path = "common/mod.rs"]
mod common;
use common::with_env;

fn main() {
    let restarts: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let (rows, cols, rank) = (72, 319, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let u = DMatrix::from_fn(rows, rank, |_, _| rng.sample::<f64, _>(StandardNormal));
    let v = DMatrix::from_fn(cols, rank, |_, _| {
        10.0 * rng.sample::<f64, _>(StandardNormal)
    });
    let mut m = MatrixWithMask::full(&u * v.transpose());
    for j in 0..cols {
        for i in 0..rows {
            m.values[(i, j)] += rng.sample::<f64, _>(StandardNormal);
            if rng.random_range(0.0..1.0) < 0.7 {
                m.mask[(i, j)] = false;
                m.values[(i, j)] = 0.0;
            }
        }
    }
    let params = with_env(LowRankParams {
        restarts,
        ..LowRankParams::default()
    });
    let t0 = std::time::Instant::now();
    let rep = low_rank_missing(&m, rank, &params).unwrap();
    let dt = t0.elapsed().as_secs_f64();
    let iters: Vec<usize> = rep.outcomes.iter().map(|o| o.iterations).collect();
    println!(
        "72x319 rank 4, 70% missing, sigma 1: best_rms {:.6}, share_at_best {:.2}, {} restarts, \
         {:.3} s total on {} rayon threads, iterations {:?}",
        rep.best_rms,
        rep.share_at_best,
        rep.restarts,
        dt,
        rayon::current_num_threads(),
        iters
    );
    let one = with_env(LowRankParams {
        restarts: 1,
        ..LowRankParams::default()
    });
    let t1 = std::time::Instant::now();
    let r1 = low_rank_missing(&m, rank, &one).unwrap();
    println!(
        "one restart: {:.3} s ({} iterations)",
        t1.elapsed().as_secs_f64(),
        r1.outcomes[0].iterations
    );
}
