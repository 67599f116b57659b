//! Prints the sim summary for a route, θ, points and frames given on the command line:
//! `cargo run --release -p asfm-sim --example sim_summary -- nmc 0 [points] [frames]`.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let route = match args.get(1).map(String::as_str) {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let mut params = asfm_sim::Params {
        route,
        ..asfm_sim::Params::default()
    };
    if let Some(t) = args.get(2).and_then(|s| s.parse().ok()) {
        params.theta_deg = t;
    }
    if let Some(p) = args.get(3).and_then(|s| s.parse().ok()) {
        params.points = p;
    }
    if let Some(f) = args.get(4).and_then(|s| s.parse().ok()) {
        params.frames = f;
    }
    let t0 = std::time::Instant::now();
    let out = match asfm_sim::run(
        &asfm_sim::Input::default(),
        &params,
        &asfm_types::NoProgress,
    ) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let dt = t0.elapsed();
    println!(
        "route {} theta {} deg: {:.3} s",
        route.name(),
        params.theta_deg,
        dt.as_secs_f64()
    );
    print!("{}", asfm_sim::summary(&out.observations, &out.truth));
    println!("{:?}", out.counts);
}
