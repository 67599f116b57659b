//! Unit tests of the problem, the Jacobians and the two linear solves.

use super::*;
use crate::problem::BodyProblem;
use nalgebra::{DVector, Vector6};

/// A perturbed state of the cube scene (so residuals and smoothness are not zero).
fn cube_problem(fixed: bool) -> (BodyData, BodyParam) {
    let (obs, _rs, _seg) = testing::cube_scene(6, 0.05, 0.5);
    let pts: Vec<usize> = (0..obs.points()).collect();
    let data = body_data(&obs, &pts, fixed).unwrap();
    let shape = testing::box_shape();
    let poses = testing::turning_poses(6, 0.05);
    let nf = data.frames.len();
    let param = BodyParam {
        rotations: (0..nf)
            .map(|f| so3::exp(&V3::new(0.01 * f as f64, -0.02, 0.015)) * poses[f].rotation)
            .collect(),
        translations: (0..nf)
            .map(|f| poses[f].translation.vector + V3::new(0.05, -0.03 * f as f64, 0.02))
            .collect(),
        shape: shape
            .iter()
            .enumerate()
            .map(|(p, x)| x.coords + V3::new(0.01 * p as f64, -0.02, 0.03))
            .collect(),
        origin_in_body: V3::new(0.3, -0.7, 1.1),
    };
    (data, param)
}

fn problem(data: &BodyData, lambda: f64) -> BodyProblem<'_> {
    BodyProblem {
        data,
        sighting_active: vec![true; data.sightings.len()],
        sighting_usable: vec![true; data.sightings.len()],
        point_active: vec![true; data.points.len()],
        lambda,
        // below ‖d‖ = 1.34 of `cube_problem`, so the bound's residual is exercised
        reference_radius: 0.5,
    }
}

/// Retracts along one coordinate of the dense column layout.
fn nudge(pb: &BodyProblem<'_>, p: &BodyParam, col: usize, h: f64) -> BodyParam {
    let pd = pb.data.pose_dim();
    let nf = if pd > 0 { pb.data.frames.len() } else { 0 };
    let mut st = crate::problem::Step {
        pose: vec![Vector6::zeros(); nf],
        origin: V3::zeros(),
        point: vec![V3::zeros(); pb.data.points.len()],
        predicted: 0.0,
    };
    if col < 6 * nf {
        st.pose[col / 6][col % 6] = h;
    } else if col < pd {
        st.origin[col - 6 * nf] = h;
    } else {
        st.point[(col - pd) / 3][(col - pd) % 3] = h;
    }
    pb.retract(p, &st)
}

#[test]
fn analytic_jacobian_matches_central_differences() {
    for fixed in [false, true] {
        let (data, param) = cube_problem(fixed);
        let pb = problem(&data, 37.0);
        let (e0, j) = pb.dense_jacobian(&param);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for col in 0..j.ncols() {
            let (ep, _) = pb.dense_jacobian(&nudge(&pb, &param, col, h));
            let (em, _) = pb.dense_jacobian(&nudge(&pb, &param, col, -h));
            let fd = (ep - em) / (2.0 * h);
            let err = (&fd - j.column(col)).amax();
            let scale = fd.amax().max(1.0);
            worst = worst.max(err / scale);
            assert!(
                err <= 1e-5 * scale,
                "fixed={fixed}: column {col} of the Jacobian is off by {err} (scale {scale})"
            );
        }
        assert!(!e0.is_empty() && worst.is_finite());
        // The residual vector squared is the cost.
        assert!((e0.norm_squared() - pb.cost(&param)).abs() <= 1e-9 * pb.cost(&param));
    }
}

/// The reference point's bound adds `λ (F − 1)(‖d‖ − ρ)³ / ρ` to the cost outside the ball
/// of radius ρ and nothing inside.
#[test]
fn reference_point_bound_penalizes_only_outside() {
    let (data, param) = cube_problem(false);
    let mut pb = problem(&data, 7.0);
    let bounded = pb.cost(&param);
    pb.reference_radius = f64::INFINITY;
    let free = pb.cost(&param);
    let excess = param.origin_in_body.norm() - 0.5;
    let expect = 7.0 * (data.frames.len() - 1) as f64 * excess.powi(3) / 0.5;
    assert!(
        ((bounded - free) - expect).abs() <= 1e-9 * expect,
        "penalty {} vs {expect}",
        bounded - free
    );
    pb.reference_radius = 2.0; // ‖d‖ = 1.34 inside
    assert_eq!(pb.cost(&param), free);
}

#[test]
fn schur_and_dense_steps_agree() {
    for fixed in [false, true] {
        let (data, param) = cube_problem(fixed);
        let mut pb = problem(&data, 12.0);
        pb.sighting_active[3] = false;
        pb.point_active[5] = false;
        let n = pb.normal(&param);
        for mu in [1e-6, 1e-2, 10.0] {
            let s1 = pb.step_schur(&n, mu).unwrap();
            let s2 = pb.step_dense(&n, mu).unwrap();
            let flat = |s: &crate::problem::Step| {
                DVector::from_iterator(
                    s.pose.len() * 6 + 3 + s.point.len() * 3,
                    s.pose
                        .iter()
                        .flat_map(|v| v.iter().copied())
                        .chain(s.origin.iter().copied())
                        .chain(s.point.iter().flat_map(|v| v.iter().copied())),
                )
            };
            let (a, b) = (flat(&s1), flat(&s2));
            let (c1, x1, p1, p2) = (&s1.pose, &s1.point, s1.predicted, s2.predicted);
            let diff = (&a - &b).amax();
            assert!(
                diff <= 1e-8 * a.amax().max(1e-12),
                "fixed={fixed}, mu={mu}: steps differ by {diff}"
            );
            assert!(
                (p1 - p2).abs() <= 1e-8 * p1.abs().max(1e-12),
                "predicted {p1} vs {p2}"
            );
            assert!(p1 > 0.0, "the step must predict a decrease");
            if !fixed {
                // The centroid gauge holds: the used points' steps sum to zero.
                let sum: V3 = x1
                    .iter()
                    .enumerate()
                    .filter(|(p, _)| pb.point_active[*p])
                    .map(|(_, x)| *x)
                    .sum();
                assert!(
                    sum.norm() <= 1e-9 * a.amax(),
                    "centroid moves by {}",
                    sum.norm()
                );
                // The first frame's rotation is pinned.
                assert_eq!(c1[0].fixed_rows::<3>(0).norm(), 0.0);
            }
        }
    }
}

#[test]
fn params_validate_names_the_bad_field() {
    assert!(Params::default().validate().is_ok());
    let p = Params {
        gamma_f: 0.5,
        ..Default::default()
    };
    match p.validate() {
        Err(Error::InvalidParam { field, .. }) => assert_eq!(field, "gamma_f"),
        other => panic!("expected gamma_f to be rejected, got {other:?}"),
    }
    let p = Params {
        smoothness_max_ratio: 0.01,
        ..Default::default()
    };
    assert!(matches!(
        p.validate(),
        Err(Error::InvalidParam {
            field: "smoothness_max_ratio",
            ..
        })
    ));
}

#[test]
fn params_round_trip_through_serde_defaults() {
    let p: Params = serde_json_like_default();
    assert_eq!(p, Params::default());
}

/// Deserializing an empty map gives the defaults (`#[serde(default)]`).
fn serde_json_like_default() -> Params {
    use serde::de::value::{Error as DeError, MapDeserializer};
    let empty: Vec<(String, String)> = vec![];
    let de = MapDeserializer::<_, DeError>::new(empty.into_iter());
    Params::deserialize(de).unwrap()
}

/// The range test (γr) uses the median and the median absolute deviation: three points at
/// 10⁵ units among 26 (points seen along nearly parallel rays on a short arc) are rejected,
/// the others kept. With the mean and standard deviation the far points inflate the limit to
/// beyond themselves.
#[test]
fn range_test_rejects_a_few_far_points() {
    let (data, mut param) = cube_problem(false);
    let mut pb = problem(&data, 1.0);
    let far = [4usize, 11, 19];
    // Far behind the body as the orbiting cameras see it (in front of every camera).
    for (i, &p) in far.iter().enumerate() {
        let a = 0.5 + 0.15 * i as f64;
        let in_w = -1e5 * V3::new(a.cos(), a.sin(), 0.2);
        param.shape[p] = param.rotations[0].inverse() * in_w;
    }
    let params = Params {
        gamma_f: 1e12, // no sighting is rejected: only the range test acts
        ..Params::default()
    };
    assert!(
        pb.sighting_errors(&param).iter().all(|e| e.is_some()),
        "a far point fell behind a camera: the test would not isolate the range test"
    );
    let mut limit = None;
    reject(&mut pb, &mut param, &params, 3, &mut limit, &[]);
    for p in 0..data.points.len() {
        assert_eq!(
            pb.point_active[p],
            !far.contains(&p),
            "point {p}: active {} (range limit {limit:?})",
            pb.point_active[p]
        );
    }
}
