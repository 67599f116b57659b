//! What the rigid examples share: a progress sink that prints, and the E3D / outlier report
//! of a set of bodies against the truth.
#![allow(dead_code)]

/// Prints the stage's status lines.
pub struct Print;
impl asfm_types::Progress for Print {
    fn message(&self, text: &str) {
        println!("  {text}");
    }
}

/// E3D per body and overall (seed eq. 21 over the inliers seen per frame), depth scale, and
/// the outlier bookkeeping against the truth.
pub fn report(
    bodies: &asfm_types::RigidBodies,
    obs: &asfm_types::Observations,
    truth: &asfm_types::GroundTruth,
) {
    use std::collections::BTreeSet;
    let frames = obs.frames();
    let (mut all_d2, mut all_t2) = (vec![0.0; frames], vec![0.0; frames]);
    for b in &bodies.bodies {
        let (mut num, mut den) = (0.0, 0.0);
        let (mut st, mut sc) = (0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = obs.cameras.as_ref().unwrap()[f].center_in_w();
            let (mut d2, mut t2) = (0.0, 0.0);
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let t = truth.point_in_w(f, p).unwrap();
                let calc = b.w_from_body[i] * b.shape_in_body[j];
                d2 += (t - calc).norm_squared();
                t2 += t.coords.norm_squared();
                st += (t - c).norm();
                sc += (calc - c).norm();
            }
            num += d2.sqrt();
            den += t2.sqrt();
            all_d2[f] += d2;
            all_t2[f] += t2;
        }
        println!(
            "  body {}: E3D {:.4} %, depth scale {:.5}, rms {:.3} px, λ {:.3e}, {} it",
            b.segment,
            100.0 * num / den,
            sc / st,
            b.reprojection_rms_px,
            b.smoothness_weight,
            b.iterations
        );
    }
    let num: f64 = all_d2.iter().map(|x| x.sqrt()).sum();
    let den: f64 = all_t2.iter().map(|x| x.sqrt()).sum();
    println!("  overall E3D {:.4} %", 100.0 * num / den);
    let bad: BTreeSet<(usize, usize)> = truth.outliers.iter().copied().collect();
    let (mut rejected, mut considered) = (BTreeSet::new(), BTreeSet::new());
    let (mut pts_out, mut pts_usable) = (0, 0);
    for b in &bodies.bodies {
        for (j, &p) in b.points.iter().enumerate() {
            if obs.tracks.track_len(p) >= 2 {
                pts_usable += 1;
                if !b.inlier[j] {
                    pts_out += 1;
                }
            }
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
    let bad_seen = bad.iter().filter(|s| considered.contains(s)).count();
    let caught = bad
        .iter()
        .filter(|s| considered.contains(s) && rejected.contains(s))
        .count();
    let good = considered.len() - bad_seen;
    let good_rejected = rejected.iter().filter(|s| !bad.contains(s)).count();
    println!(
        "  outliers: {caught} of {bad_seen} rejected; inliers rejected {good_rejected} of {good} ({:.3} %); points out {pts_out} of {pts_usable} usable",
        100.0 * good_rejected as f64 / good.max(1) as f64
    );
}
