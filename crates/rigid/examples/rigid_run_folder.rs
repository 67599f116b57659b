//! Times the rigid stage on the inputs of a run folder (`asfm run --out DIR`): every segment's
//! init (`prepare_body`) and rounds (`PreparedBody::fit`) alone, then the whole stage; then,
//! against the folder's truth, the E3D of every body of `rigid.asfm` and `merged.asfm` and per
//! true part of `model.asfm`, each body's best scale about the cameras, the E3D left after it
//! and how far its rotations are from the truth's up to a constant (a wrong rotation basin).
//! Run with `cargo run --release -p asfm-rigid --example rigid_run_folder DIR [SEGMENT...]`;
//! for the segments named, the rounds' status lines, the init's rotations against the truth,
//! and fits from the init, from the true motion and from the depth-reversed twin of the fit.
//! `PER_FRAME=3,8` prints the per-frame rotation error of those bodies; `DESPIN=1` also fits
//! from starts that take a spin about the fitted shape's long axis off the fit and prints the
//! fit's extra rotation against the truth (axis in the body and in the camera frame).

use asfm_rigid::{Params, prepare_body};
use asfm_types::{NoProgress, Observations, RaySpace, Segmentation};
use std::path::Path;
use std::time::Instant;

#[path = "common/mod.rs"]
mod common;
use common::{Print, report};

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
    let mut params = Params::default();
    // `INIT_SEED=n`, `INIT_SEEDS=n`, `INIT_RATE=r`: the init's random seed, seed count and
    // largest rate.
    if let Some(v) = std::env::var("INIT_SEED").ok().and_then(|v| v.parse().ok()) {
        params.seed = v;
    }
    if let Some(v) = std::env::var("INIT_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.init_seeds = v;
    }
    if let Some(v) = std::env::var("INIT_RATE").ok().and_then(|v| v.parse().ok()) {
        params.init_max_rate_rad_per_frame = v;
    }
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
        if verbose.contains(&s)
            && let Ok((_, truth)) =
                asfm_io::read_artifact::<asfm_types::GroundTruth>(&dir.join("truth.asfm"))
        {
            init_angles(&pre, &obs, &truth);
            from_truth(&pre, &obs, &truth);
        }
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
    let Ok((_, truth)) = asfm_io::read_artifact::<asfm_types::GroundTruth>(&dir.join("truth.asfm"))
    else {
        return;
    };
    report(&out, &obs, &truth);
    if let Ok((_, model)) =
        asfm_io::read_artifact::<asfm_types::ArticulatedModel>(&dir.join("model.asfm"))
    {
        println!("model.asfm of the run folder, E3D per true part (eq. 21, no alignment):");
        for (part, pt) in truth.parts.iter().enumerate() {
            let (mut num, mut den) = (0.0, 0.0);
            for f in 0..obs.frames() {
                let (mut d2, mut t2) = (0.0, 0.0);
                for p in 0..obs.points() {
                    if truth.point_part[p] != part || !obs.tracks.is_visible(f, p) {
                        continue;
                    }
                    let (Some(c), Some(t)) = (model.point_in_w(f, p), truth.point_in_w(f, p))
                    else {
                        continue;
                    };
                    d2 += (t - c).norm_squared();
                    t2 += t.coords.norm_squared();
                }
                num += f64::sqrt(d2);
                den += f64::sqrt(t2);
            }
            println!("  {:<12} E3D {:.4} %", pt.name, 100.0 * num / den);
        }
    }
    if let Ok((_, r)) = asfm_io::read_artifact::<asfm_types::RigidBodies>(&dir.join("rigid.asfm")) {
        println!("rigid.asfm of the run folder:");
        report(&r, &obs, &truth);
        motion(&r, &obs, &truth);
    }
    if let Ok((_, m)) = asfm_io::read_artifact::<asfm_types::Merged>(&dir.join("merged.asfm")) {
        println!("merged.asfm of the run folder:");
        report(&m.bodies, &obs, &truth);
        motion(&m.bodies, &obs, &truth);
        depths(&m.bodies, &obs, &rs, &truth);
    }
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
        // the scale about the cameras that best maps the ray-space estimates onto the truth
        let (mut num, mut den) = (0.0, 0.0);
        for &f in &b.frames {
            let c = cams[f].center_in_w();
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                if let (Some(t), Some(e)) = (
                    truth.point_in_w(f, p),
                    rs.points[p].estimates.iter().find(|e| e.frame == f),
                ) {
                    num += (t - c).dot(&(e.p_in_w - c));
                    den += (e.p_in_w - c).norm_squared();
                }
            }
        }
        println!(
            "  body {}: median depth fit {:.2}, ray space {:.2}, truth {:.2}; ray space's best scale to the truth {:.5}",
            b.segment,
            med(zf),
            med(zr),
            med(zt),
            num / den
        );
    }
}

/// Per body: its majority true part, the scale about the cameras that best maps it onto the
/// truth and the E3D left after it, and how far its rotations are from the true part's up to
/// one constant rotation (largest geodesic angle of `R_true,kᵀ R_fit,k` from that of the first
/// frame, degrees): a wrong rotation basin shows as a large angle at a small E3D-after-scale
/// gap, or both.
fn motion(bodies: &asfm_types::RigidBodies, obs: &Observations, truth: &asfm_types::GroundTruth) {
    let cams = obs.cameras.as_ref().unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    for b in &bodies.bodies {
        let mut votes = vec![0usize; truth.parts.len()];
        for (j, &p) in b.points.iter().enumerate() {
            if b.inlier[j] {
                votes[truth.point_part[p]] += 1;
            }
        }
        let part = (0..votes.len()).max_by_key(|&k| votes[k]).unwrap();
        let purity = votes[part] as f64 / votes.iter().sum::<usize>().max(1) as f64;
        let s = asfm_rigid::testing::best_scale_about_cameras(b, obs, truth).unwrap_or(f64::NAN);
        let (mut num, mut den) = (0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = cams[f].center_in_w().coords;
            let (mut d2, mut t2) = (0.0, 0.0);
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let t = truth.point_in_w(f, p).unwrap().coords;
                let x = (b.w_from_body[i] * b.shape_in_body[j]).coords;
                d2 += (t - (c + s * (x - c))).norm_squared();
                t2 += t.norm_squared();
            }
            num += d2.sqrt();
            den += t2.sqrt();
        }
        let g0 = poses[b.frames[0]][part].rotation.inverse() * b.w_from_body[0].rotation;
        // over the frames in which at least 10 of its points are seen
        let worst = b
            .frames
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                b.points
                    .iter()
                    .filter(|&&p| obs.tracks.is_visible(**f, p))
                    .count()
                    >= 10
            })
            .map(|(i, &f)| {
                let g = poses[f][part].rotation.inverse() * b.w_from_body[i].rotation;
                g.angle_to(&g0).to_degrees()
            })
            .fold(0.0, f64::max);
        if std::env::var("PER_FRAME")
            .is_ok_and(|v| v.split(',').any(|x| x == b.segment.to_string()))
        {
            let line: Vec<String> = b
                .frames
                .iter()
                .enumerate()
                .step_by(4)
                .map(|(i, &f)| {
                    let g = poses[f][part].rotation.inverse() * b.w_from_body[i].rotation;
                    let seen = b
                        .points
                        .iter()
                        .filter(|&&p| obs.tracks.is_visible(f, p))
                        .count();
                    format!("{f}:{:.0}°/{seen}", g.angle_to(&g0).to_degrees())
                })
                .collect();
            println!("    frame:angle/seen {}", line.join(" "));
        }
        println!(
            "  body {}: part {} (purity {purity:.3}), frames {}-{}, best scale {s:.5}, E3D after it {:.4} %, rotation off a constant by up to {worst:.2}° (frames with ≥ 10 points seen)",
            b.segment,
            truth.parts[part].name,
            b.frames[0],
            b.frames[b.frames.len() - 1],
            100.0 * num / den
        );
    }
}

/// The init's rotations against the truth's (the majority true part of the segment): the
/// geodesic angle of `R_true,kᵀ R_init,k` from that of the first frame, every 4th frame.
fn init_angles(
    pre: &asfm_rigid::PreparedBody,
    obs: &Observations,
    truth: &asfm_types::GroundTruth,
) {
    let mut votes = vec![0usize; truth.parts.len()];
    for &p in pre.points() {
        votes[truth.point_part[p]] += 1;
    }
    let part = (0..votes.len()).max_by_key(|&k| votes[k]).unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    let init = pre.initial();
    let frames = pre.frames();
    let g0 = poses[frames[0]][part].rotation.inverse() * init.rotations[0];
    let line: Vec<String> = frames
        .iter()
        .enumerate()
        .step_by(4)
        .map(|(i, &f)| {
            let g = poses[f][part].rotation.inverse() * init.rotations[i];
            let seen = pre
                .points()
                .iter()
                .filter(|&&p| obs.tracks.is_visible(f, p))
                .count();
            format!("{f}:{:.0}°/{seen}", g.angle_to(&g0).to_degrees())
        })
        .collect();
    println!(
        "  init vs truth ({}): frame:angle/seen {}",
        truth.parts[part].name,
        line.join(" ")
    );
    let own: Vec<String> = frames
        .iter()
        .enumerate()
        .step_by(8)
        .map(|(i, &f)| {
            format!(
                "{f}: init {:.0}° truth {:.0}°",
                init.rotations[i].angle_to(&init.rotations[0]).to_degrees(),
                poses[f][part]
                    .rotation
                    .angle_to(&poses[frames[0]][part].rotation)
                    .to_degrees()
            )
        })
        .collect();
    println!("  own rotation since the first frame: {}", own.join(", "));
}

/// Fits the segment from the true motion (the majority part's poses and true shape) and prints
/// the costs: whether the init's basin or the truth's is lower.
fn from_truth(pre: &asfm_rigid::PreparedBody, obs: &Observations, truth: &asfm_types::GroundTruth) {
    use asfm_types::geom::V3;
    let mut votes = vec![0usize; truth.parts.len()];
    for &p in pre.points() {
        votes[truth.point_part[p]] += 1;
    }
    let part = (0..votes.len()).max_by_key(|&k| votes[k]).unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    let frames = pre.frames();
    // every point in the part frame, from its first sighting
    let in_part: Vec<V3> = pre
        .points()
        .iter()
        .map(|&p| {
            let f = (0..obs.frames())
                .find(|&f| obs.tracks.is_visible(f, p))
                .unwrap_or(frames[0]);
            (poses[f][part].inverse() * truth.point_in_w(f, p).unwrap()).coords
        })
        .collect();
    let used = pre.point_used();
    let n = used.iter().filter(|u| **u).count().max(1) as f64;
    let c: V3 = in_part
        .iter()
        .zip(used)
        .filter(|(_, u)| **u)
        .map(|(x, _)| *x)
        .sum::<V3>()
        / n;
    let mut start = pre.initial().clone();
    for (k, &f) in frames.iter().enumerate() {
        start.rotations[k] = poses[f][part].rotation;
        start.translations[k] = (poses[f][part] * nalgebra::Point3::from(c)).coords;
    }
    for (x, p) in start.shape.iter_mut().zip(&in_part) {
        *x = p - c;
    }
    start.origin_in_body = V3::zeros();
    // the fitted shape against the true one (both centered on the majority part's used points):
    // principal extents, sorted
    if let Ok((fb, _)) = pre.fit_from(pre.initial(), &NoProgress) {
        let idx: Vec<usize> = (0..pre.points().len())
            .filter(|&j| used[j] && truth.point_part[pre.points()[j]] == part && fb.inlier[j])
            .collect();
        let extents = |xs: Vec<V3>| {
            let m = xs.iter().sum::<V3>() / xs.len().max(1) as f64;
            let mut c = nalgebra::Matrix3::zeros();
            for x in &xs {
                c += (x - m) * (x - m).transpose();
            }
            let mut e: Vec<f64> = c
                .symmetric_eigen()
                .eigenvalues
                .iter()
                .map(|v| (v.max(0.0) / xs.len().max(1) as f64).sqrt())
                .collect();
            e.sort_by(f64::total_cmp);
            e
        };
        let fit_e = extents(idx.iter().map(|&j| fb.shape_in_body[j].coords).collect());
        let true_e = extents(idx.iter().map(|&j| in_part[j]).collect());
        println!(
            "  shape extents (RMS along the principal axes): fit {:.3} {:.3} {:.3}, truth {:.3} {:.3} {:.3}",
            fit_e[0], fit_e[1], fit_e[2], true_e[0], true_e[1], true_e[2]
        );
    }
    // Starts that take a spin about the fitted shape's long principal axis off the fit
    // (`DESPIN=1`): R_k ← R_k exp(−ω (k − 0) â), for a few rates ω, rad per frame.
    if std::env::var("DESPIN").is_ok()
        && let Ok((fb, st)) = pre.fit_from(pre.initial(), &NoProgress)
    {
        let xs: Vec<V3> = (0..st.shape.len())
            .filter(|&j| fb.inlier[j])
            .map(|j| st.shape[j])
            .collect();
        let mut c = nalgebra::Matrix3::zeros();
        for x in &xs {
            c += x * x.transpose();
        }
        let eig = c.symmetric_eigen();
        let imax = eig.eigenvalues.imax();
        let axis = eig.eigenvectors.column(imax).into_owned();
        println!(
            "  principal axes (body, columns by increasing extent): {:.2}",
            eig.eigenvectors
        );
        let cams = obs.cameras.as_ref().unwrap();
        let g0 = poses[frames[0]][part].rotation.inverse() * st.rotations[0];
        for (k, &f) in frames.iter().enumerate().step_by(8) {
            let g = poses[f][part].rotation.inverse() * st.rotations[k];
            let delta = g0.inverse() * g; // in the fit's body frame
            if let Some((ax, ang)) = delta.axis_angle() {
                let in_w = st.rotations[k] * ax.into_inner();
                let in_cam = cams[f].w_from_cam.rotation.inverse() * in_w;
                println!(
                    "    frame {f}: extra rotation {:.0}° about body {:.2?}, camera {:.2?}",
                    ang.to_degrees(),
                    ax.as_slice(),
                    in_cam.as_slice()
                );
            }
        }
        for w in [-0.06, -0.04, -0.02, 0.02, 0.04, 0.06] {
            let mut start = st.clone();
            for (k, &f) in frames.iter().enumerate() {
                let t = (f - frames[0]) as f64;
                start.rotations[k] =
                    st.rotations[k] * nalgebra::UnitQuaternion::from_scaled_axis(axis * (-w * t));
            }
            // keep the centroid path: the shape's centroid is the body origin
            match pre.fit_from(&start, &NoProgress) {
                Ok((b, _)) => {
                    let g0 = poses[frames[0]][part].rotation.inverse() * b.w_from_body[0].rotation;
                    let worst = frames
                        .iter()
                        .enumerate()
                        .map(|(i, &f)| {
                            (poses[f][part].rotation.inverse() * b.w_from_body[i].rotation)
                                .angle_to(&g0)
                                .to_degrees()
                        })
                        .fold(0.0, f64::max);
                    println!(
                        "  despin ω {w:+.2}: normalized {:.4}, rms {:.4} px, rotation off a constant by up to {worst:.1}°",
                        asfm_rigid::normalized_cost(&b),
                        b.reprojection_rms_px
                    );
                }
                Err(e) => println!("  despin ω {w:+.2}: {e}"),
            }
        }
    }
    let c_init = pre.cost(pre.initial()).unwrap_or(f64::NAN);
    let c_true = pre.cost(&start).unwrap_or(f64::NAN);
    let a = pre.fit(&NoProgress);
    let b = pre.fit_from(&start, &NoProgress);
    let show = |r: &Result<asfm_types::RigidBody, asfm_rigid::Error>| match r {
        Ok(b) => format!(
            "cost {:.4e}, normalized {:.4}, rms {:.4} px, λ {:.3e}, inliers {}",
            b.cost,
            asfm_rigid::normalized_cost(b),
            b.reprojection_rms_px,
            b.smoothness_weight,
            b.inlier.iter().filter(|x| **x).count()
        ),
        Err(e) => format!("{e}"),
    };
    println!(
        "  start cost: init {c_init:.4e}, truth {c_true:.4e} (λ {:.3e})",
        pre.smoothness_weight()
    );
    println!("  fit from the init:  {}", show(&a));
    println!("  fit from the truth: {}", show(&b.map(|x| x.0)));
    // the depth-reversed twin of the fit from the init
    if let Ok((_, st)) = pre.fit_from(pre.initial(), &NoProgress) {
        let cams = obs.cameras.as_ref().unwrap();
        let m = nalgebra::Matrix3::from_diagonal(&V3::new(1.0, 1.0, -1.0));
        let mut tw = st.clone();
        for (k, &f) in frames.iter().enumerate() {
            let c = cams[f]
                .w_from_cam
                .rotation
                .to_rotation_matrix()
                .into_inner();
            let r = st.rotations[k].to_rotation_matrix().into_inner();
            let r2 = c * m * c.transpose() * r * m;
            tw.rotations[k] = nalgebra::UnitQuaternion::from_matrix(&r2);
        }
        for x in &mut tw.shape {
            *x = m * *x;
        }
        tw.origin_in_body = m * st.origin_in_body;
        println!(
            "  twin start cost {:.4e} (fit {:.4e})",
            pre.cost(&tw).unwrap_or(f64::NAN),
            pre.cost(&st).unwrap_or(f64::NAN)
        );
        let t = pre.fit_from(&tw, &NoProgress);
        println!(
            "  fit from the twin:  {}",
            show(
                &t.as_ref()
                    .map(|x| x.0.clone())
                    .map_err(|e| asfm_rigid::Error::Numerical {
                        reason: format!("{e}")
                    })
            )
        );
        if let Ok((tb, _)) = t {
            let g0 = poses[frames[0]][part].rotation.inverse() * tb.w_from_body[0].rotation;
            let worst = frames
                .iter()
                .enumerate()
                .map(|(i, &f)| {
                    (poses[f][part].rotation.inverse() * tb.w_from_body[i].rotation)
                        .angle_to(&g0)
                        .to_degrees()
                })
                .fold(0.0, f64::max);
            println!("  twin fit: rotation off a constant by up to {worst:.2}°");
        }
    }
}
