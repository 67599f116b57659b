//! Times every segment of the default NMC scene (oracle segmentation), the init
//! (`prepare_body`) apart from the rounds (`PreparedBody::fit`). Run with
//! `cargo run --release -p asfm-rigid --example rigid_timing [outlier_fraction] [completion]`.

use asfm_rigid::{Params, prepare_body, testing};
use asfm_types::NoProgress;
use std::time::Instant;

/// Prints the stage's status lines.
struct Print;
impl asfm_types::Progress for Print {
    fn message(&self, text: &str) {
        println!("  {text}");
    }
}

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sim_params = asfm_sim::Params {
        outlier_fraction: args.first().copied().unwrap_or(0.0),
        completion: args.get(1).copied().unwrap_or(1.0),
        ..Default::default()
    };
    let sim =
        asfm_sim::run(&asfm_sim::Input::default(), &sim_params, &NoProgress).expect("sim runs");
    let (obs, truth) = (sim.observations, sim.truth);
    let rs = testing::rayspace_from_truth(&obs, &truth, 0.3, 1);
    let seg = testing::segmentation_from_truth(&truth);
    let mut params = Params::default();
    if let Some(t) = args.get(2) {
        params.cost_tolerance = *t;
    }
    let t_all = Instant::now();
    for s in 0..seg.segments {
        let pts = seg.members(s);
        let fixed = seg.main_body == Some(s);
        let t0 = Instant::now();
        let pre = prepare_body(&obs, &rs, s, &pts, fixed, &[], &params);
        let t_init = t0.elapsed().as_secs_f64();
        let Ok(pre) = pre else {
            println!("segment {s}: {:?}", pre.err());
            continue;
        };
        let t1 = Instant::now();
        let body = pre.fit_from(pre.initial(), &Print).map(|(b, st)| {
            let r = st.shape.iter().map(|x| x.norm()).fold(0.0, f64::max);
            println!(
                "  reference point |d| {:.3}, shape radius {r:.3}",
                st.origin_in_body.norm()
            );
            b
        });
        let t_fit = t1.elapsed().as_secs_f64();
        match body {
            Ok(b) => println!(
                "segment {s}: {} points, {} frames, fixed {fixed}: init {t_init:.3} s, fit {t_fit:.3} s, {} it, rms {:.3} px, {} out, {} rejected sightings",
                b.points.len(),
                b.frames.len(),
                b.iterations,
                b.reprojection_rms_px,
                b.inlier.iter().filter(|x| !**x).count(),
                b.rejected_sightings.len()
            ),
            Err(e) => println!("segment {s}: fit failed {e}"),
        }
    }
    println!("sequential total {:.3} s", t_all.elapsed().as_secs_f64());
    let t = Instant::now();
    let input = asfm_rigid::Input {
        observations: &obs,
        rayspace: &rs,
        segmentation: &seg,
    };
    let out = asfm_rigid::run(&input, &params, &NoProgress).expect("rigid runs");
    println!(
        "run (rayon, {} threads): {:.3} s, {} bodies, {} failures {:?}",
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64(),
        out.bodies.len(),
        out.failures.len(),
        out.failures
    );
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    format!("{out:?}").hash(&mut h);
    println!("  output digest {:016x}", h.finish());
    report(&out, &obs, &truth);
}

/// E3D per body and overall (seed eq. 21 over the inliers seen per frame), depth scale, and
/// the outlier bookkeeping against the truth.
fn report(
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
