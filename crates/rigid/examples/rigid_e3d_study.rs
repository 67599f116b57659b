//! Where the rigid stage's E3D comes from, on the default NMC scene with the true parts:
//! per body the E3D, the scale about the cameras that best aligns the fit to the truth (the one
//! direction the pixels cannot see), the E3D after that scale, and the scale the smoothness
//! prior itself prefers on the *true* motion. Run with
//! `cargo run --release -p asfm-rigid --example rigid_e3d_study [noise_px] [lambda] [seed]`
//! (`lambda` 0: adapted as in the stage; otherwise fixed). Environment: `FLYBY=1` for the
//! fly-by route, `FRAMES=n` for n images, `PER_FRAME=1` to print the per-frame scale.

use asfm_rigid::{Params, prepare_body, testing};
use asfm_types::geom::V3;
use asfm_types::{NoProgress, RigidBody};
use nalgebra::{Matrix3, Matrix4, Vector4};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sim_params = asfm_sim::Params {
        noise_px: args.first().copied().unwrap_or(0.5),
        seed: args.get(2).copied().unwrap_or(1.0) as u64,
        frames: std::env::var("FRAMES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(100),
        route: if std::env::var("FLYBY").is_ok() {
            asfm_sim::Route::Flyby
        } else {
            asfm_sim::Route::Nmc
        },
        ..Default::default()
    };
    let lambda = args.get(1).copied().unwrap_or(0.0);
    let sim =
        asfm_sim::run(&asfm_sim::Input::default(), &sim_params, &NoProgress).expect("sim runs");
    let (obs, truth) = (sim.observations, sim.truth);
    let cams = obs.cameras.clone().expect("cameras");
    let rs = testing::rayspace_from_truth(&obs, &truth, 0.3, 1);
    let seg = testing::segmentation_from_truth(&truth);
    let mut params = Params::default();
    if lambda > 0.0 {
        params.adapt_smoothness = false;
        params.smoothness_weight_init = lambda;
    }
    println!(
        "noise {} px, λ {}",
        sim_params.noise_px,
        if lambda > 0.0 {
            format!("{lambda}")
        } else {
            "adapted".into()
        }
    );
    println!(
        "seg  part           frames  rms px   λ         E3D %   scale*    E3D@scale* %  prior s (1st diff) (2nd diff) (1st diff / range) (2nd / range) (body-frame velocity change)"
    );
    let (mut all_d2, mut all_t2, mut all_a2) = (
        vec![0.0; obs.frames()],
        vec![0.0; obs.frames()],
        vec![0.0; obs.frames()],
    );
    for s in 0..seg.segments {
        let pts = seg.members(s);
        let fixed = seg.main_body == Some(s);
        let Ok(pre) = prepare_body(&obs, &rs, s, &pts, fixed, &[], &params) else {
            println!("segment {s}: prepare failed");
            continue;
        };
        let b: RigidBody = match pre.fit(&NoProgress) {
            Ok(b) => b,
            Err(e) => {
                println!("segment {s}: {e}");
                continue;
            }
        };
        let part = truth.point_part[b.points[0]];
        // best scale about the cameras
        let (mut num, mut den) = (0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = cams[f].center_in_w().coords;
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let t = truth.point_in_w(f, p).unwrap().coords - c;
                let x = (b.w_from_body[i] * b.shape_in_body[j]).coords - c;
                num += t.dot(&x);
                den += x.norm_squared();
            }
        }
        let sc = if fixed { 1.0 } else { num / den };
        let (mut e_n, mut e_d, mut a_n) = (0.0, 0.0, 0.0);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = cams[f].center_in_w().coords;
            let (mut d2, mut t2, mut a2) = (0.0, 0.0, 0.0);
            for (j, &p) in b.points.iter().enumerate() {
                if !b.inlier[j] || !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let t = truth.point_in_w(f, p).unwrap().coords;
                let x = (b.w_from_body[i] * b.shape_in_body[j]).coords;
                d2 += (t - x).norm_squared();
                a2 += (t - (c + sc * (x - c))).norm_squared();
                t2 += t.norm_squared();
            }
            e_n += d2.sqrt();
            a_n += a2.sqrt();
            e_d += t2.sqrt();
            all_d2[f] += d2;
            all_a2[f] += a2;
            all_t2[f] += t2;
        }
        // per-frame scale about the camera: what is left after it
        let (mut pf_n, mut sk) = (0.0, vec![]);
        for (i, &f) in b.frames.iter().enumerate() {
            let c = cams[f].center_in_w().coords;
            let mut pairs = vec![];
            for (j, &p) in b.points.iter().enumerate() {
                if b.inlier[j] && obs.tracks.is_visible(f, p) {
                    pairs.push((
                        truth.point_in_w(f, p).unwrap().coords - c,
                        (b.w_from_body[i] * b.shape_in_body[j]).coords - c,
                    ));
                }
            }
            let n: f64 = pairs.iter().map(|(t, x)| t.dot(x)).sum();
            let d: f64 = pairs.iter().map(|(_, x)| x.norm_squared()).sum();
            let s_k = if fixed || d == 0.0 { 1.0 } else { n / d };
            sk.push(s_k);
            pf_n += pairs
                .iter()
                .map(|(t, x)| (t - s_k * x).norm_squared())
                .sum::<f64>()
                .sqrt();
        }
        if std::env::var("PER_FRAME").is_ok() && !fixed {
            let line: Vec<String> = sk
                .iter()
                .step_by(5)
                .map(|x| format!("{:+.2}", 1e3 * (x - 1.0)))
                .collect();
            println!(
                "     per-frame scale − 1 (‰, every 5th): {}",
                line.join(" ")
            );
        }
        println!(
            "     after a per-frame scale: E3D {:.4} %",
            100.0 * pf_n / e3d_den(&b, &obs, &truth)
        );
        // the scale the smoothness prior prefers on the true motion (free reference point)
        let (s1, s2, s3, s4, s5) = if fixed {
            (1.0, 1.0, 1.0, 1.0, 1.0)
        } else {
            let poses = truth.w_from_part.as_ref().unwrap();
            let rt: Vec<(Matrix3<f64>, V3, V3)> = b
                .frames
                .iter()
                .map(|&f| {
                    let p = poses[f][part];
                    (
                        p.rotation.to_rotation_matrix().into_inner(),
                        p.translation.vector,
                        cams[f].center_in_w().coords,
                    )
                })
                .collect();
            (
                prior_scale(&rt, 1),
                prior_scale(&rt, 2),
                prior_scale_normalized(&rt),
                prior_scale_normalized2(&rt),
                prior_scale_twist(&rt),
            )
        };
        if std::env::var("RATES").is_ok() && !fixed {
            let poses = truth.w_from_part.as_ref().unwrap();
            let steps: Vec<f64> = b
                .frames
                .windows(2)
                .map(|w| {
                    poses[w[1]][part]
                        .rotation
                        .angle_to(&poses[w[0]][part].rotation)
                        / (w[1] - w[0]) as f64
                })
                .collect();
            let mean = steps.iter().sum::<f64>() / steps.len().max(1) as f64;
            let max = steps.iter().copied().fold(0.0, f64::max);
            let total = poses[b.frames[b.frames.len() - 1]][part]
                .rotation
                .angle_to(&poses[b.frames[0]][part].rotation);
            println!(
                "     true rotation rate: mean {mean:.4}, max {max:.4} rad per frame; first to last frame {total:.3} rad"
            );
        }
        println!(
            "{s:>3}  {:<14} {:>5}  {:.3}  {:.3e}  {:.4}  {:.5}  {:.4}        {:.5}  {:.5}  {:.5}  {:.5}  {:.5}",
            truth.parts[part].name,
            b.frames.len(),
            b.reprojection_rms_px,
            b.smoothness_weight,
            100.0 * e_n / e_d,
            sc,
            100.0 * a_n / e_d,
            s1,
            s2,
            s3,
            s4,
            s5
        );
    }
    let tot = |v: &[f64]| v.iter().map(|x| x.sqrt()).sum::<f64>();
    println!(
        "overall E3D {:.4} %, after the per-body scale {:.4} %",
        100.0 * tot(&all_d2) / tot(&all_t2),
        100.0 * tot(&all_a2) / tot(&all_t2)
    );
}

/// The scale s (about the cameras: `P → C + s (P − C)`) minimizing the `order`-th difference
/// smoothness of the path of a free reference point `R_k d + T_k` of the true motion, jointly
/// with `d`: linear least squares in (s, e = s d).
fn prior_scale(rt: &[(Matrix3<f64>, V3, V3)], order: usize) -> f64 {
    let diff = |k: usize| -> (Matrix3<f64>, V3, V3) {
        if order == 1 {
            (
                rt[k + 1].0 - rt[k].0,
                rt[k + 1].1 - rt[k].1,
                rt[k + 1].2 - rt[k].2,
            )
        } else {
            (
                rt[k + 2].0 - 2.0 * rt[k + 1].0 + rt[k].0,
                rt[k + 2].1 - 2.0 * rt[k + 1].1 + rt[k].1,
                rt[k + 2].2 - 2.0 * rt[k + 1].2 + rt[k].2,
            )
        }
    };
    // r = dC + s (dT − dC) + dR e
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    for k in 0..rt.len().saturating_sub(order) {
        let (dr, dt, dc) = diff(k);
        let mut j = nalgebra::Matrix3x4::<f64>::zeros();
        j.fixed_view_mut::<3, 1>(0, 0).copy_from(&(dt - dc));
        j.fixed_view_mut::<3, 3>(0, 1).copy_from(&dr);
        a += j.transpose() * j;
        b -= j.transpose() * dc;
    }
    a.lu().solve(&b).map(|x| x[0]).unwrap_or(f64::NAN)
}

/// The same for the first difference divided by the range of the body origin from the camera
/// (`‖T_k − C_k‖`, which scales with s): linear least squares in (u = 1/s, d).
fn prior_scale_normalized(rt: &[(Matrix3<f64>, V3, V3)]) -> f64 {
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    for k in 0..rt.len().saturating_sub(1) {
        let z = 0.5 * ((rt[k].1 - rt[k].2).norm() + (rt[k + 1].1 - rt[k + 1].2).norm());
        let (dr, dt, dc) = (
            rt[k + 1].0 - rt[k].0,
            rt[k + 1].1 - rt[k].1,
            rt[k + 1].2 - rt[k].2,
        );
        // r = (u dC + (dT − dC) + dR d) / z
        let mut j = nalgebra::Matrix3x4::<f64>::zeros();
        j.fixed_view_mut::<3, 1>(0, 0).copy_from(&(dc / z));
        j.fixed_view_mut::<3, 3>(0, 1).copy_from(&(dr / z));
        a += j.transpose() * j;
        b -= j.transpose() * ((dt - dc) / z);
    }
    a.lu().solve(&b).map(|x| 1.0 / x[0]).unwrap_or(f64::NAN)
}

fn e3d_den(b: &RigidBody, obs: &asfm_types::Observations, truth: &asfm_types::GroundTruth) -> f64 {
    let mut den = 0.0;
    for &f in &b.frames {
        let mut t2 = 0.0;
        for (j, &p) in b.points.iter().enumerate() {
            if b.inlier[j] && obs.tracks.is_visible(f, p) {
                t2 += truth.point_in_w(f, p).unwrap().coords.norm_squared();
            }
        }
        den += f64::sqrt(t2);
    }
    den
}

/// The same for the second difference divided by the range of the middle frame.
fn prior_scale_normalized2(rt: &[(Matrix3<f64>, V3, V3)]) -> f64 {
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    for k in 0..rt.len().saturating_sub(2) {
        let z = (rt[k + 1].1 - rt[k + 1].2).norm();
        let (dr, dt, dc) = (
            rt[k + 2].0 - 2.0 * rt[k + 1].0 + rt[k].0,
            rt[k + 2].1 - 2.0 * rt[k + 1].1 + rt[k].1,
            rt[k + 2].2 - 2.0 * rt[k + 1].2 + rt[k].2,
        );
        let mut j = nalgebra::Matrix3x4::<f64>::zeros();
        j.fixed_view_mut::<3, 1>(0, 0).copy_from(&(dc / z));
        j.fixed_view_mut::<3, 3>(0, 1).copy_from(&(dr / z));
        a += j.transpose() * j;
        b -= j.transpose() * ((dt - dc) / z);
    }
    a.lu().solve(&b).map(|x| 1.0 / x[0]).unwrap_or(f64::NAN)
}

/// The same for the change of the body-frame velocity `R_kᵀ (P_{k+1} − P_k)` of the reference
/// point (a constant-twist prior): linear least squares in (s, e = s d).
fn prior_scale_twist(rt: &[(Matrix3<f64>, V3, V3)]) -> f64 {
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    // v_k = R_kᵀ [ΔC + s (ΔT − ΔC) + ΔR e] = c_k + J_k (s, e)
    let v = |k: usize| -> (V3, nalgebra::Matrix3x4<f64>) {
        let rt_k = rt[k].0.transpose();
        let (dr, dt, dc) = (
            rt[k + 1].0 - rt[k].0,
            rt[k + 1].1 - rt[k].1,
            rt[k + 1].2 - rt[k].2,
        );
        let mut j = nalgebra::Matrix3x4::<f64>::zeros();
        j.fixed_view_mut::<3, 1>(0, 0)
            .copy_from(&(rt_k * (dt - dc)));
        j.fixed_view_mut::<3, 3>(0, 1).copy_from(&(rt_k * dr));
        (rt_k * dc, j)
    };
    for k in 0..rt.len().saturating_sub(2) {
        let (c0, j0) = v(k);
        let (c1, j1) = v(k + 1);
        let j = j1 - j0;
        a += j.transpose() * j;
        b -= j.transpose() * (c1 - c0);
    }
    a.lu().solve(&b).map(|x| x[0]).unwrap_or(f64::NAN)
}
