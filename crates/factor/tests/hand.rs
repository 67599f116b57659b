//! Seed 000's hand experiment: the hierarchical factorization recovers the joint angles.
//!
//! Tolerances: the 1° per index-finger angle (seed 000 Table 2), at σ = 0 and 0.5 px,
//! with and without the 1-/2-DOF projection, for both metric upgrades; noise-free data must
//! be exact to rounding.

use asfm_factor::hand::hand_experiment_params;
use asfm_factor::hierarchy::{ArticulatedPart, hierarchical_factorization};
use asfm_factor::{
    Error, HierarchyParams, LowRankParams, MetricFrom, Refine, RefineParams, hand_experiment,
    hand_experiment_with,
};
use asfm_sim::hand::{HandParams, simulate};

const INDEX: [&str; 4] = ["mcp_abduction", "mcp_flexion", "pip_flexion", "dip_flexion"];

fn hierarchy(metric: MetricFrom, mode: Refine, seed: u64) -> HierarchyParams {
    HierarchyParams {
        metric,
        refine: RefineParams {
            mode,
            ..RefineParams::default()
        },
        missing: LowRankParams {
            restarts: 5,
            seed,
            ..LowRankParams::default()
        },
        ..HierarchyParams::default()
    }
}

#[test]
fn noise_free_hand_angles_are_exact_for_every_upgrade_and_refinement() {
    for metric in [MetricFrom::Orthonormality, MetricFrom::Model] {
        for mode in [Refine::Off, Refine::Rotations, Refine::JointAngles] {
            for project in [false, true] {
                let rep = hand_experiment_params(
                    &HandParams::default(),
                    &hierarchy(metric, mode, 0),
                    project,
                )
                .unwrap();
                assert_eq!(rep.angles.len(), 21);
                for a in &rep.angles {
                    assert!(
                        a.rmse_deg < 1e-6,
                        "{} {} rmse {}° at σ = 0 ({metric:?}, {mode:?}, project {project})",
                        a.finger,
                        a.angle,
                        a.rmse_deg
                    );
                }
                assert!(
                    rep.reprojection_rms_px < 1e-7,
                    "reprojection {} px ({metric:?}, {mode:?})",
                    rep.reprojection_rms_px
                );
                assert!(
                    rep.link_gap_px < 1e-7,
                    "linked ends gap {}",
                    rep.link_gap_px
                );
            }
        }
    }
}

#[test]
fn index_finger_within_one_degree_at_half_a_pixel_both_upgrades() {
    for metric in [MetricFrom::Orthonormality, MetricFrom::Model] {
        for project in [false, true] {
            for seed in [0, 1, 3] {
                let p = HandParams {
                    noise_px: 0.5,
                    seed,
                    ..HandParams::default()
                };
                let rep = hand_experiment_params(
                    &p,
                    &hierarchy(metric, Refine::Rotations, seed),
                    project,
                )
                .unwrap();
                for name in INDEX {
                    let a = rep.get("index", name).unwrap();
                    assert!(
                        a.rmse_deg <= 1.0,
                        "index {name}: rmse {:.3}° > 1° (σ = 0.5 px, seed {seed}, {metric:?}, \
                         project {project})",
                        a.rmse_deg
                    );
                    assert!(
                        a.rom_deg > 1.0,
                        "index {name} barely moves: rom {}",
                        a.rom_deg
                    );
                }
            }
        }
    }
}

#[test]
fn the_default_experiment_is_the_orthonormality_upgrade_with_refinement() {
    let rep = hand_experiment(0.5, 38, 0, true).unwrap();
    assert_eq!(rep.metric, MetricFrom::Orthonormality);
    assert_eq!(rep.refine, Refine::Rotations);
    for name in INDEX {
        let a = rep.get("index", name).unwrap();
        assert!(a.rmse_deg <= 1.0, "index {name}: {:.3}°", a.rmse_deg);
    }
}

#[test]
fn refined_reprojection_error_matches_the_noise_level() {
    // a correct model fitted by least squares leaves σ·sqrt((n − d)/n); the hierarchical
    // solve alone leaves more (its linked-ends origins carry the parents' errors)
    for mode in [Refine::Rotations, Refine::JointAngles] {
        let p = HandParams {
            noise_px: 0.5,
            seed: 3,
            ..HandParams::default()
        };
        let rep = hand_experiment_params(&p, &hierarchy(MetricFrom::Orthonormality, mode, 3), true)
            .unwrap();
        let expected = rep.expected_rms_px.unwrap();
        assert!(
            (rep.reprojection_rms_px / expected - 1.0).abs() < 0.05,
            "{mode:?}: refined rms {} px vs expected {expected} px",
            rep.reprojection_rms_px
        );
        assert!(
            rep.factorization_rms_px > rep.reprojection_rms_px,
            "the refinement must not raise the error: {} -> {}",
            rep.factorization_rms_px,
            rep.reprojection_rms_px
        );
    }
}

#[test]
fn projection_onto_the_joint_dof_does_not_hurt_on_average() {
    let mean = |p| {
        let r = hand_experiment(1.0, 38, 3, p).unwrap();
        r.angles.iter().map(|a| a.rmse_deg).sum::<f64>() / r.angles.len() as f64
    };
    let (plain, projected) = (mean(false), mean(true));
    assert!(
        projected <= plain * 1.05,
        "projected {projected}° vs plain {plain}°"
    );
}

#[test]
fn self_occlusion_with_enough_points_per_part_stays_within_one_degree() {
    // back-face culling hides about half of every phalanx, mostly the same half all along:
    // with 30 points per part every part keeps enough; the holes go through the
    // missing-data fill and the bridged frames
    for seed in [0, 1] {
        let p = HandParams {
            self_occlusion: true,
            points_per_part: 30,
            noise_px: 0.5,
            seed,
            ..HandParams::default()
        };
        let rep = hand_experiment_with(&p, true).unwrap();
        assert!(rep.self_occlusion);
        for name in INDEX {
            let a = rep.get("index", name).unwrap();
            assert!(
                a.rmse_deg <= 1.0,
                "index {name}: {:.3}° with self-occlusion (seed {seed})",
                a.rmse_deg
            );
        }
    }
}

fn hand_parts(params: &HandParams) -> (asfm_sim::hand::HandOutput, Vec<ArticulatedPart>) {
    let sim = simulate(params).unwrap();
    let t = &sim.truth;
    let parts = asfm_factor::hand::articulated_parts(t);
    (sim, parts)
}

#[test]
fn degenerate_parts_are_clear_errors() {
    let (sim, parts) = hand_parts(&HandParams::default());
    let tracks = &sim.observations.tracks;
    let hp = HierarchyParams::default();
    // fewer than four points in a part
    let mut few = parts.clone();
    few[5].columns.truncate(3);
    few[5].model_points.truncate(3);
    let e = hierarchical_factorization(tracks, &few, &hp).unwrap_err();
    assert!(
        matches!(e, Error::Degenerate(_)) && e.to_string().contains("four"),
        "{e}"
    );
    // coplanar model points
    let mut flat = parts.clone();
    for p in flat[3].model_points.iter_mut() {
        p.z = 0.0;
    }
    let e = hierarchical_factorization(tracks, &flat, &hp).unwrap_err();
    assert!(e.to_string().contains("coplanar"), "{e}");
    // coplanar data: a part whose tracked points are coplanar (rank-deficient matrix)
    let mut flat_data = tracks.clone();
    let pr = &parts[2];
    for f in 0..tracks.frames() {
        for (j, &c) in pr.columns.iter().enumerate() {
            // every point of part 2 moved onto the image of its first three points' plane
            let (a, b, d) = (pr.columns[0], pr.columns[1], pr.columns[2]);
            let (ua, ub, ud) = (
                tracks.get(f, a).unwrap(),
                tracks.get(f, b).unwrap(),
                tracks.get(f, d).unwrap(),
            );
            let (s, t) = ((j % 3) as f64 * 0.4, (j % 4) as f64 * 0.3);
            flat_data.set(
                f,
                c,
                [
                    ua[0] + s * (ub[0] - ua[0]) + t * (ud[0] - ua[0]),
                    ua[1] + s * (ub[1] - ua[1]) + t * (ud[1] - ua[1]),
                ],
            );
        }
    }
    let e = hierarchical_factorization(&flat_data, &parts, &hp).unwrap_err();
    assert!(
        matches!(e, Error::Degenerate(_)) && e.to_string().contains("rank"),
        "{e}"
    );
    // a part hidden in one frame is bridged from its neighbours, not an error ...
    let mut hidden = tracks.clone();
    for &c in &parts[7].columns {
        hidden.clear(10, c);
    }
    let m = hierarchical_factorization(&hidden, &parts, &hp).unwrap();
    assert!(
        m[7].cam_from_part
            .iter()
            .all(|r| r.iter().all(|x| x.is_finite()))
    );
    // ... but a part shown in only two frames cannot be factorized (its points, seen in
    // fewer than three frames, are dropped)
    let mut gone = tracks.clone();
    for f in 2..tracks.frames() {
        for &c in &parts[7].columns {
            gone.clear(f, c);
        }
    }
    let e = hierarchical_factorization(&gone, &parts, &hp).unwrap_err();
    assert!(matches!(e, Error::Degenerate(_)), "{e}");
    assert!(e.to_string().contains("ring_proximal"), "{e}");
    // ... and one with four points in only two frames (three elsewhere, in turn) neither
    let mut sparse = tracks.clone();
    for f in 2..tracks.frames() {
        let n = parts[7].columns.len();
        for (j, &c) in parts[7].columns.iter().enumerate() {
            // a window of three points that moves along the part
            if (j + n - f % n) % n >= 3 {
                sparse.clear(f, c);
            }
        }
    }
    for f in 2..tracks.frames() {
        let shown = parts[7]
            .columns
            .iter()
            .filter(|&&c| sparse.is_visible(f, c))
            .count();
        assert!(shown < 4, "frame {f} shows {shown}");
    }
    let e = hierarchical_factorization(&sparse, &parts, &hp).unwrap_err();
    assert!(
        matches!(e, Error::Degenerate(_)) && e.to_string().contains("only 2 frames"),
        "{e}"
    );
    // parents must come first
    let mut bad = parts.clone();
    bad[1].parent = Some(9);
    assert!(matches!(
        hierarchical_factorization(tracks, &bad, &hp),
        Err(Error::BadInput(_))
    ));
}

#[test]
fn self_occlusion_at_twelve_points_per_part_never_panics() {
    // with 12 points some phalanges keep three or four visible points all along: the result
    // may be poor or a clean error, never a panic or a non-finite angle
    for seed in [0, 1] {
        let p = HandParams {
            self_occlusion: true,
            seed,
            ..HandParams::default()
        };
        match hand_experiment_with(&p, true) {
            Ok(rep) => assert!(rep.angles.iter().all(|a| a.rmse_deg.is_finite())),
            Err(e) => assert!(matches!(e, Error::Degenerate(_)), "{e}"),
        }
    }
}
