//! The missing-data solver on planted track-shaped (banded) masks: every column is seen in one
//! run of consecutive frames (issue 24). See `asfm_factor::planted`.

use asfm_factor::planted::{BandedParams, PlantedTracks, banded_tracks};
use asfm_factor::{LowRankParams, LowRankReport, low_rank_missing};
use nalgebra::DMatrix;

/// Sine of the largest principal angle between the column spaces of `a` and `b`.
fn subspace_sin(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let qa = a.clone().qr().q();
    let qb = b.clone().qr().q();
    let resid = &qb - &qa * (qa.transpose() * &qb);
    resid.singular_values().max()
}

fn solve(pl: &PlantedTracks, restarts: usize, seed: u64) -> LowRankReport {
    let params = LowRankParams {
        restarts,
        seed,
        ..LowRankParams::default()
    };
    low_rank_missing(&pl.observed, 4, &params).unwrap()
}

fn check(pl: &PlantedTracks, rep: &LowRankReport, min_share: f64, max_sin: f64) {
    let truth_rms = pl.rms_observed(&pl.clean);
    let sin = subspace_sin(&rep.u, &pl.motion);
    let rms: Vec<String> = rep
        .outcomes
        .iter()
        .map(|o| format!("{:.4}", o.rms))
        .collect();
    eprintln!(
        "{} x {}: best rms {:.6} (planted {truth_rms:.6}), camera subspace sin {sin:.2e}, \
         share at best {:.2}: {}",
        pl.observed.nrows(),
        pl.observed.ncols(),
        rep.best_rms,
        rep.share_at_best,
        rms.join(" ")
    );
    // the planted matrix is a feasible point: the optimum is at least as good
    assert!(
        rep.best_rms <= truth_rms,
        "best rms {} above the planted matrix's {truth_rms}",
        rep.best_rms
    );
    // and the best is the planted optimum: the camera rows span nearly the true motion's space
    // (what is left is the noise on the weakly linked runs)
    assert!(
        sin < max_sin,
        "the best U is {:.1}° from the planted camera subspace",
        sin.asin().to_degrees()
    );
    assert!(
        rep.share_at_best >= min_share,
        "only {:.0} % of {} random starts reached the best rms {}: {}",
        100.0 * rep.share_at_best,
        rep.restarts,
        rep.best_rms,
        rms.join(" ")
    );
}

/// 72 × 600, 9 % fill (fewer tracks than the 5 000: fewer runs link each window of
/// frames, a harder problem). Measured on these 10 starts: the solver before issue 24 (plain
/// damped RW2, normal-equation column fits) reached the best optimum from 5, the new one
/// without its ridge continuation (`ridge_start = 0`) from 7, with it from all 10.
#[test]
fn banded_72x600_9pct_fill_is_reached_from_90pct_of_random_starts() {
    let pl = banded_tracks(&BandedParams {
        tracks: 600,
        seed: SMALL_SEED,
        ..BandedParams::default()
    })
    .unwrap();
    let rep = solve(&pl, 10, SMALL_SEED);
    check(&pl, &rep, 0.9, 0.15);
}

const SMALL_SEED: u64 = 5;

/// The case, 72 × 5 000 at 9 % fill, 20 random starts (about a minute on one core in
/// release): `cargo test --release -p asfm-factor --test banded -- --ignored --nocapture`.
#[test]
#[ignore = "the full 72 × 5 000 case takes about a minute; run in release"]
fn banded_72x5000_9pct_fill_is_reached_from_95pct_of_random_starts() {
    let pl = banded_tracks(&BandedParams::default()).unwrap();
    let t0 = std::time::Instant::now();
    let rep = solve(&pl, 20, 0);
    let per_start = t0.elapsed().as_secs_f64() * rayon::current_num_threads().min(20) as f64 / 20.0;
    eprintln!("{per_start:.2} s per start (one core per start)");
    check(&pl, &rep, 0.95, 0.05);
}

/// Same seed, same result on one thread and on two (faer runs sequentially inside a restart).
#[test]
fn banded_restarts_are_the_same_on_one_and_two_threads() {
    let pl = banded_tracks(&BandedParams {
        tracks: 600,
        seed: 9,
        ..BandedParams::default()
    })
    .unwrap();
    let params = LowRankParams {
        restarts: 2,
        seed: 9,
        ..LowRankParams::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| low_rank_missing(&pl.observed, 4, &params).unwrap())
    };
    assert_eq!(run(1), run(2));
}
