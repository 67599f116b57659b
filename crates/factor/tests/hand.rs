//! Seed 000's hand experiment: the hierarchical factorization recovers the joint angles.

use asfm_factor::hierarchy::{ArticulatedPart, JointModel, hierarchical_factorization};
use asfm_factor::{Error, HierarchyParams, hand_experiment, hand_experiment_with};
use asfm_sim::hand::{HandParams, simulate};

const INDEX: [&str; 4] = ["mcp_abduction", "mcp_flexion", "pip_flexion", "dip_flexion"];

#[test]
fn noise_free_hand_angles_are_exact() {
    for project in [false, true] {
        let rep = hand_experiment(0.0, 38, 0, project).unwrap();
        assert_eq!(rep.angles.len(), 21);
        for a in &rep.angles {
            assert!(
                a.rmse_deg < 1e-6,
                "{} {} rmse {}° at σ = 0 (project {project})",
                a.finger,
                a.angle,
                a.rmse_deg
            );
        }
        assert!(
            rep.reprojection_rms_px < 1e-8,
            "{}",
            rep.reprojection_rms_px
        );
        assert!(
            rep.link_gap_px < 1e-8,
            "linked ends gap {}",
            rep.link_gap_px
        );
    }
}

#[test]
fn index_finger_within_one_degree_at_half_a_pixel() {
    for project in [false, true] {
        for seed in [0, 1] {
            let rep = hand_experiment(0.5, 38, seed, project).unwrap();
            for name in INDEX {
                let a = rep.get("index", name).unwrap();
                assert!(
                    a.rmse_deg <= 1.0,
                    "index {name}: rmse {:.3}° > 1° (σ = 0.5 px, seed {seed}, project {project})",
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

fn hand_parts(params: &HandParams) -> (asfm_sim::hand::HandOutput, Vec<ArticulatedPart>) {
    let sim = simulate(params).unwrap();
    let t = &sim.truth;
    let parts = t
        .parts
        .iter()
        .enumerate()
        .map(|(k, hp)| {
            let columns: Vec<usize> = (0..t.point_part.len())
                .filter(|&p| t.point_part[p] == k)
                .collect();
            ArticulatedPart {
                name: hp.name.clone(),
                parent: hp.parent,
                model_points: columns.iter().map(|&p| t.points_in_part[p]).collect(),
                columns,
                joint_in_parent: hp.joint_in_parent,
                base: hp.base.to_rotation_matrix().into_inner(),
                joint: if hp.parent.is_none() {
                    JointModel::Root
                } else {
                    JointModel::Hinge
                },
            }
        })
        .collect();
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
    // a part whose points are all hidden in one frame: an all-missing row
    let mut hidden = tracks.clone();
    for &c in &parts[7].columns {
        hidden.clear(10, c);
    }
    let e = hierarchical_factorization(&hidden, &parts, &hp).unwrap_err();
    assert!(
        matches!(e, Error::Degenerate(_)) && e.to_string().contains("missing"),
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
fn self_occlusion_holes_are_filled_or_refused_cleanly() {
    let p = HandParams {
        self_occlusion: true,
        points_per_part: 12,
        ..HandParams::default()
    };
    match hand_experiment_with(&p, true) {
        Ok(rep) => {
            let a = rep.get("index", "pip_flexion").unwrap();
            assert!(a.rmse_deg.is_finite());
        }
        Err(e) => assert!(matches!(e, Error::Degenerate(_)), "{e}"),
    }
}
