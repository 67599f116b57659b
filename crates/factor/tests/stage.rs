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
