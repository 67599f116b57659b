//! The order of evidence in a merge trial (stage version 14), with a fitter whose answers are
//! known: a pair that passes at a start is accepted without a probe, a pair that does not is
//! probed and then tried in full, and only accepted unions are fitted further; a pair that
//! holds a clearly rejected pair is rejected without a fit (stage version 16).

use asfm_merge::reassign::PointScore;
use asfm_merge::{Effort, Fitter, Params, merge_with};
use asfm_types::geom::{Iso3, P3};
use asfm_types::{
    MergeDecision, NoProgress, PointIdx, Progress, RigidBodies, RigidBody, Segmentation, TrialBasis,
};
use std::sync::Mutex;

/// Points of two rigid parts; a body explains its own part's points at 1 px² and the other
/// part's at 100 px², whatever was fitted.
struct KnownFitter {
    part: Vec<usize>,
    /// The noise σ the fitter reports: a body's own cost (1 px²) is at the noise level with
    /// σ = 0.82 px (`2σ² (1 − h)` with h = 0.25 here), far above it with σ = 0.5 px.
    noise: Option<f64>,
    /// Every fit asked for: (points, effort).
    calls: Mutex<Vec<(usize, Effort)>>,
}

const SIGHTINGS: usize = 10;

impl KnownFitter {
    fn majority(&self, points: &[PointIdx]) -> usize {
        let ones = points.iter().filter(|&&p| self.part[p] == 1).count();
        usize::from(2 * ones > points.len())
    }

    fn body(&self, segment: usize, points: &[PointIdx]) -> RigidBody {
        let major = self.majority(points);
        let n = points.len();
        RigidBody {
            segment,
            frames: (0..SIGHTINGS).collect(),
            w_from_body: vec![Iso3::identity(); SIGHTINGS],
            points: points.to_vec(),
            // On a line, one unit apart: every pair of segments touches.
            shape_in_body: points
                .iter()
                .map(|&p| P3::new(p as f64, 0.0, 0.0))
                .collect(),
            inlier: vec![true; n],
            point_rms_px: points
                .iter()
                .map(|&p| if self.part[p] == major { 1.0 } else { 10.0 })
                .collect(),
            cost: 1.0,
            reprojection_rms_px: 1.0,
            smoothness_weight: 0.0,
            iterations: 1,
            rejected_sightings: Vec::new(),
            residual_count: 2 * n * SIGHTINGS,
        }
    }
}

impl Fitter for KnownFitter {
    fn fit(
        &self,
        component: usize,
        points: &[PointIdx],
        _fixed_in_world: bool,
        effort: Effort,
        _progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        self.calls.lock().unwrap().push((points.len(), effort));
        Ok(self.body(component, points))
    }

    fn normalized_cost(&self, body: &RigidBody) -> f64 {
        body.point_rms_px.iter().map(|r| r * r).sum::<f64>() / body.points.len() as f64
    }

    fn noise_px(&self) -> Option<f64> {
        self.noise
    }

    fn sighting_count(&self, _p: PointIdx) -> Option<usize> {
        Some(SIGHTINGS)
    }

    fn score_point(&self, body: &RigidBody, p: PointIdx) -> Option<PointScore> {
        // A residual scale whose mean square per sighting is 1 px² (own part) or 100 px².
        let n = SIGHTINGS as f64;
        let ms = if self.part[p] == self.majority(&body.points) {
            1.0
        } else {
            100.0
        };
        Some(PointScore {
            rms_px: (ms * n / (2.0 * n - 3.0)).sqrt(),
            coverage: 1.0,
            sightings: SIGHTINGS,
            position: asfm_types::geom::P3::origin(),
            position_var_per_px2: 0.0,
        })
    }
}

/// Four segments of 30 points, two of part 0 and two of part 1, merged with a fitter that
/// reports noise `noise`; the log and the fits asked for.
fn four_segments(noise: Option<f64>) -> (asfm_types::Merged, Vec<(usize, Effort)>, Params) {
    let part: Vec<usize> = (0..120).map(|p| p / 60).collect();
    let labels: Vec<Option<usize>> = (0..120).map(|p| Some(p / 30)).collect();
    let seg = Segmentation {
        labels,
        segments: 4,
        main_body: None,
        method: "test".into(),
    };
    let fitter = KnownFitter {
        part,
        noise,
        calls: Mutex::new(Vec::new()),
    };
    let bodies = (0..4)
        .map(|s| fitter.body(s, &(30 * s..30 * s + 30).collect::<Vec<_>>()))
        .collect();
    let rigid = RigidBodies {
        bodies,
        failures: Vec::new(),
    };
    let params = Params {
        reassign_rounds: 0,
        ..Params::default()
    };
    let merged = merge_with(120, &seg, &rigid, &params, &fitter, &NoProgress).unwrap();
    let calls = fitter.calls.lock().unwrap().clone();
    (merged, calls, params)
}

#[test]
fn a_clear_rejection_is_not_inherited_from_sides_fitted_above_the_noise() {
    // σ = 0.5 px: the bodies' own cost of 1 px² is twice what a rigid body's fit leaves, so a
    // failed trial between them may be a poor start; the unions of round 1 are fitted.
    let (merged, _, _) = four_segments(Some(0.5));
    assert_eq!(merged.segmentation.segments, 2, "{:#?}", merged.log);
    let later: Vec<_> = merged.log.iter().filter(|t| t.round > 0).collect();
    assert!(!later.is_empty(), "{:#?}", merged.log);
    for t in later {
        assert_eq!(t.basis, TrialBasis::Trial, "{t:?}");
        assert_eq!(t.decision, MergeDecision::Rejected, "{t:?}");
    }
    // Nor without a measured noise.
    let (merged, _, _) = four_segments(None);
    assert!(merged.log.iter().all(|t| t.basis != TrialBasis::Inherited));
}

#[test]
fn a_pair_passing_at_a_start_is_accepted_without_a_probe() {
    // Four segments of 30 points: two of part 0, two of part 1, fitted at the noise.
    let (merged, calls, params) = four_segments(Some(0.82));
    assert_eq!(merged.segmentation.segments, 2, "{:#?}", merged.log);
    for t in &merged.log {
        let same = (t.segments_a[0] < 2) == (t.segments_b[0] < 2);
        if same {
            // Both sides of one part: the other side's points pass under either side's
            // motion, so no fit decides it.
            assert_eq!(t.basis, TrialBasis::Start, "{t:?}");
            assert!(
                matches!(
                    t.decision,
                    MergeDecision::Merged | MergeDecision::Superseded
                ),
                "{t:?}"
            );
        } else if t.round == 0 {
            // Two parts: the start fails, the probe fails, the trial decides; the ratio
            // (100) is far above `refit_below`, so nothing is refitted.
            assert_eq!(t.basis, TrialBasis::Trial, "{t:?}");
            assert_eq!(t.decision, MergeDecision::Rejected, "{t:?}");
        } else {
            // The unions of round 0 against each other: each side holds a side of a pair
            // rejected clearly in round 0, so the pair is rejected without a fit.
            assert_eq!(t.basis, TrialBasis::Inherited, "{t:?}");
            assert_eq!(t.decision, MergeDecision::Rejected, "{t:?}");
            assert!(t.cost_union >= params.refit_below, "{t:?}");
        }
    }
    assert!(
        merged.log.iter().any(|t| t.basis == TrialBasis::Inherited),
        "{:#?}",
        merged.log
    );
    let count = |e: Effort| calls.iter().filter(|(_, x)| *x == e).count();
    let fitted_rejections = merged
        .log
        .iter()
        .filter(|t| t.decision == MergeDecision::Rejected && t.basis == TrialBasis::Trial)
        .count();
    // One probe and one rest per rejected pair that was fitted, none for an inherited one;
    // one trial per merge (the accepted union's body, from its passing side); one final
    // refit per union.
    assert_eq!(count(Effort::Probe), fitted_rejections, "{calls:?}");
    assert_eq!(count(Effort::Rest), fitted_rejections, "{calls:?}");
    assert_eq!(count(Effort::Trial), 2, "{calls:?}");
    assert_eq!(count(Effort::Final), 2, "{calls:?}");
}
