//! Prints the rayspace stage metrics on a simulated scene:
//! `cargo run -p asfm-rayspace --example rayspace_report -- ROUTE NOISE_PX [GAMMA_S_PX] [LAMBDA] [D_OMEGA] [PRIOR] [NOISE_PX] [TEST] [MOTION_DEGREE]`
//! with ROUTE `nmc` or `flyby`, PRIOR `static` or `scene`, TEST `epipolar`, `both` or `motion`
//! (default), MOTION_DEGREE the degree of the motion test. Environment: RAYSPACE_SEED (sim
//! seed), RAYSPACE_PATCH / RAYSPACE_NEIGHBOUR / RAYSPACE_NEIGHBOURHOOD / RAYSPACE_REFINED
//! (0 or 1), RAYSPACE_K3, RAYSPACE_MINCOMMON, RAYSPACE_K, RAYSPACE_TAU (τ/σ of the RMS
//! co-moving test, which it selects), RAYSPACE_FALSE / RAYSPACE_MISSED (list misclassified
//! points, the missed ones with the test that turned them moving), RAYSPACE_REPEAT (rerun the
//! stage for CPU-time measurements).

use asfm_rayspace::{DepthPrior, Input, Params, run, stage_metrics};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let env = |name: &str| std::env::var(name).ok().and_then(|s| s.parse::<f64>().ok());
    let arg = |i: usize| args.get(i).and_then(|s| s.parse::<f64>().ok());
    let route = match args.get(1).map(String::as_str) {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let sim = asfm_sim::Params {
        route,
        noise_px: arg(2).unwrap_or(0.5),
        seed: env("RAYSPACE_SEED").map_or(asfm_sim::Params::default().seed, |s| s as u64),
        ..asfm_sim::Params::default()
    };
    let mut params = Params::default();
    if let Some(g) = arg(3) {
        params.gamma_s_px = asfm_types::PxLevel::Px(g);
    }
    if let Some(l) = arg(4) {
        params.depth_prior_weight = l;
    }
    if let Some(d) = arg(5) {
        params.weight_scale_px = asfm_types::PxLevel::Px(d);
    }
    if let Some(n) = arg(7) {
        params.noise_px = asfm_types::PxLevel::Px(n);
    }
    match args.get(8).map(String::as_str) {
        Some("epipolar") => params.stationary_test = asfm_rayspace::StationaryTest::Epipolar,
        Some("both") => {
            params.stationary_test = asfm_rayspace::StationaryTest::EpipolarAndReprojection
        }
        _ => {}
    }
    if let Some(d) = arg(9) {
        params.motion_degree = d as usize;
    }
    if let Some(v) = env("RAYSPACE_PATCH") {
        params.patch_test = v != 0.0;
    }
    if let Some(v) = env("RAYSPACE_NEIGHBOUR") {
        params.neighbour_check = v != 0.0;
    }
    if let Some(v) = env("RAYSPACE_K") {
        params.neighbours = v as usize;
    }
    if let Some(v) = env("RAYSPACE_MINCOMMON") {
        params.neighbour_min_common_frames = v as usize;
    }
    if let Some(v) = env("RAYSPACE_K3") {
        params.patch_neighbours = v as usize;
    }
    if let Some(v) = env("RAYSPACE_NEIGHBOURHOOD") {
        params.neighbourhood_test = v != 0.0;
    }
    if let Some(v) = env("RAYSPACE_REFINED") {
        params.reprojection_refined = v != 0.0;
    }
    if let Some(v) = env("RAYSPACE_TAU") {
        params.neighbour_comoving_test = asfm_rayspace::ComovingTest::Rms;
        params.neighbour_comoving_sigmas = v;
    }
    if args.get(6).map(String::as_str) == Some("scene") {
        params.depth_prior = DepthPrior::SceneDepth;
    }
    let scene = match asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let tv = std::time::Instant::now();
    let _ = asfm_types::Artifact::validate(&scene.observations);
    println!(
        "observations.validate: {:.1} ms",
        1e3 * tv.elapsed().as_secs_f64()
    );
    let t0 = std::time::Instant::now();
    let rays = match run(
        &Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        },
        &params,
        &asfm_types::NoProgress,
    ) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let dt = t0.elapsed().as_secs_f64();
    // RAYSPACE_REPEAT=N reruns the stage N more times (for CPU-time measurements).
    let repeat: usize = std::env::var("RAYSPACE_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    for _ in 0..repeat {
        let input = Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        };
        let _ = run(&input, &params, &asfm_types::NoProgress);
    }
    let m = stage_metrics(&rays, &scene.truth);
    println!(
        "route {} noise {} px, {params:?}: {:.1} ms",
        route.name(),
        sim.noise_px,
        1e3 * dt
    );
    println!(
        "flagged {} of {} root points seen twice; behind camera: {}",
        m.flagged_stationary,
        m.root_points,
        rays.points.iter().filter(|p| p.behind_camera).count()
    );
    for (k, v) in m.keyed() {
        println!("{k}: {}", v.map_or("-".into(), |x| format!("{x:.3e}")));
    }
    // Score distributions: root vs moving, for choosing γs.
    let mut root: Vec<f64> = Vec::new();
    let mut moving: Vec<f64> = Vec::new();
    for (p, r) in rays.points.iter().enumerate() {
        if let Some(s) = r.epipolar_score_px {
            if scene.truth.point_part[p] == scene.truth.root_part {
                root.push(s);
            } else {
                moving.push(s);
            }
        }
    }
    root.sort_by(f64::total_cmp);
    moving.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| {
        v.get(((v.len() as f64 - 1.0) * f) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "root scores px: median {:.3} p99 {:.3} max {:.3}; moving: min {:.3} p01 {:.3} p05 {:.3} median {:.3}",
        q(&root, 0.5),
        q(&root, 0.99),
        q(&root, 1.0),
        q(&moving, 0.0),
        q(&moving, 0.01),
        q(&moving, 0.05),
        q(&moving, 0.5)
    );
    // RAYSPACE_FALSE=1 lists the moving points flagged stationary: their part, sightings, and
    // how far the true point moved over its visible frames (units) and in the image (px).
    // RAYSPACE_MISSED=1 lists the main-body points not flagged stationary.
    let verdicts = asfm_rayspace::verdicts(
        &Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        },
        &params,
    )
    .expect("the stage ran");
    assert!(
        verdicts
            .iter()
            .zip(&rays.points)
            .all(|(v, r)| (*v == asfm_rayspace::Verdict::Stationary) == r.stationary),
        "verdicts and the stage disagree"
    );
    if std::env::var("RAYSPACE_MISSED").is_ok() {
        for (p, r) in rays.points.iter().enumerate() {
            if r.status == asfm_types::RayStatus::Ok
                && !r.stationary
                && scene.truth.point_part[p] == scene.truth.root_part
            {
                println!(
                    "missed p{p} n {} score {:.2} by {:?}",
                    scene.observations.tracks.track(p).len(),
                    r.epipolar_score_px.unwrap_or(f64::NAN),
                    verdicts[p]
                );
            }
        }
    }
    if std::env::var("RAYSPACE_FALSE").is_ok() {
        let obs = &scene.observations;
        let cams = obs.cameras.as_ref().expect("sim has cameras");
        for (p, r) in rays.points.iter().enumerate() {
            let part = scene.truth.point_part[p];
            if !r.stationary || part == scene.truth.root_part {
                continue;
            }
            let Some(s0) = r.static_position else {
                continue;
            };
            let track = obs.tracks.track(p);
            let mut travel: f64 = 0.0;
            let mut image_px: f64 = 0.0;
            let first = scene.truth.point_in_w(track[0].0, p);
            for &(f, _) in &track {
                if let (Some(a), Some(b)) = (first, scene.truth.point_in_w(f, p)) {
                    travel = travel.max((b - a).norm());
                    if let (Some(qa), Some(qb)) = (cams[f].project(&a), cams[f].project(&b)) {
                        image_px = image_px
                            .max(((qa[0] - qb[0]).powi(2) + (qa[1] - qb[1]).powi(2)).sqrt());
                    }
                }
            }
            let err = scene
                .truth
                .point_in_w(track[0].0, p)
                .map_or(f64::NAN, |t| (t - s0).norm());
            println!(
                "false stationary p{p} {} n {} travel {travel:.3} u, {image_px:.2} px, static err {err:.3}",
                scene.truth.parts[part].name,
                track.len()
            );
        }
    }
}
