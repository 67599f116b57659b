//! Diagnostics of the refinement (step 5): starting from the truth's parts as labels (root part
//! = main body 0), how many points one round moves off their true part, and where:
//! `cargo run --release -p asfm-segment --example refine_diag -- ROUTE SIM_SEEDS` (e.g.
//! `flyby 1,2,3`). With `SPECTRAL=1` it starts from the stage's spectral labels instead (k = 10
//! fly-by, 22 NMC), runs the whole refinement and lists the main body's foreign points before
//! and after.
use asfm_segment::{Input, Params, refine_labels};

fn main() {
    let mut args = std::env::args().skip(1);
    let route = match args.next().as_deref() {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let seeds: Vec<u64> = args
        .next()
        .unwrap_or_else(|| "1".into())
        .split(',')
        .filter_map(|s| s.parse().ok())
        .collect();
    for seed in seeds {
        let sim = asfm_sim::Params {
            route,
            seed,
            ..asfm_sim::Params::default()
        };
        let scene =
            asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
        let obs = &scene.observations;
        let rs = asfm_rayspace::run(
            &asfm_rayspace::Input {
                observations: obs,
                noise_px: Some(0.5),
            },
            &asfm_rayspace::Params::default(),
            &asfm_types::NoProgress,
        )
        .unwrap();
        let truth = &scene.truth;
        let root = truth.root_part;
        let parts = truth.parts.len();
        // truth labels: root -> 0, others shifted
        let map = |t: usize| {
            if t == root {
                0
            } else if t < root {
                t + 1
            } else {
                t
            }
        };
        let mut labels: Vec<Option<usize>> = (0..obs.points())
            .map(|p| (obs.tracks.track_len(p) >= 5).then(|| map(truth.point_part[p])))
            .collect();
        if std::env::var("SPECTRAL").is_ok() {
            let off = Params {
                refine: asfm_segment::Refine::Off,
                k: asfm_segment::SegmentCount::Fixed(if route == asfm_sim::Route::Flyby {
                    10
                } else {
                    22
                }),
                ..Params::default()
            };
            let input = Input {
                observations: obs,
                rayspace: Some(&rs),
            };
            let seg = asfm_segment::run(&input, &off, &asfm_types::NoProgress).unwrap();
            labels = seg.labels.clone();
            let foreign: Vec<(usize, usize)> = (0..obs.points())
                .filter(|&p| labels[p] == Some(0) && truth.point_part[p] != root)
                .map(|p| (p, truth.point_part[p]))
                .collect();
            println!("foreign main-body points (point, part): {foreign:?}");
        }
        let params = Params {
            refine_rounds: if std::env::var("SPECTRAL").is_ok() {
                5
            } else {
                1
            },
            ..Params::default()
        };
        let input = Input {
            observations: obs,
            rayspace: Some(&rs),
        };
        let r = refine_labels(&input, &params, &labels, Some(0)).unwrap();
        // output segment -> its majority input label
        let segs = r.labels.iter().flatten().max().map_or(0, |m| m + 1);
        let parts = parts.max(labels.iter().flatten().max().map_or(0, |m| m + 1));
        let mut counts = vec![vec![0usize; parts]; segs];
        for p in 0..obs.points() {
            if let (Some(a), Some(b)) = (labels[p], r.labels[p]) {
                counts[b][a] += 1;
            }
        }
        let major: Vec<usize> = counts
            .iter()
            .map(|c| (0..parts).max_by_key(|&a| c[a]).unwrap_or(0))
            .collect();
        let mut moved = vec![vec![0usize; parts]; parts];
        for p in 0..obs.points() {
            if let (Some(a), Some(b)) = (labels[p], r.labels[p])
                && major[b] != a
            {
                moved[a][major[b]] += 1;
            }
        }
        if std::env::var("SPECTRAL").is_ok() {
            let on = Params {
                k: asfm_segment::SegmentCount::Fixed(if route == asfm_sim::Route::Flyby {
                    10
                } else {
                    22
                }),
                ..Params::default()
            };
            let seg = asfm_segment::run(&input, &on, &asfm_types::NoProgress).unwrap();
            println!("run() gives the same labels: {}", seg.labels == r.labels);
            let foreign: Vec<(usize, usize)> = (0..obs.points())
                .filter(|&p| r.labels[p] == Some(0) && truth.point_part[p] != root)
                .map(|p| (p, truth.point_part[p]))
                .collect();
            println!("after: foreign main-body points (point, part): {foreign:?}");
        }
        println!(
            "seed {seed}: sigma {:.3} px, moves {:?}, from->to table {:?}",
            r.sigma_px, r.moves, moved
        );
    }
}
