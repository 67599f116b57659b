//! Segmentation purity over simulation and segment seeds, as the pipeline evaluates it
//! (share of labelled points whose segment's majority part is their own):
//! `cargo run --release -p asfm-segment --example purity_sweep -- ROUTE K SIM_SEEDS SEG_SEEDS`
//! e.g. `nmc 22 1,2,3 1,2,3,4` or `flyby 10 1 1,2`. The environment variables `NB`, `CAND`,
//! `SCALE`, `MINC`, `RCAND`, `RROUNDS` override `neighbours`, `rigidity_candidates`,
//! `scale_neighbour`, `min_common_frames`, `refine_candidates`, `refine_rounds` (for parameter
//! studies); `REFINE=off` skips the refinement (step 5); `TRUTH_NOISE=σ` replaces the rayspace
//! stage by the truth's 3D points plus Gaussian noise of σ units per coordinate (moving
//! points). Per run it prints the purity,
//! the points off their segment's majority part (those in the main-body segment apart), the
//! main body's precision and recall as evaluate scores them (recall over the root points seen
//! at least once), the stage's wall time and the part counts of every mixed segment; at the
//! end the means and minima.
#[path = "../tests/common/mod.rs"]
mod common;
use asfm_segment::{Input, Params, SegmentCount, run};

fn seeds(arg: Option<String>) -> Vec<u64> {
    arg.unwrap_or_else(|| "1".into())
        .split(',')
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let route = match args.next().as_deref() {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let k: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(22);
    let sim_seeds = seeds(args.next());
    let seg_seeds = seeds(args.next());
    let mut all = Vec::new();
    let (mut precisions, mut recalls, mut times) = (Vec::new(), Vec::new(), Vec::new());
    for &sim_seed in &sim_seeds {
        let sim = asfm_sim::Params {
            route,
            seed: sim_seed,
            ..asfm_sim::Params::default()
        };
        let scene =
            asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
        let truth_noise = std::env::var("TRUTH_NOISE")
            .ok()
            .and_then(|v| v.parse::<f64>().ok());
        let rs = if let Some(sigma) = truth_noise {
            common::truth_rayspace(&scene.observations, &scene.truth, sigma, 7)
        } else {
            asfm_rayspace::run(
                &asfm_rayspace::Input {
                    observations: &scene.observations,
                    noise_px: Some(0.5),
                },
                &asfm_rayspace::Params::default(),
                &asfm_types::NoProgress,
            )
            .unwrap()
        };
        let truth = &scene.truth.point_part;
        let parts = truth.iter().max().map_or(0, |m| m + 1);
        for &seg_seed in &seg_seeds {
            let params = Params {
                k: SegmentCount::Fixed(k),
                seed: seg_seed,
                ..Params::default()
            };
            let mut params = params;
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<usize>().ok());
            if let Some(v) = env("NB") {
                params.neighbours = v;
            }
            if let Some(v) = env("CAND") {
                params.rigidity_candidates = v;
            }
            if let Some(v) = env("SCALE") {
                params.scale_neighbour = v;
            }
            if let Some(v) = env("MINC") {
                params.min_common_frames = v;
            }
            if let Some(v) = env("RCAND") {
                params.refine_candidates = v;
            }
            if let Some(v) = env("RROUNDS") {
                params.refine_rounds = v;
            }
            if std::env::var("REFINE").is_ok_and(|v| v == "off") {
                params.refine = asfm_segment::Refine::Off;
            }
            let input = Input {
                observations: &scene.observations,
                rayspace: Some(&rs),
            };
            let start = std::time::Instant::now();
            let seg = run(&input, &params, &asfm_types::NoProgress).unwrap();
            let seconds = start.elapsed().as_secs_f64();
            times.push(seconds);
            let mut table = vec![vec![0usize; parts]; seg.segments];
            for (p, l) in seg.labels.iter().enumerate() {
                if let Some(s) = l {
                    table[*s][truth[p]] += 1;
                }
            }
            let labelled: usize = table.iter().flatten().sum();
            let pure: usize = table
                .iter()
                .map(|r| r.iter().max().copied().unwrap_or(0))
                .sum();
            let main_impure = seg.main_body.map_or(0, |m| {
                table[m].iter().sum::<usize>() - table[m].iter().max().copied().unwrap_or(0)
            });
            let purity = pure as f64 / labelled as f64;
            // Main body as evaluate scores it: precision over its members, recall over the
            // root part's points seen at least once.
            let root = scene.truth.root_part;
            let (mp, mr) = seg.main_body.map_or((1.0, 0.0), |m| {
                let members: Vec<usize> = (0..truth.len())
                    .filter(|&p| seg.labels[p] == Some(m))
                    .collect();
                let on_root = members.iter().filter(|&&p| truth[p] == root).count();
                let root_seen = (0..truth.len())
                    .filter(|&p| truth[p] == root && scene.observations.tracks.track_len(p) > 0)
                    .count();
                (
                    on_root as f64 / members.len().max(1) as f64,
                    on_root as f64 / root_seen.max(1) as f64,
                )
            });
            precisions.push(mp);
            recalls.push(mr);
            let mixed: Vec<String> = table
                .iter()
                .enumerate()
                .filter(|(s, r)| {
                    Some(*s) != seg.main_body
                        && r.iter().sum::<usize>() - r.iter().max().copied().unwrap_or(0) > 0
                })
                .map(|(_, r)| format!("{r:?}"))
                .collect();
            println!(
                "sim {sim_seed} seg {seg_seed}: purity {purity:.4} ({} of {labelled} off; main body {main_impure}, P {mp:.4} R {mr:.4}; {:.0} ms); mixed {}",
                labelled - pure,
                seconds * 1e3,
                mixed.join(" ")
            );
            all.push(purity);
        }
    }
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let min = all.iter().copied().fold(f64::INFINITY, f64::min);
    println!("mean {mean:.4} min {min:.4} over {}", all.len());
    let stats = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let min = v.iter().copied().fold(f64::INFINITY, f64::min);
        (mean, min)
    };
    let (pm, pmin) = stats(&precisions);
    let (rm, rmin) = stats(&recalls);
    let (tm, _) = stats(&times);
    println!(
        "main body precision mean {pm:.4} min {pmin:.4}; recall mean {rm:.4} min {rmin:.4}; segment time mean {:.0} ms",
        tm * 1e3
    );
}
