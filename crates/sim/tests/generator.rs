//! The satellite generator's invariants (`satellite = "random"`).

use asfm_sim::generator::{box_separation, random_satellite};
use asfm_sim::satellite::Kinematics;
use asfm_sim::{Input, JointType, Params, Profile, Route, Satellite, run};
use asfm_types::NoProgress;

fn random(seed: u64) -> Params {
    let mut p = Params {
        satellite_seed: seed,
        ..Params::default()
    };
    p.satellite = random_satellite(&p).unwrap();
    p
}

#[test]
#[ignore = "prints the family (cargo test -p asfm-sim --test generator -- --ignored --nocapture)"]
fn print_the_family() {
    for seed in 1..=30 {
        let p = random(seed);
        let kin = Kinematics::new(&p).unwrap();
        let sat = &p.satellite;
        let moving: Vec<String> = sat
            .joints
            .iter()
            .filter(|j| j.moving())
            .map(|j| {
                format!(
                    "{}:{}:{:.0}°:{}",
                    sat.components[j.child].name,
                    j.profile.name(),
                    (j.end_rad - j.start_rad).abs().to_degrees(),
                    if j.kind == JointType::Prismatic {
                        "P"
                    } else {
                        "R"
                    }
                )
            })
            .collect();
        println!(
            "seed {seed:2}: {} comps, {} parts, {} moving: {}",
            sat.components.len(),
            kin.parts(),
            moving.len(),
            moving.join(" ")
        );
    }
}

#[test]
#[ignore = "prints what each part shows on both routes"]
fn print_visibility() {
    for seed in 1..=30 {
        for route in [Route::Nmc, Route::Flyby] {
            let p = Params {
                route,
                ..random(seed)
            };
            let out = run(&Input::default(), &p, &NoProgress).unwrap();
            let s = asfm_sim::summary(&out.observations, &out.truth);
            let per: Vec<String> = s
                .parts
                .iter()
                .map(|v| {
                    format!(
                        "{}:{}/{}/{:.0}",
                        v.name, v.points_seen, v.points, v.mean_visible_per_frame
                    )
                })
                .collect();
            println!("seed {seed:2} {:5}: {}", route.name(), per.join(" "));
        }
    }
}

/// A reduced scene of satellite `seed` (frames and points as given).
fn reduced(seed: u64, route: Route, frames: usize, points: usize) -> Params {
    Params {
        route,
        frames,
        points,
        noise_px: 0.0,
        ..random(seed)
    }
}

#[test]
fn the_same_seed_gives_the_same_satellite_and_other_seeds_others() {
    let a = random(7).satellite;
    assert_eq!(a, random(7).satellite, "seed 7 drawn twice differs");
    let family: Vec<Satellite> = (1..=30).map(|s| random(s).satellite).collect();
    for i in 0..family.len() {
        for j in 0..i {
            assert_ne!(
                family[i],
                family[j],
                "seeds {} and {} give one satellite",
                i + 1,
                j + 1
            );
        }
    }
    // The satellite does not depend on the route, the frame count or the sim seed.
    let p = Params {
        route: Route::Flyby,
        frames: 17,
        seed: 99,
        satellite_seed: 7,
        ..Params::default()
    };
    assert_eq!(random_satellite(&p).unwrap(), a);
}

#[test]
fn the_params_file_names_a_random_or_the_nominal_satellite() {
    let p: Params = toml::from_str("satellite = \"random\"\nsatellite_seed = 4\n").unwrap();
    assert_eq!(p.satellite, random(4).satellite);
    assert_eq!(p.satellite_seed, 4);
    let n: Params = toml::from_str("satellite = \"nominal\"\n").unwrap();
    assert_eq!(n, Params::default());
    // The default still round-trips, and the drawn satellite serializes as an explicit one.
    let d: Params = toml::from_str(&toml::to_string(&Params::default()).unwrap()).unwrap();
    assert_eq!(d, Params::default());
    let back: Params = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
    let e = toml::from_str::<Params>("satellite = \"randon\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("randon") && e.contains("random"), "{e}");
    let e = toml::from_str::<Params>("satellite = \"random\"\nprismatic_probability = 2.0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("prismatic_probability"), "{e}");
}

#[test]
fn a_field_too_small_for_any_satellite_is_a_clear_error() {
    let p = Params {
        focal_px: 1e5,
        ..Params::default()
    };
    let e = random_satellite(&p).unwrap_err().to_string();
    assert!(e.contains("satellite_seed 1") && e.contains("field"), "{e}");
}

#[test]
fn joint_values_stay_within_their_limits_and_follow_their_profile() {
    let mut seen = std::collections::BTreeSet::new();
    for seed in 1..=30 {
        let p = reduced(seed, Route::Nmc, 61, 50);
        let out = run(&Input::default(), &p, &NoProgress).unwrap();
        for (j, js) in p.satellite.joints.iter().enumerate() {
            let truth = &out.truth.joints[j].angles;
            let (lo, hi) = (js.start_rad.min(js.end_rad), js.start_rad.max(js.end_rad));
            for (f, &a) in truth.iter().enumerate() {
                assert!(
                    a >= lo - 1e-12 && a <= hi + 1e-12,
                    "seed {seed} {}: {a} outside [{lo}, {hi}] at frame {f}",
                    js.name
                );
                let want = js.start_rad
                    + (js.end_rad - js.start_rad) * js.profile.fraction(f as f64 / 60.0);
                assert!(
                    (a - want).abs() < 1e-12,
                    "seed {seed} {} frame {f}",
                    js.name
                );
            }
            if !js.moving() {
                assert!(truth.iter().all(|&a| a == truth[0]));
                continue;
            }
            seen.insert(js.profile.name());
            let range = truth.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - truth.iter().copied().fold(f64::INFINITY, f64::min);
            if js.kind == JointType::Revolute {
                assert!(
                    range.to_degrees() >= 20.0,
                    "seed {seed} {}: moves {:.1}° only",
                    js.name,
                    range.to_degrees()
                );
            }
            let still = truth.windows(2).filter(|w| w[0] == w[1]).count();
            match js.profile {
                Profile::Linear => assert_eq!(still, 0, "seed {seed} {}", js.name),
                Profile::StopAndGo { duty, .. } | Profile::Window { from: duty, .. }
                    if duty > 0.05 =>
                {
                    assert!(
                        still >= 5,
                        "seed {seed} {}: held still {still} steps",
                        js.name
                    )
                }
                Profile::Sinusoid { .. } => {
                    // Back and forth: the rate changes sign at least once.
                    let d: Vec<f64> = truth.windows(2).map(|w| w[1] - w[0]).collect();
                    assert!(
                        d.windows(2).any(|w| w[0] * w[1] < 0.0),
                        "seed {seed} {}",
                        js.name
                    );
                }
                _ => {}
            }
        }
    }
    for name in ["linear", "sinusoid", "stop_and_go", "window"] {
        assert!(
            seen.contains(name),
            "no {name} joint in seeds 1-30: {seen:?}"
        );
    }
}

#[test]
fn stop_and_go_and_window_profiles_hold_still_where_they_say() {
    let sg = Profile::StopAndGo {
        segments: 2,
        duty: 0.5,
    };
    assert_eq!(sg.fraction(0.0), 0.0);
    assert!((sg.fraction(0.25) - 0.5).abs() < 1e-12);
    assert_eq!(sg.fraction(0.3), sg.fraction(0.45));
    assert!((sg.fraction(0.75) - 1.0).abs() < 1e-12 && sg.fraction(1.0) == 1.0);
    let w = Profile::Window { from: 0.2, to: 0.6 };
    assert_eq!((w.fraction(0.1), w.fraction(0.7)), (0.0, 1.0));
    assert!((w.fraction(0.4) - 0.5).abs() < 1e-12);
    let s = Profile::Sinusoid {
        cycles: 1.0,
        phase_rad: 0.0,
    };
    assert!(s.fraction(0.0).abs() < 1e-12 && (s.fraction(0.5) - 1.0).abs() < 1e-12);
}

#[test]
fn points_keep_their_distances_within_each_part_over_the_frames() {
    for seed in 1..=10 {
        let p = reduced(seed, Route::Nmc, 25, 400);
        let out = run(&Input::default(), &p, &NoProgress).unwrap();
        let t = &out.truth;
        for part in 0..t.parts.len() {
            let pts: Vec<usize> = (0..t.points())
                .filter(|&q| t.point_part[q] == part)
                .take(30)
                .collect();
            for f in 1..25 {
                for (a, &i) in pts.iter().enumerate() {
                    for &j in &pts[..a] {
                        let d0 = (t.point_in_w(0, i).unwrap() - t.point_in_w(0, j).unwrap()).norm();
                        let df = (t.point_in_w(f, i).unwrap() - t.point_in_w(f, j).unwrap()).norm();
                        assert!(
                            (d0 - df).abs() < 1e-9,
                            "seed {seed} part {part}: {d0} vs {df}"
                        );
                    }
                }
            }
        }
        // Every moving joint changes its child part's pose relative to the parent part.
        let w = t.w_from_part.as_ref().unwrap();
        for (idx, pt) in t.parts.iter().enumerate() {
            let Some(parent) = pt.parent else { continue };
            let rel = |f: usize| w[f][parent].inverse() * w[f][idx];
            let moved = (rel(0).inverse() * rel(24)).rotation.angle()
                + (rel(0).inverse() * rel(24)).translation.vector.norm();
            let mid = (rel(0).inverse() * rel(12)).rotation.angle()
                + (rel(0).inverse() * rel(12)).translation.vector.norm();
            assert!(
                moved + mid > 1e-3,
                "seed {seed}: part {} does not move",
                pt.name
            );
        }
    }
}

#[test]
fn no_two_components_interpenetrate_at_any_frame() {
    for seed in 1..=30 {
        let p = Params {
            frames: 100,
            ..random(seed)
        };
        let kin = Kinematics::new(&p).unwrap();
        let sat = &p.satellite;
        for f in 0..p.frames {
            let poses = &kin.w_from_comp[f];
            for a in 0..sat.components.len() {
                for b in 0..a {
                    if kin.comp_part[a] == kin.comp_part[b] {
                        continue;
                    }
                    let gap = box_separation(
                        &poses[a],
                        &sat.components[a].shape,
                        &poses[b],
                        &sat.components[b].shape,
                    );
                    assert!(
                        gap > 0.0,
                        "seed {seed} frame {f}: {} and {} interpenetrate (gap {gap})",
                        sat.components[a].name,
                        sat.components[b].name
                    );
                }
            }
        }
    }
}

#[test]
fn the_separation_test_tells_apart_touching_and_overlapping_boxes() {
    use asfm_sim::BoxSpec;
    use asfm_types::geom::{Iso3, Rot3, V3};
    let unit = BoxSpec {
        center: [0.0; 3],
        half_extents: [0.5; 3],
    };
    let at = |x: f64, angle: f64| {
        Iso3::from_parts(
            V3::new(x, 0.0, 0.0).into(),
            Rot3::from_axis_angle(&V3::z_axis(), angle),
        )
    };
    assert!((box_separation(&at(0.0, 0.0), &unit, &at(1.5, 0.0), &unit) - 0.5).abs() < 1e-12);
    assert!(box_separation(&at(0.0, 0.0), &unit, &at(0.9, 0.0), &unit) < 0.0);
    // Turned by 45°, the second box reaches 0.5·√2 toward the first.
    let g = box_separation(
        &at(0.0, 0.0),
        &unit,
        &at(1.2, std::f64::consts::FRAC_PI_4),
        &unit,
    );
    assert!((g - (1.2 - 0.5 - 0.5 * 2f64.sqrt())).abs() < 1e-12, "{g}");
}

#[test]
fn every_part_is_seen_on_both_routes() {
    for seed in 1..=30 {
        for route in [Route::Nmc, Route::Flyby] {
            let p = Params {
                route,
                ..random(seed)
            };
            let out = run(&Input::default(), &p, &NoProgress).unwrap();
            let s = asfm_sim::summary(&out.observations, &out.truth);
            let least = if route == Route::Nmc { 40 } else { 10 };
            for v in &s.parts {
                assert!(
                    v.points_seen >= least,
                    "seed {seed} {}: part {} has {} of {} points seen (want ≥ {least})",
                    route.name(),
                    v.name,
                    v.points_seen,
                    v.points
                );
            }
        }
    }
}

#[test]
fn every_part_gets_at_least_half_its_share_of_the_points() {
    for seed in 1..=30 {
        let p = random(seed);
        let out = run(
            &Input::default(),
            &Params {
                frames: 2,
                ..p.clone()
            },
            &NoProgress,
        )
        .unwrap();
        let t = &out.truth;
        let parts = t.parts.len();
        assert!(
            parts >= 2 && !t.moving_joints().is_empty(),
            "seed {seed}: nothing moves"
        );
        for part in 0..parts {
            let n = t.point_part.iter().filter(|&&q| q == part).count();
            // Half the equal share, less three binomial standard deviations.
            let want = p.points as f64 / (2.0 * parts as f64);
            assert!(
                n as f64 >= want - 3.0 * want.sqrt(),
                "seed {seed}: part {} has {n} points, want about ≥ {want:.0}",
                t.parts[part].name
            );
        }
    }
}

#[test]
fn a_fixed_joint_joins_its_components_into_one_part() {
    let mut fixed_seen = 0;
    for seed in 1..=30 {
        let p = random(seed);
        let out = run(
            &Input::default(),
            &Params {
                frames: 3,
                points: 200,
                ..p.clone()
            },
            &NoProgress,
        )
        .unwrap();
        let t = &out.truth;
        let fixed: Vec<_> = p.satellite.joints.iter().filter(|j| !j.moving()).collect();
        fixed_seen += fixed.len();
        assert_eq!(
            t.parts.len(),
            p.satellite.components.len() - fixed.len(),
            "seed {seed}"
        );
        assert_eq!(
            t.moving_joints().len(),
            p.satellite.joints.len() - fixed.len()
        );
        for j in fixed {
            assert_eq!(
                t.components[j.parent].part, t.components[j.child].part,
                "seed {seed}: fixed {} leaves two parts",
                j.name
            );
        }
    }
    assert!(
        fixed_seen >= 10,
        "only {fixed_seen} fixed joints in seeds 1-30"
    );
}

#[test]
fn the_family_has_every_kind_of_appendage() {
    let names: Vec<String> = (1..=30)
        .flat_map(|s| random(s).satellite.components.into_iter().map(|c| c.name))
        .collect();
    let panels: Vec<usize> = (1..=30)
        .map(|s| {
            random(s)
                .satellite
                .components
                .iter()
                .filter(|c| {
                    c.name.starts_with("panel_")
                        && !c.name.contains("_boom")
                        && !c.name.contains("_yoke")
                })
                .count()
        })
        .collect();
    for want in [
        "_yoke",
        "_boom",
        "arm_link_2",
        "arm_link_5",
        "dish",
        "dish_housing",
        "boom_tip",
    ] {
        assert!(
            names.iter().any(|n| n.contains(want)),
            "no {want} in seeds 1-30"
        );
    }
    for k in 0..=4 {
        assert!(
            panels.contains(&k),
            "no satellite with {k} panels: {panels:?}"
        );
    }
    // Joint axes are tilted off the bus axes.
    for s in 1..=30 {
        for j in &random(s).satellite.joints {
            let a = asfm_types::geom::V3::from(j.axis).normalize();
            let most = a.iter().map(|x| x.abs()).fold(0.0, f64::max);
            assert!(
                most < (2.0f64).to_radians().cos() + 1e-9,
                "seed {s} {}: axis {a:?} on a bus axis",
                j.name
            );
        }
    }
}

#[test]
fn prismatic_joints_slide_their_link_along_the_axis() {
    let mut found = 0;
    for seed in 1..=30 {
        let mut p = Params {
            satellite_seed: seed,
            prismatic_probability: 1.0,
            frames: 11,
            points: 300,
            ..Params::default()
        };
        p.satellite = random_satellite(&p).unwrap();
        let out = run(&Input::default(), &p, &NoProgress).unwrap();
        for (j, js) in p.satellite.joints.iter().enumerate() {
            if js.kind != JointType::Prismatic || !js.moving() {
                continue;
            }
            found += 1;
            let t = &out.truth;
            assert_eq!(t.joints[j].kind, asfm_types::JointKind::Prismatic);
            let w = t.w_from_part.as_ref().unwrap();
            let (pp, cp) = (t.components[js.parent].part, t.components[js.child].part);
            let rel = |f: usize| w[f][pp].inverse() * w[f][cp];
            let d = rel(0).inverse() * rel(10);
            assert!(d.rotation.angle() < 1e-9, "seed {seed}: a slide turns");
            let axis = t.joints[j].axis_in_parent;
            let moved = (rel(10).translation.vector - rel(0).translation.vector).dot(&axis);
            let want = t.joints[j].angles[10] - t.joints[j].angles[0];
            assert!(
                (moved - want).abs() < 1e-9,
                "seed {seed}: slid {moved}, want {want}"
            );
        }
    }
    assert!(found >= 5, "only {found} prismatic joints");
    // The default makes none.
    assert!((1..=30).all(|s| {
        random(s)
            .satellite
            .joints
            .iter()
            .all(|j| j.kind == JointType::Revolute)
    }));
}
