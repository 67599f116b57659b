//! Whole-scene checks: runs of the stage against its own truth.

use asfm_sim::{ComponentSpec, Input, JointSpec, Output, Params, Route, Satellite, run, summary};
use asfm_types::geom::{Iso3, P3, Rot3, V3};
use asfm_types::{Artifact, NoProgress};
use nalgebra::{Translation3, Unit};

fn sim(params: &Params) -> Output {
    run(&Input::default(), params, &NoProgress).unwrap()
}

fn noiseless(route: Route, theta_deg: f64) -> Params {
    Params {
        route,
        theta_deg,
        noise_px: 0.0,
        ..Params::default()
    }
}

#[test]
fn the_default_scene_is_consistent_and_has_the_nominal_tree() {
    let out = sim(&Params::default());
    out.observations.validate().unwrap();
    out.truth.validate().unwrap();
    let t = &out.truth;
    assert_eq!(t.components.len(), 9);
    assert_eq!(t.joints.len(), 8);
    assert_eq!(t.parts.len(), 6);
    assert_eq!(t.moving_joints(), vec![0, 1, 2, 4, 5]);
    let names: Vec<_> = t.parts.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "main_body",
            "panel_1",
            "panel_2",
            "arm_link_1",
            "arm_link_3",
            "arm_link_4"
        ]
    );
    assert_eq!(t.parts[3].components, vec![3, 4]);
    assert_eq!(t.parts[5].components, vec![6, 7, 8]);
    assert_eq!(t.parts[4].parent, Some(3));
    assert_eq!(t.parts[5].parent, Some(4));
    let j = &t.joints[0];
    assert!((j.angles[0] + 1.26).abs() < 1e-12 && (j.angles[99] - 1.26).abs() < 1e-12);
    let j = &t.joints[4];
    assert!((j.angles[0] + 0.94).abs() < 1e-12 && (j.angles[99] - 0.94).abs() < 1e-12);
    assert!(t.joints[3].angles.iter().all(|&a| a == 0.0));
    assert_eq!(out.observations.frames(), 100);
    assert_eq!(out.observations.points(), 2000);
    assert_eq!(out.observations.source, "sim:nmc");
    // Every pair is accounted for, and occlusion and fading do act on the nominal scene.
    let c = out.counts;
    assert_eq!(c.total(), 2000 * 100);
    assert_eq!(c.visible as usize, out.observations.tracks.visible_count());
    assert!(c.occluded > 1000 && c.faded > 1000, "{c:?}");
    let off = sim(&Params {
        theta_deg: 60.0,
        ..Params::default()
    });
    assert!(off.counts.shadowed > 1000, "{:?}", off.counts);
}

/// For every visible sighting of a noiseless run: the face looks at the camera and the Sun,
/// the point is in front and inside the image, and the pixel is the projection of the truth.
fn check_sightings(out: &Output) {
    let obs = &out.observations;
    let t = &out.truth;
    let cams = obs.cameras.as_ref().unwrap();
    let poses = t.w_from_part.as_ref().unwrap();
    let mut worst_ray: f64 = 0.0;
    let mut count = 0;
    for (f, cam) in cams.iter().enumerate() {
        let sun = cam.sun_in_w.unwrap();
        let c = cam.center_in_w();
        for (p, uv) in obs.tracks.frame(f) {
            count += 1;
            let p_w = t.point_in_w(f, p).unwrap();
            let n_w = poses[f][t.point_part[p]].rotation * t.point_normal_in_part[p];
            assert!(
                n_w.dot(&(c - p_w)) > 0.0,
                "frame {f}, point {p}: seen on a face turned away"
            );
            assert!(n_w.dot(&sun) > 0.0, "frame {f}, point {p}: seen unlit");
            assert!(cam.intrinsics.contains(uv), "frame {f}, point {p}: outside");
            let p_cam = cam.w_from_cam.inverse_transform_point(&p_w);
            assert!(p_cam.z > 0.0);
            // Back-project the pixel: the ray passes through the true point.
            let d = cam.ray_in_w(uv);
            let cp = p_w - c;
            worst_ray = worst_ray.max((cp - d * cp.dot(&d)).norm());
        }
    }
    assert!(count > 1000, "too few sightings to check: {count}");
    assert!(
        worst_ray <= 1e-9,
        "pixel ray misses the true point by {worst_ray:e}"
    );
}

#[test]
fn every_sighting_is_facing_lit_in_front_and_back_projects_through_the_truth() {
    for route in [Route::Nmc, Route::Flyby] {
        for theta in [0.0, 60.0] {
            check_sightings(&sim(&noiseless(route, theta)));
        }
    }
}

/// A body with a small plate hovering in front of its −x face: the plate hides part of the
/// face from a camera on −x and, with the Sun 30° off, shadows another part.
#[test]
fn a_plate_in_front_occludes_and_shadows_the_body_in_the_full_run() {
    let satellite = Satellite {
        components: vec![
            ComponentSpec {
                name: "main_body".into(),
                shape: asfm_sim::BoxSpec {
                    center: [0.0, 0.0, 0.0],
                    half_extents: [1.0, 1.5, 1.5],
                },
                density: 1.0,
            },
            ComponentSpec {
                name: "plate".into(),
                shape: asfm_sim::BoxSpec {
                    center: [-3.0, 0.0, 0.0],
                    half_extents: [0.05, 0.5, 0.5],
                },
                density: 1.0,
            },
        ],
        joints: vec![JointSpec {
            name: "joint_1".into(),
            parent: 0,
            child: 1,
            axis: [0.0, 0.0, 1.0],
            location: [-3.0, 0.0, 0.0],
            start_rad: 0.0,
            end_rad: 0.0,
            kind: asfm_sim::JointType::Revolute,
            profile: asfm_sim::Profile::Linear,
        }],
    };
    let params = Params {
        frames: 1,
        points: 6000,
        noise_px: 0.0,
        theta_deg: 30.0,
        look_at: [0.0, 0.0, 0.0],
        satellite,
        ..Params::default()
    };
    let out = sim(&params);
    let t = &out.truth;
    let shape = t.points_in_part.as_ref().unwrap();
    let cam = &out.observations.cameras.as_ref().unwrap()[0];
    assert!((cam.center_in_w() - P3::new(-25.0, 0.0, 0.0)).norm() < 1e-9);
    let sun = cam.sun_in_w.unwrap();
    assert!((sun - V3::new(-(3f64.sqrt()) / 2.0, -0.5, 0.0)).norm() < 1e-12);
    let (mut occluded, mut shadowed, mut clear) = ([0, 0], [0, 0], [0, 0]);
    for p in 0..t.points() {
        if t.point_component[p] != 0 || t.point_face[p] != 0 {
            continue; // only the −x face of the body
        }
        let q = shape[p];
        let seen = usize::from(out.observations.tracks.is_visible(0, p));
        // Geometry (see the test doc): view blocked for |y|, |z| < 0.545, light blocked for
        // y in (0.655, 1.655), |z| < 0.5; keep margins.
        if q.y.abs() < 0.5 && q.z.abs() < 0.5 {
            occluded[0] += 1;
            occluded[1] += seen;
        } else if q.y > 0.7 && q.z.abs() < 0.45 {
            shadowed[0] += 1;
            shadowed[1] += seen;
        } else if q.z.abs() > 0.6 || q.y < -0.6 {
            clear[0] += 1;
            clear[1] += seen;
        }
    }
    assert!(occluded[0] >= 20 && shadowed[0] >= 20 && clear[0] >= 100);
    assert_eq!(occluded[1], 0, "points behind the plate seen: {occluded:?}");
    assert_eq!(
        shadowed[1], 0,
        "points in the plate's shadow seen: {shadowed:?}"
    );
    assert_eq!(
        clear[1], clear[0],
        "points in the open not all seen: {clear:?}"
    );
}

#[test]
fn points_move_rigidly_with_their_part() {
    let out = sim(&Params::default());
    let t = &out.truth;
    let frames = t.frames().unwrap();
    let mut worst: f64 = 0.0;
    for part in 0..t.parts.len() {
        let pts: Vec<usize> = (0..t.points())
            .filter(|&p| t.point_part[p] == part)
            .take(25)
            .collect();
        assert!(pts.len() >= 10);
        let d0: Vec<f64> = pairwise(t, 0, &pts);
        for f in 1..frames {
            for (a, b) in d0.iter().zip(pairwise(t, f, &pts)) {
                worst = worst.max((a - b).abs());
            }
        }
    }
    assert!(worst <= 1e-9, "pairwise distance changes by {worst:e}");
    // ... and parts do move against each other: the arm tip travels far.
    let tip = (0..t.points())
        .find(|&p| t.point_component[p] == 8)
        .unwrap();
    let moved = (t.point_in_w(0, tip).unwrap() - t.point_in_w(frames - 1, tip).unwrap()).norm();
    assert!(moved > 3.0, "arm tip moves only {moved}");
}

fn pairwise(t: &asfm_types::GroundTruth, f: usize, pts: &[usize]) -> Vec<f64> {
    let mut d = Vec::new();
    for (i, &a) in pts.iter().enumerate() {
        for &b in &pts[i + 1..] {
            d.push((t.point_in_w(f, a).unwrap() - t.point_in_w(f, b).unwrap()).norm());
        }
    }
    d
}

/// `T(loc) R(axis, angle) T(−loc)`.
fn about_line(axis: &V3, loc: &P3, angle: f64) -> Iso3 {
    Translation3::from(loc.coords)
        * Rot3::from_axis_angle(&Unit::new_normalize(*axis), angle)
        * Translation3::from(-loc.coords)
}

#[test]
fn the_truth_joints_explain_the_relative_motion_of_the_parts() {
    let out = sim(&Params::default());
    let t = &out.truth;
    let poses = t.w_from_part.as_ref().unwrap();
    let mut worst: f64 = 0.0;
    for (k, part) in t.parts.iter().enumerate() {
        let (Some(parent), Some(j)) = (part.parent, part.joint) else {
            continue;
        };
        let jt = &t.joints[j];
        assert!(jt.moving);
        assert_eq!(t.components[jt.parent_component].part, parent);
        let rel0 = poses[0][parent].inverse() * poses[0][k];
        for f in 0..poses.len() {
            let rel = poses[f][parent].inverse() * poses[f][k];
            let pred = about_line(
                &jt.axis_in_parent,
                &jt.location_in_parent,
                jt.angles[f] - jt.angles[0],
            ) * rel0;
            let err = (rel.to_homogeneous() - pred.to_homogeneous()).abs().max();
            worst = worst.max(err);
        }
    }
    assert!(
        worst <= 1e-9,
        "joint model departs from the part motion by {worst:e}"
    );
}

#[test]
fn the_links_do_not_pass_through_each_other() {
    // Sample points of each component never enter the box of a component that is neither its
    // parent nor its child (neighbours touch at their joint).
    let params = Params::default();
    let out = sim(&params);
    let t = &out.truth;
    let sat = &params.satellite;
    let poses = t.w_from_part.as_ref().unwrap();
    // w_from_comp = w_from_part · part_from_comp; with fixed joints at angle 0 the component
    // frames of a part coincide, so the box of component o in w is the part pose applied.
    assert!(
        sat.joints
            .iter()
            .filter(|j| !j.moving())
            .all(|j| j.start_rad == 0.0)
    );
    let adjacent = |a: usize, b: usize| {
        sat.joints
            .iter()
            .any(|j| (j.parent == a && j.child == b) || (j.parent == b && j.child == a))
    };
    let mut hits = 0;
    for f in (0..poses.len()).step_by(3) {
        for p in 0..t.points() {
            let c = t.point_component[p];
            let p_w = t.point_in_w(f, p).unwrap();
            for (o, cs) in sat.components.iter().enumerate() {
                if o == c || adjacent(o, c) {
                    continue;
                }
                let q = poses[f][t.components[o].part].inverse_transform_point(&p_w);
                let inside = (0..3)
                    .all(|k| (q[k] - cs.shape.center[k]).abs() < cs.shape.half_extents[k] - 1e-6);
                hits += usize::from(inside);
            }
        }
    }
    assert_eq!(hits, 0, "{hits} point-frames inside a non-adjacent link");
}

#[test]
fn every_part_is_seen_fairly_on_the_default_nmc() {
    let out = sim(&Params::default());
    let s = summary(&out.observations, &out.truth);
    assert_eq!(s.parts.iter().map(|p| p.points).sum::<usize>(), s.points);
    let vis = out.observations.tracks.visible_count() as f64;
    assert!((s.visible_fraction - vis / (s.points * s.frames) as f64).abs() < 1e-12);
    // The ±z faces are never lit (the Sun stays in the orbit plane), so about a quarter of the
    // main body's points are never seen; the rest of every part must be.
    for p in &s.parts {
        assert!(
            p.mean_visible_per_frame >= 30.0 && p.points_seen * 10 >= p.points * 6,
            "part {} poorly seen: {p:?}",
            p.name
        );
    }
    assert!(s.mean_track_length > 10.0, "{s:?}");
}

#[test]
fn tracks_fade_in_and_out_without_flicker() {
    // A point seen in frames a and c but not b (a < b < c) is a flicker; with the per-point
    // threshold most tracks are one run, and none blinks off for a single frame.
    let out = sim(&noiseless(Route::Nmc, 0.0));
    let tr = &out.observations.tracks;
    let (mut runs, mut tracks, mut single_gaps) = (0usize, 0usize, 0usize);
    for p in 0..tr.points() {
        let mask: Vec<bool> = (0..tr.frames()).map(|f| tr.is_visible(f, p)).collect();
        let r = mask
            .iter()
            .enumerate()
            .filter(|(f, v)| **v && (*f == 0 || !mask[f - 1]))
            .count();
        if r > 0 {
            tracks += 1;
            runs += r;
        }
        single_gaps += (1..tr.frames() - 1)
            .filter(|&f| mask[f - 1] && !mask[f] && mask[f + 1])
            .count();
    }
    let runs_per_track = runs as f64 / tracks as f64;
    assert!(runs_per_track < 2.0, "{runs_per_track} runs per track");
    assert!(
        (single_gaps as f64) < 0.01 * tracks as f64,
        "{single_gaps} one-frame gaps over {tracks} tracks"
    );
}

#[test]
fn noise_and_outliers_follow_their_params() {
    let clean = sim(&noiseless(Route::Nmc, 0.0));
    let noisy = sim(&Params {
        noise_px: 0.5,
        outlier_fraction: 0.1,
        ..Params::default()
    });
    let a = &clean.observations.tracks;
    let b = &noisy.observations.tracks;
    let outliers: std::collections::BTreeSet<_> = noisy.truth.outliers.iter().copied().collect();
    let (mut n, mut sum2, mut seen) = (0usize, 0.0, 0usize);
    for f in 0..a.frames() {
        for (p, uv) in a.frame(f) {
            let Some(w) = b.get(f, p) else {
                panic!("noise changed visibility at ({f}, {p})")
            };
            seen += 1;
            if outliers.contains(&(f, p)) {
                continue;
            }
            n += 2;
            sum2 += (uv[0] - w[0]).powi(2) + (uv[1] - w[1]).powi(2);
        }
    }
    assert_eq!(seen, b.visible_count());
    let sigma = (sum2 / n as f64).sqrt();
    assert!((sigma - 0.5).abs() < 0.02, "noise σ = {sigma}");
    let frac = outliers.len() as f64 / seen as f64;
    assert!((frac - 0.1).abs() < 0.01, "outlier fraction {frac}");
    assert!(noisy.truth.outliers.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn the_same_seed_gives_identical_output_on_one_and_two_threads() {
    let params = Params {
        outlier_fraction: 0.05,
        ..Params::default()
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sim(&params))
    };
    let one = on(1);
    let two = on(2);
    assert!(one == two, "outputs differ between 1 and 2 threads");
    let bytes = |o: &Output| {
        (
            serde_json::to_vec(&o.observations).unwrap(),
            serde_json::to_vec(&o.truth).unwrap(),
        )
    };
    assert_eq!(bytes(&one), bytes(&two));
    // ... and another seed gives another scene.
    let other = sim(&Params {
        seed: 2,
        ..params.clone()
    });
    assert_ne!(bytes(&one).0, bytes(&other).0);
}

#[test]
fn the_flyby_and_partial_nmc_cover_what_they_should() {
    let fly = sim(&Params {
        route: Route::Flyby,
        ..Params::default()
    });
    assert_eq!(fly.observations.source, "sim:flyby");
    let times = &fly.observations.times_s;
    assert!((times[99] - times[0] - 3600.0).abs() < 1e-9);
    let half = sim(&Params {
        completion: 0.5,
        frames: 40,
        ..Params::default()
    });
    let cams = half.observations.cameras.as_ref().unwrap();
    // Half an NMC starting at x = −a ends near x = +a.
    assert!(cams[0].center_in_w().x < -24.0);
    assert!(cams[39].center_in_w().x > 24.0 * (std::f64::consts::PI / 40.0).cos() - 1e-9);
    assert!(cams.iter().all(|c| c.center_in_w().y >= -1e-9));
}
