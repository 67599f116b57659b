//! The segment stage on the eight real Hopkins155 sequences shared beside the repository
//! (`../shared/data/hopkins`, or `ASFM_HOPKINS_DIR`): the benchmark protocol (complete tracks,
//! the true number of motions given), each sequence held to a stated tolerance. Skipped, with
//! a message, where the data is not there (a clone without `shared/`).

use asfm_types::NoProgress;
use std::path::PathBuf;

fn data_dir() -> Option<PathBuf> {
    if let Ok(d) = std::env::var("ASFM_HOPKINS_DIR") {
        return Some(PathBuf::from(d));
    }
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/hopkins");
    d.exists().then_some(d)
}

/// Misclassification of the stage on one sequence with `k` segments (unlabeled tracks count
/// as misclassified) and the number of segments found.
fn score(dir: &std::path::Path, name: &str, k: Option<usize>) -> (f64, usize, usize) {
    let mat = dir.join(name).join(format!("{name}_truth.mat"));
    let m = asfm_io::import_mat(&mat).unwrap();
    let truth = m.truth.unwrap();
    let motions = truth.parts.len();
    let params = asfm_segment::Params {
        k: match k {
            Some(k) => asfm_segment::SegmentCount::Fixed(k),
            None => asfm_segment::SegmentCount::AUTO,
        },
        ..asfm_segment::Params::default()
    };
    let seg = asfm_segment::run(
        &asfm_segment::Input {
            observations: &m.observations,
            rayspace: None,
        },
        &params,
        &NoProgress,
    )
    .unwrap();
    let seen = vec![true; m.observations.points()];
    let s = asfm_metrics::segmentation::scores(&seg, &truth, &seen);
    let unlabeled = seg.labels.iter().filter(|l| l.is_none()).count();
    let miscls =
        (s.misclassification * s.points as f64 + unlabeled as f64) / m.observations.points() as f64;
    (miscls, seg.segments, motions)
}

/// The seven sequences RSIM with the k-subspaces refinement segments (measured 0.00-0.65 %),
/// each held to the 2 %, their mean to 1 %.
const SOLVED: [&str; 7] = [
    "1R2RC",
    "1R2TCR",
    "2T3RCR_g12",
    "cars1",
    "cars2B",
    "kanatani1",
    "arm",
];

#[test]
fn hopkins_sequences_with_the_true_count() {
    let Some(dir) = data_dir() else {
        eprintln!("skipped: no Hopkins data beside the repository (../shared/data/hopkins)");
        return;
    };
    let mut total = 0.0;
    for name in SOLVED {
        let truth_k = {
            let mat = dir.join(name).join(format!("{name}_truth.mat"));
            asfm_io::import_mat(&mat)
                .unwrap()
                .truth
                .unwrap()
                .parts
                .len()
        };
        let (m, found, motions) = score(&dir, name, Some(truth_k));
        println!(
            "{name}: {:.2} % misclassified, {found} of {motions} motions",
            100.0 * m
        );
        assert_eq!(found, motions, "{name}");
        assert!(m <= 0.02, "{name}: {:.2} % > 2 %", 100.0 * m);
        total += m;
    }
    let mean = total / SOLVED.len() as f64;
    assert!(mean <= 0.01, "mean {:.2} % > 1 %", 100.0 * mean);
}

/// two_cranes (an articulated crane beside a second one) is the open failure: measured 9.57 %
/// (docs/method/segment.md, section 6). The bound pins today's value so that a change that
/// makes it worse shows; it is not the goal (2 %).
#[test]
fn hopkins_two_cranes_known_failure_does_not_get_worse() {
    let Some(dir) = data_dir() else {
        eprintln!("skipped: no Hopkins data beside the repository (../shared/data/hopkins)");
        return;
    };
    let (m, found, motions) = score(&dir, "two_cranes", Some(3));
    println!("two_cranes: {:.2} % misclassified", 100.0 * m);
    assert_eq!(found, motions);
    assert!(m <= 0.10, "two_cranes: {:.2} %", 100.0 * m);
}

/// `k = auto` (the default spectral count) on the five sequences it segments in well under a
/// second each (the three-motion checkerboards and cars2B take seconds and are measured in
/// docs/method/segment.md, section 6): measured right on the four with two motions
/// (0.00-0.65 % misclassified), each held to 1 %; two_cranes gets 2 of its 3 motions
/// (36.2 %), pinned so that it cannot get worse unseen.
#[test]
fn hopkins_auto_count_on_the_fast_sequences() {
    let Some(dir) = data_dir() else {
        eprintln!("skipped: no Hopkins data beside the repository (../shared/data/hopkins)");
        return;
    };
    for name in ["2T3RCR_g12", "cars1", "kanatani1", "arm"] {
        let (m, found, motions) = score(&dir, name, None);
        println!(
            "{name}: auto {found} of {motions} motions, {:.2} %",
            100.0 * m
        );
        assert_eq!(found, motions, "{name}");
        assert!(m <= 0.01, "{name}: {:.2} % > 1 %", 100.0 * m);
    }
    let (m, found, motions) = score(&dir, "two_cranes", None);
    println!(
        "two_cranes: auto {found} of {motions} motions, {:.2} %",
        100.0 * m
    );
    assert!(found >= 2, "two_cranes: {found} motions");
    assert!(
        found == motions || m <= 0.37,
        "two_cranes: {:.2} %",
        100.0 * m
    );
}

/// The evidence behind `k = auto` on each shared sequence (run with `--ignored --nocapture`).
#[test]
#[ignore]
fn hopkins_auto_evidence() {
    let Some(dir) = data_dir() else {
        return;
    };
    for name in SOLVED.iter().copied().chain(["two_cranes"]) {
        let mat = dir.join(name).join(format!("{name}_truth.mat"));
        let m = asfm_io::import_mat(&mat).unwrap();
        let params = asfm_segment::Params {
            k: asfm_segment::SegmentCount::AUTO,
            count: asfm_segment::CountMethod::Residual,
            ..asfm_segment::Params::default()
        };
        let ev = asfm_segment::affine_count_evidence(&m.observations, &params).unwrap();
        let s2 = ev.noise.sigma_px.powi(2);
        let steps: Vec<String> = ev
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let improved = |c: f64| {
                    ev.steps.get(i + 1).map_or(0, |n| {
                        s.residuals
                            .iter()
                            .zip(&n.residuals)
                            .filter(|(a, b)| **a > c * **b)
                            .count()
                    })
                };
                let imp = format!("next x4 {} x10 {} x30 {}", improved(4.0), improved(10.0), improved(30.0));
                let mut r: Vec<f64> = s.residuals.iter().map(|r| r / (ev.rows - 4) as f64).collect();
                r.sort_by(f64::total_cmp);
                let q = |f: f64| r[((r.len() - 1) as f64 * f) as usize].sqrt();
                format!(
                    "\n   {}:{} {imp} sep {:.2} rss/σ² {:.0} rms q50 {:.3} q90 {:.3} q99 {:.3} max {:.3}",
                    s.k,
                    s.segments,
                    s.separation,
                    s.rss / s2,
                    q(0.5),
                    q(0.9),
                    q(0.99),
                    q(1.0)
                )
            })
            .collect();
        println!(
            "{name}: {} motions, rows {} tracks {} noise {:.3} rank {} k_cap {} spectral {} gaic {} | rss/σ² {}",
            m.truth.unwrap().parts.len(),
            ev.rows,
            ev.tracks,
            ev.noise.sigma_px,
            ev.noise.rank,
            ev.k_cap,
            ev.spectral,
            ev.chosen,
            steps.join("")
        );
    }
}
