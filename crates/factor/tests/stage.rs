//! The `factor` stage on simulated affine tracks (the hand), with an oracle segmentation.

use asfm_factor::stage::{Input, Params, run};
use asfm_factor::{Error, HierarchyParams, MetricFrom, hand_experiment_with};
use asfm_sim::hand::{HandParams, simulate};
use asfm_types::{Artifact, NoProgress, Segmentation};

fn oracle(point_part: &[usize], segments: usize) -> Segmentation {
    Segmentation {
        labels: point_part.iter().map(|&k| Some(k)).collect(),
        segments,
        main_body: Some(0),
        method: "oracle".into(),
    }
}

#[test]
fn every_hand_part_factorizes_exactly_without_noise() {
    let sim = simulate(&HandParams::default()).unwrap();
    let seg = oracle(&sim.truth.point_part, 16);
    let input = Input {
        observations: &sim.observations,
        segmentation: &seg,
    };
    let out = run(&input, &Params::default(), &NoProgress).unwrap();
    out.validate().unwrap();
    assert_eq!(out.segments.len(), 16);
    for s in &out.segments {
        assert!(s.rms_px < 1e-8, "segment {} rms {}", s.segment, s.rms_px);
        assert_eq!(s.rank, 3, "segment {}", s.segment);
        assert_eq!(s.points, seg.members(s.segment));
    }
    // articulated parts are not independent: the total rank is below 4 × 16 but above 4
    assert!(
        out.total_rank > 4 && out.total_rank < 64,
        "total rank {}",
        out.total_rank
    );
}

#[test]
fn segments_with_holes_go_through_the_missing_data_solver() {
    let p = HandParams {
        self_occlusion: true,
        noise_px: 0.0,
        ..HandParams::default()
    };
    let sim = simulate(&p).unwrap();
    let seg = oracle(&sim.truth.point_part, 16);
    let input = Input {
        observations: &sim.observations,
        segmentation: &seg,
    };
    let out = run(&input, &Params::default(), &NoProgress).unwrap();
    assert!(!out.segments.is_empty(), "every segment was skipped");
    let rms: Vec<f64> = out.segments.iter().map(|s| s.rms_px).collect();
    // back-face occlusion leaves each point a contiguous run of frames; the rigid fill is exact
    // on most parts, and never worse than a pixel on noise-free data
    let exact = rms.iter().filter(|&&r| r < 1e-6).count();
    assert!(
        exact * 4 >= 3 * rms.len(),
        "only {exact} of {} parts exact: {rms:?}",
        rms.len()
    );
    assert!(rms.iter().all(|&r| r < 1.0), "{rms:?}");
}

#[test]
fn bad_params_and_mismatched_inputs_are_named() {
    let sim = simulate(&HandParams {
        frames: 6,
        ..HandParams::default()
    })
    .unwrap();
    let seg = oracle(&sim.truth.point_part[..10], 16);
    let input = Input {
        observations: &sim.observations,
        segmentation: &seg,
    };
    assert!(matches!(
        run(&input, &Params::default(), &NoProgress),
        Err(Error::BadInput(_))
    ));
    let bad = Params {
        min_points: 3,
        ..Params::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("min_points"), "{e}");
    let toml_like = serde_json::to_string(&Params::default()).unwrap();
    let back: Params = serde_json::from_str(&toml_like).unwrap();
    assert_eq!(back, Params::default());
}

#[test]
fn orthonormality_upgrade_is_exact_on_the_noise_free_hand() {
    // the seed's own metric upgrade (appendix) instead of the model alignment
    let hp = HierarchyParams {
        metric: MetricFrom::Orthonormality,
        ..HierarchyParams::default()
    };
    let rep = asfm_factor::hand::hand_experiment_params(&HandParams::default(), &hp, true).unwrap();
    for a in &rep.angles {
        assert!(
            a.rmse_deg < 1e-6,
            "{} {}: {}°",
            a.finger,
            a.angle,
            a.rmse_deg
        );
    }
    let _ = hand_experiment_with;
}

/// Evaluate's `factor.*` scores for the factor stage's output on the simulated hand.
fn evaluated(noise_px: f64) -> asfm_types::Evaluation {
    let sim = simulate(&HandParams {
        noise_px,
        ..HandParams::default()
    })
    .unwrap();
    let truth = sim.truth.ground_truth();
    let seg = oracle(&sim.truth.point_part, 16);
    let input = Input {
        observations: &sim.observations,
        segmentation: &seg,
    };
    let fac = run(&input, &Params::default(), &NoProgress).unwrap();
    let timings = Default::default();
    let ev_input = asfm_metrics::Input {
        truth: Some(&truth),
        segmentation: Some(&seg),
        factor: Some(&fac),
        ..asfm_metrics::Input::new(&sim.observations, &timings)
    };
    let params = asfm_metrics::Params {
        workspace: false,
        ..asfm_metrics::Params::default()
    };
    asfm_metrics::run(&ev_input, &params, &NoProgress).unwrap()
}

#[test]
fn evaluate_scores_the_factorized_shapes_against_the_truth() {
    let ev = evaluated(0.0);
    assert_eq!(ev.get("factor.segments"), Some(16.0));
    let e3d = ev.get("factor.e3d").unwrap();
    eprintln!(
        "noise-free hand: factor.e3d {e3d:.2e}, mirrored {:?}",
        ev.get("factor.mirrored_segments")
    );
    assert!(e3d < 1e-9, "noise-free factor.e3d {e3d}");
    assert!(ev.get("factor.e3d_worst_segment").unwrap() < 1e-9);
    assert_eq!(ev.get("segmentation.ari"), Some(1.0));
    // with noise the shape error grows but stays small: 0.5 px on a hand of about 1 000 px
    let ev = evaluated(0.5);
    let e3d = ev.get("factor.e3d").unwrap();
    eprintln!(
        "σ = 0.5 px: factor.e3d {e3d:.4}, worst segment {:.4}",
        ev.get("factor.e3d_worst_segment").unwrap()
    );
    assert!(e3d > 1e-6 && e3d < 0.05, "factor.e3d {e3d} at σ = 0.5 px");
}

#[test]
fn degenerate_segments_are_skipped_with_a_message_not_a_panic() {
    use std::sync::Mutex;
    struct Log(Mutex<Vec<String>>);
    impl asfm_types::Progress for Log {
        fn message(&self, m: &str) {
            self.0.lock().unwrap().push(m.to_string());
        }
    }
    let sim = simulate(&HandParams::default()).unwrap();
    let mut tracks = sim.observations.tracks.clone();
    // part 2's points all on one image line in every frame: rank-deficient (coplanar) data
    let cols: Vec<usize> = (0..tracks.points())
        .filter(|&p| sim.truth.point_part[p] == 2)
        .collect();
    for f in 0..tracks.frames() {
        let a = tracks.get(f, cols[0]).unwrap();
        let b = tracks.get(f, cols[1]).unwrap();
        for (j, &c) in cols.iter().enumerate() {
            let s = j as f64 * 0.1;
            tracks.set(f, c, [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]);
        }
    }
    let mut labels: Vec<Option<usize>> = sim.truth.point_part.iter().map(|&k| Some(k)).collect();
    // segment 16 has three points only
    for l in labels.iter_mut().take(3) {
        *l = Some(16);
    }
    let seg = Segmentation {
        labels,
        segments: 17,
        main_body: Some(0),
        method: "oracle".into(),
    };
    let obs = asfm_types::Observations {
        tracks,
        ..sim.observations.clone()
    };
    let input = Input {
        observations: &obs,
        segmentation: &seg,
    };
    let log = Log(Mutex::new(Vec::new()));
    let out = run(&input, &Params::default(), &log).unwrap();
    let kept: Vec<usize> = out.segments.iter().map(|s| s.segment).collect();
    assert!(
        !kept.contains(&2),
        "the collinear segment was kept: {kept:?}"
    );
    assert!(
        !kept.contains(&16),
        "the three-point segment was kept: {kept:?}"
    );
    assert_eq!(kept.len(), 15, "{kept:?}");
    let log = log.0.into_inner().unwrap();
    assert!(
        log.iter()
            .any(|m| m.contains("segment 2") && m.contains("rank")),
        "{log:?}"
    );
    assert!(log.iter().any(|m| m.contains("segment 16")), "{log:?}");
}
