//! The small articulated model the export tests share.
#![allow(dead_code)]

use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{ArticulatedModel, JointKind, ModelJoint, ModelPart};
use nalgebra::{Translation3, UnitQuaternion};

fn cube(center: V3) -> Vec<P3> {
    let mut v = vec![];
    for x in [-1.0, 1.0] {
        for y in [-1.0, 1.0] {
            for z in [-1.0, 1.0] {
                v.push(P3::from(center + V3::new(x, y, z) * 0.5));
            }
        }
    }
    v
}

/// A three-part test model: a base and a panel hinged about an axis through (0, 1, 0) of the
/// base, the panel's joint at (0, -1.5, 0.2) of its own frame, and a prismatic slider on the
/// panel.
pub fn model() -> ArticulatedModel {
    let axis_p = V3::new(0.0, 0.6, 0.8);
    let r0 = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.5);
    let axis_c = r0.inverse() * axis_p;
    let j_p = P3::new(0.0, 1.0, 0.0);
    let j_c = P3::new(0.0, -1.5, 0.2);
    let slide_axis = V3::new(1.0, 0.0, 0.0);
    let angles: Vec<f64> = (0..4).map(|f| -0.4 + 0.3 * f as f64).collect();
    let slides: Vec<f64> = (0..4).map(|f| 0.1 * f as f64).collect();
    let base = Iso3::translation(0.5, -0.2, 0.1);
    let w_from_part: Vec<Vec<Iso3>> = (0..4)
        .map(|f| {
            let parent_from_child =
                Iso3::from_parts(Translation3::from(j_p.coords), UnitQuaternion::identity())
                    * Iso3::rotation(axis_p * angles[f])
                    * Iso3::from_parts(Translation3::identity(), r0)
                    * Iso3::translation(-j_c.x, -j_c.y, -j_c.z);
            let panel = base * parent_from_child;
            let slider = panel * Iso3::translation(0.2 + slides[f], 0.0, 0.3);
            vec![base, panel, slider]
        })
        .collect();
    let joint =
        |parent, child, kind, axis_in_parent, axis_in_child: V3, lp, lc, angles: &Vec<f64>| {
            ModelJoint {
                parent,
                child,
                kind,
                axis_in_parent,
                axis_in_child,
                location_in_parent: lp,
                location_in_child: lc,
                angles: angles.clone(),
                observed: vec![true; 4],
                range: 0.9,
                axis_std_rad: None,
                location_std: None,
                pose_spread: None,
                range_std: None,
            }
        };
    ArticulatedModel {
        parts: vec![
            ModelPart {
                component: 0,
                points: (0..8).collect(),
                shape_in_part: cube(V3::zeros()),
                parent: None,
                joint: None,
            },
            ModelPart {
                component: 1,
                points: (8..16).collect(),
                shape_in_part: cube(V3::new(0.0, -1.0, 0.0)),
                parent: Some(0),
                joint: Some(0),
            },
            ModelPart {
                component: 2,
                points: (16..24).collect(),
                shape_in_part: cube(V3::new(0.0, 0.0, 0.5)),
                parent: Some(1),
                joint: Some(1),
            },
        ],
        joints: vec![
            joint(0, 1, JointKind::Revolute, axis_p, axis_c, j_p, j_c, &angles),
            joint(
                1,
                2,
                JointKind::Prismatic,
                slide_axis,
                slide_axis,
                P3::origin(),
                P3::origin(),
                &slides,
            ),
        ],
        root: 0,
        w_from_part,
        reprojection_rms_px: 0.0,
    }
}
