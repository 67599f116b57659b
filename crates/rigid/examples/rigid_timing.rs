//! Times every segment of the default NMC scene (oracle segmentation), the init
//! (`prepare_body`) apart from the rounds (`PreparedBody::fit`). Run with
//! `cargo run --release -p asfm-rigid --example rigid_timing [outlier_fraction] [completion]`.

use asfm_rigid::{Params, prepare_body, testing};
use asfm_types::NoProgress;
use std::time::Instant;

#[path = "common/mod.rs"]
mod common;
use common::{Print, report};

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
