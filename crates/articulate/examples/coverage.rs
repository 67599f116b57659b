//! How often the reported standard deviations cover the true errors, over seeds.
//! `cargo run --release -p asfm-articulate --example coverage [seeds] [frames] [points]`
#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let seeds = args.first().copied().unwrap_or(20);
    let frames = args.get(1).copied().unwrap_or(100) as usize;
    let points = args.get(2).copied().unwrap_or(2000) as usize;
    let (mut n, mut ca, mut cl, mut both) = (0, 0, 0, 0);
    let mut ratios_a = Vec::new();
    let mut ratios_l = Vec::new();
    for seed in 1..=seeds {
        let sim = asfm_sim::Params {
            seed,
            frames,
            points,
            ..asfm_sim::Params::default()
        };
        let (obs, truth) = common::scene(&sim);
        let (merged, chain) = common::oracle(&obs, &truth, seed + 1000);
        let input = asfm_articulate::Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        };
        let model = asfm_articulate::run(
            &input,
            &asfm_articulate::Params::default(),
            &asfm_types::NoProgress,
        )
        .unwrap();
        for e in common::joint_errors(&model, &truth) {
            let ra = e.axis_rad / e.axis_std.unwrap();
            let rl = e.location / e.location_std.unwrap();
            n += 1;
            ca += (ra <= 1.0) as usize;
            cl += (rl <= 1.0) as usize;
            both += (ra <= 1.0 && rl <= 1.0) as usize;
            ratios_a.push(ra);
            ratios_l.push(rl);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v[v.len() / 2]
    };
    println!(
        "{n} joints: axis covered {:.1} %, location covered {:.1} %, both {:.1} %; median error/std axis {:.2}, location {:.2}",
        100.0 * ca as f64 / n as f64,
        100.0 * cl as f64 / n as f64,
        100.0 * both as f64 / n as f64,
        med(&mut ratios_a),
        med(&mut ratios_l)
    );
}
