//! The statistics behind the neighbourhood test (docs/method/rayspace.md, stage version 4),
//! against the truth: for every point the stage keeps stationary that has a moving point among
//! its K (default 8) nearest points in 3D, its label in the truth, how many of the K are moving
//! (by the stage, and in the truth), its evidence z along the motion of those moving
//! neighbours and the s that motion would give, the distance of its K-th neighbour, the
//! largest standard deviation of its position, and its distances to the nearest moving and
//! fixed points.
//! `cargo run --release -p asfm-rayspace --example rayspace_explore -- ROUTE [K]`, with
//! RAYSPACE_SEED the sim seed, RAYSPACE_NEIGHBOUR=0 without the image neighbour check,
//! RESCUE=1 for the points the patch test, its follow-ups or the image neighbour check turned
//! moving instead, COMOVING=p for point p's co-moving image neighbours (RMS below 3σ),
//! TRACK=p for its per-track χ² and motion test, PARTS=1 for every point's part and verdict.

use asfm_rayspace::motion::{RigidShare, follow_evidence, follows, rigid_share};
use asfm_rayspace::triangulate::{Triangulation, triangulate};
use asfm_rayspace::{Input, Params, Verdict, verdicts};
use asfm_types::geom::{P3, V3};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let route = match args.get(1).map(String::as_str) {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let k: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(8);
    let seed = std::env::var("RAYSPACE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let sim = asfm_sim::Params {
        route,
        seed,
        ..asfm_sim::Params::default()
    };
    let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
    let obs = &scene.observations;
    let truth = &scene.truth;
    let cams = obs.cameras.as_ref().unwrap();
    let mut params = Params::default();
    if std::env::var("RAYSPACE_NEIGHBOUR").is_ok_and(|v| v == "0") {
        params.neighbour_check = false;
    }
    let v = verdicts(
        &Input {
            observations: obs,
            noise_px: Some(0.5),
        },
        &params,
    )
    .unwrap();
    let n = obs.points();
    let t_range = (obs.times_s[0], *obs.times_s.last().unwrap());
    let mut pos: Vec<Option<P3>> = vec![None; n];
    let mut shares: Vec<Option<RigidShare>> = vec![None; n];
    for p in 0..n {
        let track = obs.tracks.track(p);
        if track.len() < 2 {
            continue;
        }
        let frames: Vec<usize> = track.iter().map(|t| t.0).collect();
        let uvs: Vec<[f64; 2]> = track.iter().map(|t| t.1).collect();
        let rays: Vec<(P3, V3)> = track
            .iter()
            .map(|&(f, uv)| (cams[f].center_in_w(), cams[f].ray_in_w(uv)))
            .collect();
        if let Triangulation::Point { p_in_w, min_depth } = triangulate(&rays)
            && min_depth > 0.0
        {
            pos[p] = Some(p_in_w);
            shares[p] = rigid_share(
                &p_in_w,
                &frames,
                &uvs,
                cams,
                &obs.times_s,
                t_range,
                2,
                &P3::new(0.0, 0.0, 1.0),
            );
        }
    }
    if let Ok(q) = std::env::var("COMOVING") {
        let p: usize = q.parse().unwrap();
        let mut only = vec![false; n];
        only[p] = true;
        let lists = asfm_rayspace::neighbours::comoving_neighbours(
            &obs.tracks,
            &only,
            &vec![true; n],
            8,
            20,
            asfm_rayspace::neighbours::Comoving::RmsBelowPx(1.5),
        );
        for &q in &lists[p] {
            println!(
                "  co-moving q{q} {:?} {} n {}",
                v[q],
                truth.parts[truth.point_part[q]].name,
                obs.tracks.track_len(q)
            );
        }
        return;
    }
    if let Ok(q) = std::env::var("TRACK") {
        let p: usize = q.parse().unwrap();
        let track = obs.tracks.track(p);
        let frames: Vec<usize> = track.iter().map(|t| t.0).collect();
        let uvs: Vec<[f64; 2]> = track.iter().map(|t| t.1).collect();
        let x = pos[p].unwrap();
        let rss: f64 = track
            .iter()
            .map(|&(f, uv)| {
                let q = cams[f].project(&x).unwrap();
                (q[0] - uv[0]).powi(2) + (q[1] - uv[1]).powi(2)
            })
            .sum();
        let dof = (2 * frames.len() - 3) as f64;
        println!(
            "p{p} rss/σ² {:.1} dof {dof} q {:.1} motion-ok {}",
            rss / 0.25,
            asfm_rayspace::chi2_quantile(dof, 3.09),
            asfm_rayspace::motion::no_motion_detected(
                &x,
                &frames,
                &uvs,
                cams,
                &obs.times_s,
                2,
                0.5,
                3.09
            )
        );
        return;
    }
    let root = truth.root_part;
    if std::env::var("PARTS").is_ok() {
        for p in 0..n {
            println!(
                "PART p{p} {} {:?} n {}",
                truth.parts[truth.point_part[p]].name,
                v[p],
                obs.tracks.track_len(p)
            );
        }
        return;
    }
    let mut rows = Vec::new();
    for p in 0..n {
        let rescue = std::env::var("RESCUE").is_ok();
        let flagged = matches!(
            v[p],
            Verdict::Patch | Verdict::FollowUp | Verdict::Neighbour | Verdict::Neighbourhood
        );
        if (rescue && !flagged) || (!rescue && v[p] != Verdict::Stationary) {
            continue;
        }
        let (Some(x), Some(own)) = (pos[p], shares[p].as_ref()) else {
            continue;
        };
        let mut near: Vec<(f64, usize)> = (0..n)
            .filter(|&q| q != p && shares[q].is_some())
            .filter_map(|q| Some(((pos[q]? - x).norm(), q)))
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        let d_mov = near
            .iter()
            .find(|d| v[d.1] != Verdict::Stationary)
            .map_or(f64::NAN, |d| d.0);
        let d_fix = near
            .iter()
            .find(|d| v[d.1] == Verdict::Stationary)
            .map_or(f64::NAN, |d| d.0);
        near.truncate(k);
        let moving: Vec<&RigidShare> = near
            .iter()
            .filter(|&&(_, q)| v[q] != Verdict::Stationary)
            .filter_map(|&(_, q)| shares[q].as_ref())
            .collect();
        let nm = moving.len();
        let kth = near.last().map_or(f64::NAN, |d| d.0);
        let frames: Vec<usize> = obs.tracks.track(p).iter().map(|t| t.0).collect();
        let sd = asfm_rayspace::triangulate::position_covariance(&x, &frames, cams, 0.5)
            .map_or(f64::NAN, |c| c.symmetric_eigen().eigenvalues.max().sqrt());
        let z = follows(own, &moving, params.noise_px.or(0.5));
        // s: the sensitivity sqrt(m̂ᵀ N_own m̂)/σ of the others' motion in own's track.
        let s = follow_evidence(own, &moving, params.noise_px.or(0.5)).s;
        let true_moving_near = near
            .iter()
            .filter(|&&(_, q)| truth.point_part[q] != root)
            .count();
        let is_root = truth.point_part[p] == root;
        rows.push((
            is_root,
            p,
            nm,
            true_moving_near,
            z,
            s,
            obs.tracks.track_len(p),
            kth,
            sd,
            d_mov,
            d_fix,
        ));
    }
    for r in &rows {
        if r.2 > 0 || std::env::var("RESCUE").is_ok() {
            println!(
                "{} {:?} p{} n {} moving-near {} (truth {}) z {:.2} s {:.2} part {} kth {:.3} sd {:.3} dmov {:.3} dfix {:.3}",
                if r.0 { "ROOT " } else { "FALSE" },
                v[r.1],
                r.1,
                r.6,
                r.2,
                r.3,
                r.4,
                r.5,
                truth.parts[truth.point_part[r.1]].name,
                r.7,
                r.8,
                r.9,
                r.10
            );
        }
    }
}
