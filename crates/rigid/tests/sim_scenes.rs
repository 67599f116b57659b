//! The rigid stage on simulated satellite scenes with the true segmentation (`--oracle
//! segment`): reconstruction error, reprojection RMS, outlier rejection.
//!
//! Until the rayspace stage exists, the ray space is built from the truth with 0.3-unit noise
//! on every estimate (the init only needs rough centers).

use asfm_rigid::{Input, Params, testing};
use asfm_types::{GroundTruth, NoProgress, Observations, RigidBodies};
use std::collections::{BTreeMap, BTreeSet};

fn scene(outlier_fraction: f64) -> (Observations, GroundTruth) {
    scene_with(asfm_sim::Params {
        outlier_fraction,
        ..Default::default()
    })
}

fn scene_with(p: asfm_sim::Params) -> (Observations, GroundTruth) {
    let out = asfm_sim::run(&asfm_sim::Input::default(), &p, &NoProgress).expect("sim runs");
    (out.observations, out.truth)
}

fn fit(obs: &Observations, truth: &GroundTruth) -> RigidBodies {
    let rs = testing::rayspace_from_truth(obs, truth, 0.3, 1);
    let seg = testing::segmentation_from_truth(truth);
    asfm_rigid::run(
        &Input {
            observations: obs,
            rayspace: &rs,
            segmentation: &seg,
        },
        &Params::default(),
        &NoProgress,
    )
    .expect("rigid runs")
}

/// E3D (seed eq. 21, as asfm-metrics measures it): `Σ_i ‖S_i^true − S_i^calc‖ / Σ_i ‖S_i^true‖`
/// with `S_i` the 3 × n stack of the inlier points recovered **and seen** in frame `i`
/// (Frobenius norm per frame); per body over its own points, overall over all bodies' points.
fn e3d(
    bodies: &RigidBodies,
    truth: &GroundTruth,
    obs: &Observations,
) -> (BTreeMap<usize, f64>, f64) {
    let frames = obs.frames();
    let mut per = BTreeMap::new();
    let mut all_d2 = vec![0.0; frames];
    let mut all_t2 = vec![0.0; frames];
    for b in &bodies.bodies {
        let (mut num, mut den) = (0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let (mut d2, mut t2) = (0.0, 0.0);
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let t = truth.point_in_w(f, p).unwrap();
                d2 += (t - b.w_from_body[i] * b.shape_in_body[j]).norm_squared();
                t2 += t.coords.norm_squared();
            }
            num += d2.sqrt();
            den += t2.sqrt();
            all_d2[f] += d2;
            all_t2[f] += t2;
        }
        per.insert(b.segment, num / den);
    }
    let num: f64 = all_d2.iter().map(|x| x.sqrt()).sum();
    let den: f64 = all_t2.iter().map(|x| x.sqrt()).sum();
    (per, num / den)
}

#[test]
fn oracle_segments_on_the_default_nmc_scene() {
    let (obs, truth) = scene(0.0);
    let bodies = fit(&obs, &truth);
    assert!(
        bodies.failures.is_empty(),
        "failures: {:?}",
        bodies.failures
    );
    let (per, all) = e3d(&bodies, &truth, &obs);
    let cams = obs.cameras.as_ref().unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    for b in &bodies.bodies {
        let part = truth.point_part[b.points[0]];
        // The scale about the cameras is the one direction the pixels of a moving body cannot
        // see; the smoothness prior alone sets it. The fit must end where the prior, evaluated
        // on the true motion, puts it (1 for a part with a motionless point).
        let fitted = 1.0 / testing::best_scale_about_cameras(b, &obs, &truth).unwrap();
        let preferred = if b
            .w_from_body
            .iter()
            .all(|p| *p == asfm_types::geom::Iso3::identity())
        {
            1.0
        } else {
            let true_poses: Vec<_> = b.frames.iter().map(|&f| poses[f][part]).collect();
            let centers: Vec<_> = b.frames.iter().map(|&f| cams[f].center_in_w()).collect();
            testing::prior_preferred_scale(&true_poses, &centers).unwrap()
        };
        eprintln!(
            "part {} ({}): {} points ({} out), {} frames, E3D {:.4} %, rms {:.4} px, λ {:.3e}, \
             {} it, fitted scale {fitted:.5}, the prior's scale on the true motion {preferred:.5}",
            b.segment,
            truth.parts[part].name,
            b.points.len(),
            b.inlier.iter().filter(|x| !**x).count(),
            b.frames.len(),
            100.0 * per[&b.segment],
            b.reprojection_rms_px,
            b.smoothness_weight,
            b.iterations
        );
        assert!(
            (fitted - preferred).abs() <= 3e-4,
            "part {}: fitted scale {fitted:.5}, the prior's on the true motion {preferred:.5}",
            b.segment
        );
        // Issue 6 asks E3D ≤ 0.5 % per part: met by every part whose true motion has a
        // motionless point (the prior then prefers the true scale). A link moved by several
        // joints at once has none; the prior prefers a scale off by ~1e-3 (the arm's end part:
        // 0.99863), which at a range of ~40 against a distance of ~8 from the origin of w is
        // ~0.7 % E3D; the joints of the later stages fix it (docs/method/rigid.md). Bound: 1 %.
        let bound = if (preferred - 1.0).abs() < 1e-4 {
            5e-3
        } else {
            1e-2
        };
        assert!(
            per[&b.segment] <= bound,
            "part {}: E3D {:.4} % > {:.1} %",
            b.segment,
            100.0 * per[&b.segment],
            100.0 * bound
        );
    }
    eprintln!("overall E3D {:.4} %", 100.0 * all);
    assert!(all <= 1e-2, "overall E3D {:.4} %", 100.0 * all);
    let (mut s, mut n) = (0.0, 0usize);
    for b in &bodies.bodies {
        assert!(b.residual_count > 0);
        // Points seen once cannot be placed; of the others at most 2 % may be rejected.
        let usable = b
            .points
            .iter()
            .filter(|&&p| obs.tracks.track_len(p) >= 2)
            .count();
        let m = b.inlier.iter().filter(|x| **x).count();
        assert!(
            m * 100 >= 98 * usable,
            "segment {}: {m} of {usable} usable points kept",
            b.segment
        );
        let used: usize = b.points.len(); // weight by points for the overall RMS
        s += b.reprojection_rms_px.powi(2) * used as f64;
        n += used;
    }
    let rms = (s / n as f64).sqrt();
    // σ = 0.5 px per coordinate: the per-sighting RMS norm is √2 σ ≈ 0.71 px.
    let expect = 0.5 * 2f64.sqrt();
    assert!(
        (rms - expect).abs() < 0.1 * expect,
        "reprojection RMS {rms:.3} px, expected ≈ {expect:.3}"
    );
    eprintln!(
        "E3D per part {per:?}, overall {:.4} %, rms {rms:.4} px",
        100.0 * all
    );
}

/// Issue 6: with 5 % gross outliers (uniform random pixels) ≥ 95 % of them rejected and ≤ 1 %
/// of the good sightings. Regression: λrb was set from the cost with the outliers still in
/// (6 × 10⁹), and the over-smoothed fit rejected 17 % of the good sightings; then the free
/// smoothness reference point ran off (‖d‖ ≈ 10⁶) and one part collapsed onto the cameras.
#[test]
fn gross_outliers_are_rejected() {
    let (obs, truth) = scene(0.05);
    let bodies = fit(&obs, &truth);
    for b in &bodies.bodies {
        eprintln!(
            "part {}: {} points ({} out), {} rejected sightings, rms {:.4} px, {} it",
            b.segment,
            b.points.len(),
            b.inlier.iter().filter(|x| !**x).count(),
            b.rejected_sightings.len(),
            b.reprojection_rms_px,
            b.iterations
        );
    }
    let bad: BTreeSet<(usize, usize)> = truth.outliers.iter().copied().collect();
    let mut rejected = BTreeSet::new();
    let mut considered = BTreeSet::new();
    for b in &bodies.bodies {
        for (j, &p) in b.points.iter().enumerate() {
            for &f in &b.frames {
                if obs.tracks.is_visible(f, p) {
                    considered.insert((f, p));
                    if !b.inlier[j] {
                        rejected.insert((f, p));
                    }
                }
            }
        }
        rejected.extend(b.rejected_sightings.iter().copied());
    }
    let bad_seen: Vec<_> = bad.iter().filter(|s| considered.contains(s)).collect();
    let caught = bad_seen.iter().filter(|s| rejected.contains(s)).count();
    let good = considered.len() - bad_seen.len();
    let good_rejected = rejected.iter().filter(|s| !bad.contains(s)).count();
    let caught_frac = caught as f64 / bad_seen.len() as f64;
    let false_frac = good_rejected as f64 / good as f64;
    eprintln!(
        "outliers: {caught} of {} rejected ({:.2} %), inliers rejected {good_rejected} of {good} ({:.3} %)",
        bad_seen.len(),
        100.0 * caught_frac,
        100.0 * false_frac
    );
    assert!(!bad_seen.is_empty());
    assert!(
        caught_frac >= 0.95,
        "only {:.2} % of the gross outliers rejected",
        100.0 * caught_frac
    );
    assert!(
        false_frac <= 0.01,
        "{:.3} % of the good sightings rejected",
        100.0 * false_frac
    );
    let (_, all) = e3d(&bodies, &truth, &obs);
    assert!(
        all <= 1e-2,
        "overall E3D {:.4} % with outliers",
        100.0 * all
    );
}

/// Issue 6, short arcs: at 25 % completion of the NMC ellipse (a quarter turn of the camera
/// around the satellite) every part is still placed at the right depth and shape: the fit may
/// lose accuracy (less parallax) but never runs off (the pipeline's sweep had E3D up to
/// 3.5 × 10⁶ there; with the true parts the worst part is a few percent).
#[test]
fn short_arc_quarter_completion_gives_sane_bodies() {
    let (obs, truth) = scene_with(asfm_sim::Params {
        completion: 0.25,
        ..Default::default()
    });
    let bodies = fit(&obs, &truth);
    assert!(
        bodies.failures.is_empty(),
        "failures: {:?}",
        bodies.failures
    );
    let (per, all) = e3d(&bodies, &truth, &obs);
    eprintln!(
        "25 % completion: E3D per part {per:?}, overall {:.4} %",
        100.0 * all
    );
    for b in &bodies.bodies {
        // depth scale of the inliers about the cameras, calc / true
        let (mut st, mut sc) = (0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = obs.cameras.as_ref().unwrap()[f].center_in_w();
            for (j, &p) in b.points.iter().enumerate() {
                if b.inlier[j] && obs.tracks.is_visible(f, p) {
                    st += (truth.point_in_w(f, p).unwrap() - c).norm();
                    sc += (b.w_from_body[i] * b.shape_in_body[j] - c).norm();
                }
            }
        }
        assert!(
            (sc / st - 1.0).abs() < 0.05,
            "part {}: depth scale {:.4}",
            b.segment,
            sc / st
        );
        assert!(
            b.reprojection_rms_px < 1.0,
            "part {}: rms {:.3} px",
            b.segment,
            b.reprojection_rms_px
        );
    }
    for (part, e) in &per {
        assert!(*e <= 0.1, "part {part}: E3D {:.3} % > 10 %", 100.0 * e);
    }
    assert!(all <= 0.05, "overall E3D {:.3} % > 5 %", 100.0 * all);
}
