//! The number of motions without cameras (`k = auto`): the count chosen on the synthetic
//! affine family (`tests/common/affine_family.rs`) and the evidence behind it.
//!
//! `cargo run --release -p asfm-segment --example auto_count -- [FIRST LAST] [--evidence]`
//! runs seeds FIRST..=LAST (default 1..=60, the tuned half; 61..=120 is held back), prints a
//! line per scene (kind, bodies, σ, the measured noise and rank, the count chosen, the
//! misclassification with it and the time of the stage) and the totals by kind and count.
//! The count is the geometric AIC's (`segment.count = "residual"`); with `--spectral` the
//! spectral score's (the default). With `--evidence` it also evaluates every candidate count and prints the counts that
//! other criteria on the same residuals would choose (BIC global minimum, a χ² test at
//! 1e-3, geometric AIC, BIC with the labels' code length).

#[path = "../tests/common/affine_family.rs"]
mod affine_family;

use affine_family::{KINDS, family_scene, misclassification};
use asfm_segment::{CountEvidence, CountMethod, Input, Params, SegmentCount, run};
use asfm_types::NoProgress;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let evidence = args.iter().any(|a| a == "--evidence");
    let nums: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let (first, last) = match nums.as_slice() {
        [a, b, ..] => (*a, *b),
        _ => (1, 60),
    };
    let spectral_default = args.iter().any(|a| a == "--spectral");
    let params = Params {
        k: SegmentCount::AUTO,
        count: if spectral_default {
            CountMethod::Spectral
        } else {
            CountMethod::Residual
        },
        ..Params::default()
    };
    let mut right = 0;
    let mut total = 0;
    let mut by: std::collections::BTreeMap<(String, usize), (usize, usize)> = Default::default();
    let mut alt_right = [0usize; 6];
    let mut miscls_sum = 0.0;
    let mut time_sum = 0.0;
    for seed in first..=last {
        let s = family_scene(seed);
        let t0 = Instant::now();
        let seg = run(
            &Input {
                observations: &s.obs,
                rayspace: None,
            },
            &params,
            &NoProgress,
        )
        .expect("segment runs");
        let dt = t0.elapsed().as_secs_f64();
        let m = misclassification(&seg.labels, &s.truth);
        let ok = seg.segments == s.bodies;
        right += usize::from(ok);
        total += 1;
        miscls_sum += m;
        time_sum += dt;
        let e = by.entry((s.kind.to_string(), s.bodies)).or_default();
        e.0 += usize::from(ok);
        e.1 += 1;
        let auto = seg.method.split(" auto: ").nth(1).unwrap_or("");
        println!(
            "seed {seed:3} {:11} bodies {} σ {:.2} F {:2} P {:3}: found {} {} miscls {:5.2} % {:.2} s | {auto}",
            s.kind,
            s.bodies,
            s.sigma,
            s.frames,
            s.obs.points(),
            seg.segments,
            if ok { "ok " } else { "BAD" },
            100.0 * m,
            dt,
        );
        if evidence {
            let bic = Params {
                count: CountMethod::Residual,
                ..params.clone()
            };
            let ev = asfm_segment::affine_count_evidence(&s.obs, &bic).expect("evidence");
            let alts = alternatives(&ev);
            for (i, a) in alts.iter().enumerate() {
                alt_right[i] += usize::from(*a == s.bodies);
            }
            let steps: Vec<String> = ev
                .steps
                .iter()
                .map(|st| {
                    format!(
                        "{}:{}/{:.0}/sep{:.1}",
                        st.k,
                        st.segments,
                        st.rss / ev.noise.sigma_px.powi(2),
                        st.separation
                    )
                })
                .collect();
            println!(
                "    alternatives {alts:?} (bic-global chi2 gaic-global bic+labels gaic-seq spectral); rss/σ² {}",
                steps.join(" ")
            );
        }
    }
    println!(
        "seeds {first}..={last}: count right on {right} of {total}; mean misclassification {:.2} %; mean time {:.3} s",
        100.0 * miscls_sum / total as f64,
        time_sum / total as f64
    );
    for kind in KINDS {
        let line: Vec<String> = (2..=5)
            .filter_map(|b| {
                by.get(&(kind.to_string(), b))
                    .map(|(r, t)| format!("{b} bodies {r}/{t}"))
            })
            .collect();
        println!("  {kind:11} {}", line.join(", "));
    }
    if evidence {
        println!(
            "alternatives right: bic-global {}, chi2 1e-3 {}, gaic-global {}, bic+labels {}, gaic-seq (chosen) {}, spectral {} of {total}",
            alt_right[0], alt_right[1], alt_right[2], alt_right[3], alt_right[4], alt_right[5]
        );
    }
}

/// The counts other criteria choose from the same evidence.
fn alternatives(ev: &CountEvidence) -> [usize; 6] {
    let s2 = ev.noise.sigma_px.powi(2).max(f64::MIN_POSITIVE);
    let m = ev.subspace_parameters();
    let ln_n = ((ev.rows * ev.tracks) as f64).ln();
    let argmin = |f: &dyn Fn(&asfm_segment::CountStep) -> f64| -> usize {
        ev.steps
            .iter()
            .min_by(|a, b| f(a).total_cmp(&f(b)))
            .map_or(1, |s| s.k)
    };
    let bic_global = argmin(&|s| ev.bic(s));
    let gaic = argmin(&|s| s.rss / s2 + 2.0 * m * s.segments as f64);
    let bic_labels = argmin(&|s| ev.bic(s) + 2.0 * ev.tracks as f64 * (s.k as f64).ln());
    // χ²: accept the next count while its drop in RSS/σ² beats the 1e-3 quantile of χ²_m
    let mut chi2 = 1;
    for w in ev.steps.windows(2) {
        let extra = (w[1].segments as f64 - w[0].segments as f64).max(1.0);
        let q = asfm_types::stats::chi2_quantile((m * extra) as usize, 1e-3);
        if (w[0].rss - w[1].rss) / s2 > q {
            chi2 = w[1].k;
        } else {
            break;
        }
    }
    let _ = ln_n;
    [bic_global, chi2, gaic, bic_labels, ev.chosen, ev.spectral]
}
