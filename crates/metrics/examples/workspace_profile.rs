//! Where the workspace time goes on the default scene: hull vertices per part and the time of
//! the truth's sweep. `cargo run --release -p asfm-metrics --example workspace_profile`.

fn main() {
    let out = asfm_sim::run(
        &asfm_sim::Input::default(),
        &asfm_sim::Params::default(),
        &asfm_types::NoProgress,
    )
    .expect("sim");
    let mech = asfm_metrics::workspace::Mechanism::from_truth(&out.truth).expect("3D truth");
    for (i, p) in mech.parts.iter().enumerate() {
        println!("part {i}: {} hull vertices", p.vertices_in_part.len());
    }
    let verts: Vec<_> = mech.parts[5]
        .vertices_in_part
        .iter()
        .chain(mech.parts[4].vertices_in_part.iter())
        .copied()
        .collect();
    let t = std::time::Instant::now();
    let mut planes = 0;
    for _ in 0..1000 {
        planes += asfm_metrics::workspace::Hull::new(&verts).map_or(0, |h| h.vertices.len());
    }
    println!(
        "1000 hulls of {} points: {:.3} s ({planes} vertices)",
        verts.len(),
        t.elapsed().as_secs_f64()
    );
    let p = asfm_metrics::Params::default();
    let (lo, hi) = mech.swept_bounds(p.sweep_steps).expect("bounds");
    let grid = asfm_metrics::workspace::Grid {
        lo,
        hi,
        m: p.grid_m,
    };
    let t = std::time::Instant::now();
    let (cov, failed) = mech.coverage(&grid, p.sweep_steps).expect("coverage");
    println!(
        "truth sweep: {:.3} s, {} covered, {failed} failed hulls",
        t.elapsed().as_secs_f64(),
        cov.iter().filter(|x| **x).count()
    );
}
