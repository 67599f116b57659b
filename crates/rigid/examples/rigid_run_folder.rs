//! Times the rigid stage on the inputs of a run folder (`asfm run --out DIR`): every segment's
//! init (`prepare_body`) and rounds (`PreparedBody::fit`) alone, then the whole stage. Run
//! with `cargo run --release -p asfm-rigid --example rigid_run_folder DIR`.

use asfm_rigid::{Params, prepare_body};
use asfm_types::{NoProgress, Observations, RaySpace, Segmentation};
use std::path::Path;
use std::time::Instant;

/// Prints the stage's status lines of the segments named on the command line.
struct Print;
impl asfm_types::Progress for Print {
    fn message(&self, text: &str) {
        println!("  {text}");
    }
}

fn main() {
    let verbose: Vec<usize> = std::env::args()
        .skip(2)
        .filter_map(|a| a.parse().ok())
        .collect();
    let dir = std::env::args()
        .nth(1)
        .expect("usage: rigid_run_folder RUN_DIR");
    let dir = Path::new(&dir);
    let (_, obs): (_, Observations) =
        asfm_io::read_artifact(&dir.join("observations.asfm")).expect("observations");
    let (_, rs): (_, RaySpace) =
        asfm_io::read_artifact(&dir.join("rayspace.asfm")).expect("rayspace");
    let (_, seg): (_, Segmentation) =
        asfm_io::read_artifact(&dir.join("segmentation.asfm")).expect("segmentation");
    let params = Params::default();
    let (mut t_init, mut t_fit) = (0.0, 0.0);
    for s in 0..seg.segments {
        let pts = seg.members(s);
        let fixed = seg.main_body == Some(s);
        let t0 = Instant::now();
        let pre = prepare_body(&obs, &rs, s, &pts, fixed, &[], &params);
        let ti = t0.elapsed().as_secs_f64();
        t_init += ti;
        let Ok(pre) = pre else {
            println!("segment {s}: {:?}", pre.err());
            continue;
        };
        let t1 = Instant::now();
        let body = if verbose.contains(&s) {
            pre.fit_from(pre.initial(), &Print).map(|(b, st)| {
                let r = st
                    .shape
                    .iter()
                    .zip(&b.inlier)
                    .filter(|(_, i)| **i)
                    .map(|(x, _)| x.norm())
                    .fold(0.0, f64::max);
                println!("  |d| {:.3}, radius {r:.3}", st.origin_in_body.norm());
                b
            })
        } else {
            pre.fit(&NoProgress)
        };
        let tf = t1.elapsed().as_secs_f64();
        t_fit += tf;
        match body {
            Ok(b) => println!(
                "segment {s}: {} points, {} frames: init {ti:.3} s, fit {tf:.3} s, {} it, rms {:.3} px",
                b.points.len(),
                b.frames.len(),
                b.iterations,
                b.reprojection_rms_px
            ),
            Err(e) => println!("segment {s}: {e}"),
        }
    }
    println!("sequential: init {t_init:.3} s, fit {t_fit:.3} s");
    let input = asfm_rigid::Input {
        observations: &obs,
        rayspace: &rs,
        segmentation: &seg,
    };
    let t = Instant::now();
    let out = asfm_rigid::run(&input, &params, &NoProgress).expect("rigid runs");
    println!(
        "run ({} threads): {:.3} s, {} bodies, failures {:?}",
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64(),
        out.bodies.len(),
        out.failures
    );
    if let Ok((_, truth)) =
        asfm_io::read_artifact::<asfm_types::GroundTruth>(&dir.join("truth.asfm"))
    {
        report(&out, &obs, &truth);
    }
    for name in ["rigid.asfm", "merged.asfm"] {
        if let Ok((_, truth)) =
            asfm_io::read_artifact::<asfm_types::GroundTruth>(&dir.join("truth.asfm"))
        {
            if name == "rigid.asfm" {
                if let Ok((_, r)) =
                    asfm_io::read_artifact::<asfm_types::RigidBodies>(&dir.join(name))
                {
                    println!("{name} of the run folder:");
                    report(&r, &obs, &truth);
                }
            } else if let Ok((_, m)) = asfm_io::read_artifact::<asfm_types::Merged>(&dir.join(name))
            {
                println!("{name} of the run folder:");
                let r = m.bodies.clone();
                report(&r, &obs, &truth);
                depths(&r, &obs, &rs, &truth);
            }
        }
    }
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

/// Per body: the median depth in the cameras of its inlier sightings as fitted, of their
/// ray-space estimates and of the truth.
fn depths(
    bodies: &asfm_types::RigidBodies,
    obs: &Observations,
    rs: &RaySpace,
    truth: &asfm_types::GroundTruth,
) {
    let cams = obs.cameras.as_ref().unwrap();
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    for b in &bodies.bodies {
        let (mut zf, mut zr, mut zt) = (vec![], vec![], vec![]);
        for (i, &f) in b.frames.iter().enumerate() {
            let cam_from_w = cams[f].w_from_cam.inverse();
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                zf.push((cam_from_w * (b.w_from_body[i] * b.shape_in_body[j])).z);
                if let Some(t) = truth.point_in_w(f, p) {
                    zt.push((cam_from_w * t).z);
                }
                if let Some(e) = rs.points[p].estimates.iter().find(|e| e.frame == f) {
                    zr.push((cam_from_w * e.p_in_w).z);
                }
            }
        }
        println!(
            "  body {}: median depth fit {:.2}, ray space {:.2}, truth {:.2}",
            b.segment,
            med(zf),
            med(zr),
            med(zt)
        );
    }
}
