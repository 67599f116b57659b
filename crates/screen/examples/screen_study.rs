//! The screen's noise estimate and outlier flags against the truth, over routes, noise levels,
//! outlier shares, seeds and (degree, window).
//!
//! `cargo run --release -p asfm-screen --example screen_study -- [seeds 1,2,3] [degrees 2] [windows 4]`
use asfm_screen::{Params, run};
use std::collections::BTreeSet;

fn list(arg: Option<&String>, default: &str) -> Vec<usize> {
    arg.map_or(default, |s| s.as_str())
        .split(',')
        .map(|x| x.parse().expect("a comma-separated list of integers"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds = list(args.first(), "1,2,3");
    let degrees = list(args.get(1), "2");
    let windows = list(args.get(2), "4");
    println!(
        "route seed sigma outliers degree window | sigma_hat ratio | rejected precision recall"
    );
    let cases = [
        (0.25, 0.0),
        (0.5, 0.0),
        (1.0, 0.0),
        (2.0, 0.0),
        (0.5, 0.05),
        (0.5, 0.1),
        (0.5, 0.2),
    ];
    for route in ["nmc", "flyby"] {
        for &seed in &seeds {
            for (sigma, out) in cases {
                let sim: asfm_sim::Params = serde_json::from_value(serde_json::json!({
                    "route": route, "seed": seed, "noise_px": sigma, "outlier_fraction": out
                }))
                .expect("sim params");
                let scene =
                    asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress)
                        .expect("sim");
                let truth: BTreeSet<(usize, usize)> =
                    scene.truth.outliers.iter().copied().collect();
                for &d in &degrees {
                    for &w in &windows {
                        let p = Params {
                            degree: d,
                            window: w,
                            ..Params::default()
                        };
                        let input = asfm_screen::Input {
                            observations: &scene.observations,
                        };
                        let s = run(&input, &p, &asfm_types::NoProgress).expect("screen");
                        let flagged: BTreeSet<(usize, usize)> =
                            s.rejected.iter().map(|r| (r.frame, r.point)).collect();
                        let tp = flagged.intersection(&truth).count();
                        let prec = tp as f64 / flagged.len().max(1) as f64;
                        let rec = tp as f64 / truth.len().max(1) as f64;
                        println!(
                            "{route:5} {seed:4} {sigma:5} {out:8} {d:6} {w:6} | {:9.4} {:5.3} | {:8} {prec:9.4} {rec:6.4}",
                            s.noise.sigma_px,
                            s.noise.sigma_px / sigma,
                            s.rejected.len()
                        );
                    }
                }
            }
        }
    }
}
