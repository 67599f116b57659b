//! The tracker defects of issue 21 (`slide_fraction`, `drift_fraction` / `drift_px`,
//! `redetect`): each does what docs/method/sim.md says, is recorded in the truth, is
//! deterministic, and the defaults leave the scene exactly as before.

use asfm_sim::{Input, Params, run};
use asfm_types::NoProgress;

/// FNV-1a over the bits of every visible pixel, the mask and the point ids: a digest of the
/// observations' tracks that needs no hashing crate.
fn tracks_digest(obs: &asfm_types::Observations) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    let t = &obs.tracks;
    eat(t.frames() as u64);
    eat(t.points() as u64);
    for f in 0..t.frames() {
        for p in 0..t.points() {
            match t.get(f, p) {
                Some([u, v]) => {
                    eat(1);
                    eat(u.to_bits());
                    eat(v.to_bits());
                }
                None => eat(0),
            }
        }
    }
    for id in &obs.point_ids {
        eat(*id);
    }
    h
}

#[test]
fn the_default_scene_is_unchanged() {
    // Pinned on main before the defects existed (sim stage version 1): the defects draw from
    // their own stream, so with them off nothing moves.
    let out = run(&Input::default(), &Params::default(), &NoProgress).unwrap();
    assert_eq!(tracks_digest(&out.observations), 0x1531_b64a_8797_1c4d);
    assert!(out.truth.slides.is_empty() && out.truth.drifting.is_empty());
    assert!(out.truth.redetected.is_empty());
    let flyby = Params {
        route: asfm_sim::Route::Flyby,
        outlier_fraction: 0.1,
        ..Params::default()
    };
    let o = run(&Input::default(), &flyby, &NoProgress).unwrap();
    assert_eq!(tracks_digest(&o.observations), 0x14b6_b799_b907_3a5d);
    assert_eq!(o.truth.outliers.len(), 6289);
}

fn small(f: impl FnOnce(&mut Params)) -> Params {
    let mut p = Params {
        frames: 40,
        points: 600,
        noise_px: 0.0,
        ..Params::default()
    };
    f(&mut p);
    p
}

fn sim(p: &Params) -> asfm_sim::Output {
    run(&Input::default(), p, &NoProgress).unwrap()
}

fn seen(obs: &asfm_types::Observations) -> usize {
    (0..obs.points())
        .filter(|&p| obs.tracks.track_len(p) > 0)
        .count()
}

#[test]
fn a_slid_track_follows_the_nearest_feature_with_its_offset_kept() {
    let base = sim(&small(|_| {}));
    let slid = sim(&small(|p| p.slide_fraction = 0.2));
    let (b, o) = (&base.observations.tracks, &slid.observations.tracks);
    let slides = &slid.truth.slides;
    assert_eq!(
        slides.len(),
        (0.2 * seen(&base.observations) as f64).round() as usize
    );
    slid.truth.clone().validate_ok();
    let scored = slid.truth.scored_parts(o);
    let mut other_part = 0;
    for s in slides {
        let (p, q, sw) = (s.point, s.followed, s.frame);
        assert_ne!(p, q);
        // At least MIN_SIDE own sightings before the switch, unchanged.
        let before: Vec<usize> = (0..sw).filter(|&f| b.is_visible(f, p)).collect();
        assert!(before.len() >= asfm_sim::defects::MIN_SIDE, "{s:?}");
        for &f in &before {
            assert_eq!(o.get(f, p), b.get(f, p));
        }
        // The followed feature is the nearest visible one in the switch frame.
        let at = b.get(sw, p).unwrap();
        let d = |x: [f64; 2]| (x[0] - at[0]).powi(2) + (x[1] - at[1]).powi(2);
        let dq = d(b.get(sw, q).unwrap());
        assert!(
            b.frame(sw).iter().all(|&(r, x)| r == p || d(x) >= dq),
            "{s:?}"
        );
        // From the switch on: the followed pixel plus the offset at the switch, while the
        // followed feature is visible; then the track ends.
        let offset = [
            at[0] - b.get(sw, q).unwrap()[0],
            at[1] - b.get(sw, q).unwrap()[1],
        ];
        let mut after = 0;
        let mut ended = false;
        for f in sw..b.frames() {
            ended = ended || !b.is_visible(f, q);
            if ended {
                assert!(!o.is_visible(f, p), "{s:?} frame {f}");
                continue;
            }
            let x = o.get(f, p).unwrap();
            let y = b.get(f, q).unwrap();
            assert!((x[0] - y[0] - offset[0]).abs() < 1e-9, "{s:?} frame {f}");
            assert!((x[1] - y[1] - offset[1]).abs() < 1e-9, "{s:?} frame {f}");
            assert_eq!(slid.truth.sighting_part(f, p), slid.truth.point_part[q]);
            after += 1;
        }
        assert!(after >= asfm_sim::defects::MIN_SIDE, "{s:?}");
        assert_eq!(
            slid.truth.sighting_part(sw - 1, p),
            slid.truth.point_part[p]
        );
        // Scored as the majority of its sightings.
        let expect = if 2 * after > before.len() + after {
            slid.truth.point_part[q]
        } else {
            slid.truth.point_part[p]
        };
        assert_eq!(scored[p], expect, "{s:?}");
        other_part += usize::from(slid.truth.point_part[q] != slid.truth.point_part[p]);
    }
    assert!(other_part > 0, "no slide crosses a part boundary");
    // With noise the slid pixels scatter about the same place by the noise alone.
    let noisy = sim(&small(|p| {
        p.slide_fraction = 0.2;
        p.noise_px = 1.0;
    }));
    assert_eq!(noisy.truth.slides, slid.truth.slides);
    for s in &noisy.truth.slides {
        for f in s.frame..b.frames() {
            if let (Some(x), Some(y)) =
                (noisy.observations.tracks.get(f, s.point), o.get(f, s.point))
            {
                assert!((x[0] - y[0]).hypot(x[1] - y[1]) < 7.0, "{s:?} frame {f}");
            }
        }
    }
}

trait ValidateOk {
    fn validate_ok(self);
}

impl ValidateOk for asfm_types::GroundTruth {
    fn validate_ok(self) {
        use asfm_types::Artifact;
        self.validate().unwrap();
    }
}

#[test]
fn drift_moves_a_share_of_tracks_by_a_random_walk() {
    let step = 0.4;
    let base = sim(&small(|_| {}));
    let drifted = sim(&small(|p| {
        p.drift_fraction = 0.3;
        p.drift_px = step;
    }));
    let (b, o) = (&base.observations.tracks, &drifted.observations.tracks);
    let drifting = &drifted.truth.drifting;
    assert_eq!(
        drifting.len(),
        (0.3 * seen(&base.observations) as f64).round() as usize
    );
    drifted.truth.clone().validate_ok();
    let mut steps = Vec::new();
    let mut far = 0;
    for p in 0..b.points() {
        let track = b.track(p);
        if !drifting.contains(&p) {
            assert_eq!(o.track(p), track, "track {p} does not drift");
            continue;
        }
        // Zero at the first sighting, then independent steps of `step` per frame.
        let err: Vec<(usize, [f64; 2])> = track
            .iter()
            .map(|&(f, x)| {
                let y = o.get(f, p).unwrap();
                (f, [y[0] - x[0], y[1] - x[1]])
            })
            .collect();
        assert_eq!(err[0].1, [0.0, 0.0]);
        for w in err.windows(2) {
            let n = (w[1].0 - w[0].0) as f64;
            for k in 0..2 {
                steps.push((w[1].1[k] - w[0].1[k]) / n.sqrt());
            }
        }
        let last = err.last().unwrap().1;
        far += usize::from(last[0].hypot(last[1]) > step);
    }
    let var = steps.iter().map(|s| s * s).sum::<f64>() / steps.len() as f64;
    assert!(
        (var.sqrt() / step - 1.0).abs() < 0.05,
        "step std {} for {step}",
        var.sqrt()
    );
    assert!(far * 2 > drifting.len(), "the walks wander off: {far}");
}

#[test]
fn a_lost_feature_is_found_again_under_a_new_track() {
    let base = sim(&small(|_| {}));
    let re = sim(&small(|p| p.redetect = true));
    let (b, o) = (&base.observations.tracks, &re.observations.tracks);
    let np = b.points();
    let pairs = &re.truth.redetected;
    assert!(!pairs.is_empty(), "no track has a gap");
    assert_eq!(o.points(), np + pairs.len());
    assert_eq!(re.truth.points(), o.points());
    assert_eq!(re.observations.point_ids.len(), o.points());
    re.truth.clone().validate_ok();
    {
        use asfm_types::Artifact;
        re.observations.validate().unwrap();
    }
    for (k, &(c, orig)) in pairs.iter().enumerate() {
        assert_eq!(c, np + k);
        let last_orig = o.track(orig).last().unwrap().0;
        let first_new = o.track(c)[0].0;
        assert!(first_new > last_orig + 1, "({c}, {orig})");
        let t = &re.truth;
        assert_eq!(t.point_part[c], t.point_part[orig]);
        assert_eq!(t.point_component[c], t.point_component[orig]);
        let shape = t.points_in_part.as_ref().unwrap();
        assert_eq!(shape[c], shape[orig]);
    }
    // Every sighting is kept, in exactly one column, and each column is one visibility run.
    for p in 0..np {
        let mut pieces = o.track(p);
        for &(c, _) in pairs.iter().filter(|(_, orig)| *orig == p) {
            pieces.extend(o.track(c));
        }
        assert_eq!(pieces, b.track(p), "track {p}");
    }
    for c in 0..o.points() {
        let t = o.track(c);
        assert!(
            t.windows(2).all(|w| w[1].0 == w[0].0 + 1),
            "column {c} has a gap"
        );
    }
}

#[test]
fn defects_are_deterministic_and_follow_the_seed() {
    let all = |seed| {
        small(|p| {
            p.seed = seed;
            p.noise_px = 0.5;
            p.outlier_fraction = 0.05;
            p.slide_fraction = 0.1;
            p.drift_fraction = 0.1;
            p.drift_px = 0.2;
            p.redetect = true;
        })
    };
    let a = sim(&all(3));
    assert_eq!(a, sim(&all(3)));
    a.truth.clone().validate_ok();
    let b = sim(&all(4));
    assert_ne!(a.truth.slides, b.truth.slides);
    // A slid track's switch may move it into a redetected column; its record follows.
    for s in &a.truth.slides {
        assert!(a.observations.tracks.is_visible(s.frame, s.point), "{s:?}");
    }
    // Outliers stay on visible sightings.
    for &(f, p) in &a.truth.outliers {
        assert!(a.observations.tracks.is_visible(f, p));
    }
}

#[test]
fn bad_defect_params_name_their_field() {
    for (field, p) in [
        ("slide_fraction", small(|p| p.slide_fraction = 1.5)),
        ("drift_fraction", small(|p| p.drift_fraction = -0.1)),
        ("drift_px", small(|p| p.drift_px = f64::NAN)),
    ] {
        let e = run(&Input::default(), &p, &NoProgress).unwrap_err();
        assert!(e.to_string().contains(&format!("`{field}`")), "{e}");
    }
}
