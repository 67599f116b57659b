//! The missing-data matrix of the low-rank comparison and the starts `low_rank_missing` uses.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A planted rank-`rank` matrix `U Vᵀ` (U standard normal, V 10 × standard normal) with
/// Gaussian noise `sigma` and each entry missing with probability `missing`; the generator of
/// `crates/factor/benches/low_rank.rs` (seed 7), with the missing entries as `None`.
pub(crate) fn planted(
    rows: usize,
    cols: usize,
    rank: usize,
    missing: f64,
    sigma: f64,
) -> asfm_factor::MatrixWithMask {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let u = DMatrix::from_fn(rows, rank, |_, _| rng.sample::<f64, _>(StandardNormal));
    let v = DMatrix::from_fn(cols, rank, |_, _| {
        10.0 * rng.sample::<f64, _>(StandardNormal)
    });
    let clean = &u * v.transpose();
    let mut m = asfm_factor::MatrixWithMask::full(clean);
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

/// The start `U₀` (before its QR) of restart 0 of `low_rank_missing` with `seed`: ChaCha8 of
/// `seed`, stream 0, standard normal entries filled column by column (as in
/// `crates/factor/src/lowrank.rs` `solve_restarts`).
pub(crate) fn start(rows: usize, rank: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(0);
    DMatrix::from_fn(rows, rank, |_, _| StandardNormal.sample(&mut rng))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planted_matrix_has_the_asked_size_and_about_the_asked_holes() {
        let m = planted(72, 319, 4, 0.77, 1.0);
        assert_eq!((m.nrows(), m.ncols()), (72, 319));
        let missing = 1.0 - m.observed() as f64 / (72.0 * 319.0);
        assert!((missing - 0.77).abs() < 0.02, "missing share {missing}");
    }

    #[test]
    fn starts_differ_by_seed_and_repeat_for_one_seed() {
        assert_eq!(start(5, 2, 3), start(5, 2, 3));
        assert_ne!(start(5, 2, 3), start(5, 2, 4));
    }
}
