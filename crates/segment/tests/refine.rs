//! The k-motions refinement (step 5, `refine_labels`): from the truth's parts as labels, a
//! point put into a wrong segment goes back to its part, a moving point put into the main body
//! leaves it, and points whose two candidate segments move alike (one part split in two) stay.
mod common;
use asfm_segment::{Input, Params, refine_labels};
use common::*;

/// A reduced fly-by scene, its truth rayspace (0.02 units of noise: the rayspace only starts
/// the motion fits) and the truth's parts as labels (root part = main body 0, the others
/// `1..`), points seen in fewer than 5 frames unlabelled.
struct Case {
    scene: asfm_sim::Output,
    rs: asfm_types::RaySpace,
    labels: Vec<Option<usize>>,
}

fn case() -> Case {
    let sim = asfm_sim::Params {
        route: asfm_sim::Route::Flyby,
        frames: 40,
        points: 700,
        ..asfm_sim::Params::default()
    };
    let scene = sim_scene(&sim);
    let rs = truth_rayspace(&scene.observations, &scene.truth, 0.02, 5);
    let truth = &scene.truth;
    let root = truth.root_part;
    let labels = (0..scene.observations.points())
        .map(|p| {
            let t = truth.point_part[p];
            (scene.observations.tracks.track_len(p) >= 5).then_some(if t == root {
                0
            } else if t < root {
                t + 1
            } else {
                t
            })
        })
        .collect();
    Case { scene, rs, labels }
}

impl Case {
    fn refine(&self, labels: &[Option<usize>]) -> asfm_segment::Refinement {
        let input = Input {
            observations: &self.scene.observations,
            rayspace: Some(&self.rs),
        };
        refine_labels(&input, &Params::default(), labels, Some(0)).expect("refinement runs")
    }

    /// The labelled points of `label`, longest tracks first (then by index).
    fn longest(&self, label: usize) -> Vec<usize> {
        let obs = &self.scene.observations;
        let mut pts: Vec<usize> = (0..obs.points())
            .filter(|&p| self.labels[p] == Some(label))
            .collect();
        pts.sort_by_key(|&p| (std::cmp::Reverse(obs.tracks.track_len(p)), p));
        pts
    }
}

/// The moving part labels with the most points, largest first.
fn moving_labels(labels: &[Option<usize>]) -> Vec<usize> {
    let segments = labels.iter().flatten().max().map_or(0, |m| m + 1);
    let mut sizes: Vec<(usize, usize)> = (1..segments)
        .map(|s| (labels.iter().filter(|&&l| l == Some(s)).count(), s))
        .collect();
    sizes.sort_by(|a, b| b.cmp(a));
    sizes.into_iter().map(|(_, s)| s).collect()
}

#[test]
fn a_point_put_into_another_part_goes_back() {
    let c = case();
    let parts = moving_labels(&c.labels);
    let (a, b) = (parts[0], parts[1]);
    // Three long tracks of part a labelled b, three of b labelled a.
    let from_a: Vec<usize> = c.longest(a).into_iter().take(3).collect();
    let from_b: Vec<usize> = c.longest(b).into_iter().take(3).collect();
    let mut labels = c.labels.clone();
    for &p in &from_a {
        labels[p] = Some(b);
    }
    for &p in &from_b {
        labels[p] = Some(a);
    }
    let r = c.refine(&labels);
    // A reference point of each part that was not touched.
    let ref_a = c.longest(a)[5];
    let ref_b = c.longest(b)[5];
    for &p in &from_a {
        assert_eq!(
            r.labels[p], r.labels[ref_a],
            "point {p} of part label {a} was put into {b} and did not go back (moves {:?})",
            r.moves
        );
    }
    for &p in &from_b {
        assert_eq!(
            r.labels[p], r.labels[ref_b],
            "point {p} of part label {b} was put into {a} and did not go back (moves {:?})",
            r.moves
        );
    }
    assert_ne!(r.labels[ref_a], r.labels[ref_b]);
    // The pixel noise estimated from the main body is the simulation's 0.5 px.
    assert!(
        (r.sigma_px - 0.5).abs() < 0.05,
        "estimated σ {} px for a 0.5 px simulation",
        r.sigma_px
    );
}

#[test]
fn a_moving_point_put_into_the_main_body_leaves_it() {
    let c = case();
    let part = moving_labels(&c.labels)[0];
    let moved: Vec<usize> = c.longest(part).into_iter().take(3).collect();
    let mut labels = c.labels.clone();
    for &p in &moved {
        labels[p] = Some(0);
    }
    let r = c.refine(&labels);
    assert!(r.has_main_body);
    let reference = c.longest(part)[5];
    for &p in &moved {
        assert_eq!(
            r.labels[p], r.labels[reference],
            "moving point {p} put into the main body stayed there or went elsewhere"
        );
    }
}

#[test]
fn points_stay_when_the_other_segment_moves_alike() {
    let c = case();
    let part = moving_labels(&c.labels)[0];
    let segments = c.labels.iter().flatten().max().map_or(0, |m| m + 1);
    // Split the largest moving part in two by point parity: both halves move alike, so no
    // point has a clearly better segment.
    let mut labels = c.labels.clone();
    let half: Vec<usize> = (0..labels.len())
        .filter(|&p| labels[p] == Some(part) && p % 2 == 1)
        .collect();
    for &p in &half {
        labels[p] = Some(segments);
    }
    let r = c.refine(&labels);
    // The refinement renumbers the segments: compare partitions, not numbers.
    let same = |p: usize, q: usize| r.labels[p] == r.labels[q];
    let even: Vec<usize> = (0..labels.len())
        .filter(|&p| labels[p] == Some(part))
        .collect();
    let (e0, h0) = (even[0], half[0]);
    let crossed = even.iter().filter(|&&p| same(p, h0)).count()
        + half.iter().filter(|&&p| same(p, e0)).count();
    assert!(!same(e0, h0), "the two halves were merged");
    assert_eq!(
        crossed,
        0,
        "{crossed} of {} points changed halves of one rigid part (moves {:?})",
        even.len() + half.len(),
        r.moves
    );
    // And the main body keeps every one of its points.
    for p in 0..labels.len() {
        if labels[p] == Some(0) {
            assert_eq!(
                r.labels[p],
                Some(0),
                "main-body point {p} left the main body"
            );
        }
    }
}

#[test]
fn refinement_rejects_inputs_it_cannot_use() {
    let c = case();
    let input = Input {
        observations: &c.scene.observations,
        rayspace: Some(&c.rs),
    };
    let short = vec![Some(0); 3];
    assert!(refine_labels(&input, &Params::default(), &short, Some(0)).is_err());
    assert!(refine_labels(&input, &Params::default(), &c.labels, Some(99)).is_err());
    let no_rs = Input {
        observations: &c.scene.observations,
        rayspace: None,
    };
    assert!(refine_labels(&no_rs, &Params::default(), &c.labels, Some(0)).is_err());
    let bad = Params {
        refine_alpha: 0.0,
        ..Params::default()
    };
    assert!(matches!(
        refine_labels(&input, &bad, &c.labels, Some(0)),
        Err(asfm_segment::Error::InvalidParam { field, .. }) if field == "refine_alpha"
    ));
    // All unlabelled: nothing to do, nothing moves.
    let none = vec![None; c.labels.len()];
    let r = refine_labels(&input, &Params::default(), &none, None).unwrap();
    assert!(r.labels.iter().all(Option::is_none));
}
