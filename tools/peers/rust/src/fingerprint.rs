//! `asfm-peers --fingerprint DIR`: what the segment stage's spectral step computes, bit for
//! bit, on several scenes and seeds, one line each, so that a speed-up of the step can be
//! shown to change nothing (`diff` the output of two builds).
//!
//! Scenes: the NMC (sim seeds 1-3) and the fly-by (sim seeds 1-2), 2 000 points, rayspace
//! defaults. The rayspace of each scene is cached in `DIR/rayspace_<route>_<seed>.json` on the
//! first run and read back afterwards, so that two builds compare the segment stage on the same
//! input even when the rayspace crate changes in between. Per scene, for segment seeds 1-3 and
//! k = 22, 10 and `auto` (and recursive cuts at k = 22, seed 1): a hash of the stage's labels
//! (which later steps of the stage also shape); per component it splits, a hash of
//! [`asfm_segment::split_component`]'s labels, of the embedding's bits ([`asfm_segment::spectral_embedding`],
//! k columns) and of every k-means restart's starts, labels, inertia bits and iteration count
//! ([`asfm_segment::kmeans_restarts`]).

use anyhow::{Context, Result, anyhow};
use asfm_types::NoProgress;
use std::fmt::Write as _;
use std::path::Path;

/// FNV-1a over 64-bit words.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

fn rayspace_cached(
    dir: &Path,
    route: asfm_sim::Route,
    seed: u64,
    obs: &asfm_types::Observations,
) -> Result<asfm_types::RaySpace> {
    let path = dir.join(format!("rayspace_{}_{seed}.json", route.name()));
    if let Ok(text) = std::fs::read_to_string(&path) {
        return serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()));
    }
    let rs = asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: obs,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &NoProgress,
    )
    .map_err(|e| anyhow!("{e}"))?;
    std::fs::write(&path, serde_json::to_string(&rs)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(rs)
}

/// Prints the fingerprint lines (see the module docs) to stdout.
pub(crate) fn run(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let scenes = [
        (asfm_sim::Route::Nmc, 1u64),
        (asfm_sim::Route::Nmc, 2),
        (asfm_sim::Route::Nmc, 3),
        (asfm_sim::Route::Flyby, 1),
        (asfm_sim::Route::Flyby, 2),
    ];
    for (route, sim_seed) in scenes {
        let sim = asfm_sim::run(
            &asfm_sim::Input::default(),
            &asfm_sim::Params {
                route,
                seed: sim_seed,
                ..asfm_sim::Params::default()
            },
            &NoProgress,
        )
        .map_err(|e| anyhow!("{e}"))?;
        let rs = rayspace_cached(dir, route, sim_seed, &sim.observations)?;
        let input = asfm_segment::Input {
            observations: &sim.observations,
            rayspace: Some(&rs),
        };
        let mut cases: Vec<(u64, asfm_segment::SegmentCount, asfm_segment::Method)> = Vec::new();
        for seed in 1..=3 {
            for k in [
                asfm_segment::SegmentCount::Fixed(22),
                asfm_segment::SegmentCount::Fixed(10),
                asfm_segment::SegmentCount::AUTO,
            ] {
                cases.push((seed, k, asfm_segment::Method::Kmeans));
            }
        }
        cases.push((
            1,
            asfm_segment::SegmentCount::Fixed(22),
            asfm_segment::Method::RecursiveNcut,
        ));
        for (seed, k, method) in cases {
            let params = asfm_segment::Params {
                seed,
                k,
                method,
                ..asfm_segment::Params::default()
            };
            let seg =
                asfm_segment::run(&input, &params, &NoProgress).map_err(|e| anyhow!("{e}"))?;
            let mut h = Fnv::new();
            for l in &seg.labels {
                h.word(l.map_or(u64::MAX, |x| x as u64));
            }
            let mut line = format!(
                "{} sim {sim_seed} seg {seed} k {k:?} {method:?}: labels {:016x}",
                route.name(),
                h.0
            );
            let graph =
                asfm_segment::affinity_graph(&input, &params).map_err(|e| anyhow!("{e}"))?;
            for comp in graph.components(&params) {
                let split = asfm_segment::split_component(&graph, &comp, &params)
                    .map_err(|e| anyhow!("{e}"))?;
                let mut hs = Fnv::new();
                split.iter().for_each(|&l| hs.word(l as u64));
                let _ = write!(line, " | n {} split {:016x}", comp.points.len(), hs.0);
            }
            if method == asfm_segment::Method::Kmeans {
                for comp in graph.components(&params) {
                    let nev = match comp.k {
                        asfm_segment::SegmentCount::Fixed(k) => k,
                        asfm_segment::SegmentCount::Auto(_) => params.k_max + 1,
                    };
                    let (lambdas, emb) =
                        asfm_segment::spectral_embedding(&graph, &comp, nev, &params)
                            .map_err(|e| anyhow!("{e}"))?;
                    let mut he = Fnv::new();
                    for l in &lambdas {
                        he.word(l.to_bits());
                    }
                    for j in 0..emb.ncols() {
                        for i in 0..emb.nrows() {
                            he.word(emb[(i, j)].to_bits());
                        }
                    }
                    let kk = match comp.k {
                        asfm_segment::SegmentCount::Fixed(k) => k,
                        asfm_segment::SegmentCount::Auto(_) => 0,
                    };
                    let mut hk = Fnv::new();
                    if kk > 1 {
                        let runs = asfm_segment::kmeans_restarts(emb.as_ref(), kk, &comp, &params)
                            .map_err(|e| anyhow!("{e}"))?;
                        for r in &runs {
                            hk.word(r.inertia.to_bits());
                            hk.word(r.iterations as u64);
                            r.starts.iter().for_each(|&s| hk.word(s as u64));
                            r.labels.iter().for_each(|&s| hk.word(s as u64));
                        }
                    }
                    let _ = write!(line, " | k {kk} emb {:016x} km {:016x}", he.0, hk.0);
                }
            }
            println!("{line}");
        }
    }
    Ok(())
}
