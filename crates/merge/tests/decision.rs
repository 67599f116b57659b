//! The order of evidence in a merge trial (stage version 14), with a fitter whose answers are
//! known: a pair that passes at a start is accepted without a probe, a pair that does not is
//! probed and then tried in full, and only accepted unions are fitted further.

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

#[test]
fn a_pair_passing_at_a_start_is_accepted_without_a_probe() {
    // Four segments of 30 points: two of part 0, two of part 1.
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
    assert_eq!(merged.segmentation.segments, 2, "{:#?}", merged.log);
    let calls = fitter.calls.lock().unwrap().clone();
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
        } else {
            // Two parts: the start fails, the probe fails, the trial decides; the ratio
            // (100) is far above `refit_below`, so nothing is refitted.
            assert_eq!(t.basis, TrialBasis::Trial, "{t:?}");
            assert_eq!(t.decision, MergeDecision::Rejected, "{t:?}");
        }
    }
    let count = |e: Effort| calls.iter().filter(|(_, x)| *x == e).count();
    let rejected = merged
        .log
        .iter()
        .filter(|t| t.decision == MergeDecision::Rejected)
        .count();
    // One probe and one rest per rejected pair; one trial per merge (the accepted union's
    // body, from its passing side); one final refit per union.
    assert_eq!(count(Effort::Probe), rejected, "{calls:?}");
    assert_eq!(count(Effort::Rest), rejected, "{calls:?}");
    assert_eq!(count(Effort::Trial), 2, "{calls:?}");
    assert_eq!(count(Effort::Final), 2, "{calls:?}");
}
