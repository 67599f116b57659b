//! The missing-data solver on the planted banded (track-shaped) problem of
//! [`asfm_factor::planted::banded_tracks`]: 72 × 5 000, rank 4, 9 % fill, σ = 0.5.
//! `RAYON_NUM_THREADS=1 cargo run --release -p asfm-factor --example low_rank_banded --
//! [tracks] [restarts] [problem seed]` prints the share of random starts at the best
//! optimum, the completion error of the best and the time per start (one core per start
//! with `RAYON_NUM_THREADS=1`). The environment variables `RIDGE_START`, `RIDGE_DECAY`,
//! `RIDGE_END`, `RIDGE_STAGE_TOL` and `MAX_ITER` override the solver's parameters (for the
//! sensitivity figures of docs/method/factor.md).
use asfm_factor::planted::{BandedParams, banded_tracks};
use asfm_factor::{LowRankParams, low_rank_missing};

#[path = "common/mod.rs"]
mod common;
use common::with_env;

fn main() {
    let arg = |k: usize| std::env::args().nth(k).and_then(|s| s.parse::<u64>().ok());
    let tracks = arg(1).unwrap_or(5000) as usize;
    let restarts = arg(2).unwrap_or(20) as usize;
    let seed = arg(3).unwrap_or(0);
    let pl = match banded_tracks(&BandedParams {
        tracks,
        seed,
        ..BandedParams::default()
    }) {
        Ok(pl) => pl,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let m = &pl.observed;
    let params = with_env(LowRankParams {
        restarts,
        seed,
        ..LowRankParams::default()
    });
    let t0 = std::time::Instant::now();
    let rep = match low_rank_missing(m, 4, &params) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let dt = t0.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    println!(
        "banded {} x {tracks} rank 4, fill {:.2} %, sigma 0.5, seed {seed}: best_rms {:.6} \
         (planted {:.6}), completion rms {:.4}, share_at_best {:.2} of {restarts}, \
         {:.3} s per start ({threads} rayon threads)",
        m.nrows(),
        100.0 * m.observed() as f64 / (m.nrows() * m.ncols()) as f64,
        rep.best_rms,
        pl.rms_observed(&pl.clean),
        pl.rms_completion(&rep.completed()),
        rep.share_at_best,
        dt * threads.min(restarts) as f64 / restarts as f64,
    );
    let mut rms: Vec<String> = rep
        .outcomes
        .iter()
        .map(|o| {
            format!(
                "{:.4}/{}{}",
                o.rms,
                o.iterations,
                if o.converged { "" } else { "!" }
            )
        })
        .collect();
    rms.truncate(60);
    println!("rms/iterations per start: {}", rms.join(" "));
}
