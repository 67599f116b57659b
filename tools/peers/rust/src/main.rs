//! # asfm-peers: asfm's side of the peer benchmarks
//!
//! Generates the default scene (`asfm_sim` defaults: NMC, 100 frames, 2 000 points), and for
//! each comparison of issue 13 exports the data to `.npy` files for `tools/peers/run.py` and
//! times asfm's own work (median of `--runs` runs after one warm-up, on the rayon pool, whose
//! thread count `RAYON_NUM_THREADS` sets):
//!
//! 1. `svd`: the thin SVD (U, s, V) of the 2F × P trajectory matrix, interleaved u/v rows,
//!    unseen entries 0, with faer (`Mat::thin_svd`, the call `asfm_factor::linalg::thin_svd`
//!    makes).
//! 2. `spectral`: the segment stage's rigidity affinity graph on the default scene (rayspace
//!    and segment defaults, `asfm_segment::affinity_graph`), its largest connected component
//!    and that component's share of k (`AffinityGraph::components`); asfm's embedding +
//!    k-means on it is the stage's own `asfm_segment::split_component`.
//! 3. `rigid`: the true segment of the first solar panel with a fixed λrb, no outlier
//!    rejection and one round of LM to convergence: `asfm_rigid::prepare_body` (the init
//!    `fit_body` computes; its start, cameras and sightings are exported so the peers start
//!    there) and `PreparedBody::fit_from` (the LM alone, timed).
//! 4. `lowrank`: `asfm_factor::low_rank_missing` (damped variable projection) on a planted
//!    72 × 319 rank-4 matrix with 77 % missing, one restart per start seed.
//!
//! Results go to `<out>/asfm.json`; `run.py` reads it and prints the table.

mod fingerprint;
mod lowrank;

use anyhow::{Context, Result, anyhow, bail};
use asfm_types::NoProgress;
use ndarray::{Array1, Array2, Array3};
use ndarray_npy::write_npy;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Command-line options: `--out DIR` (default `tools/peers/data`), `--runs N` (default 5),
/// `--only TASK[,TASK]` (svd, spectral, rigid, lowrank); `--fingerprint DIR` prints the
/// segment stage's fingerprint instead (see [`fingerprint`]).
struct Options {
    out: PathBuf,
    runs: usize,
    only: Option<Vec<String>>,
    fingerprint: Option<PathBuf>,
}

fn parse_args() -> Result<Options> {
    let mut opts = Options {
        out: PathBuf::from("tools/peers/data"),
        runs: 5,
        only: None,
        fingerprint: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => opts.out = PathBuf::from(args.next().context("--out needs a folder")?),
            "--runs" => {
                opts.runs = args
                    .next()
                    .context("--runs needs a number")?
                    .parse()
                    .context("--runs needs a number")?;
                if opts.runs == 0 {
                    bail!("--runs must be at least 1");
                }
            }
            "--only" => {
                opts.only = Some(
                    args.next()
                        .context("--only needs task names")?
                        .split(',')
                        .map(str::to_owned)
                        .collect(),
                )
            }
            "--fingerprint" => {
                opts.fingerprint = Some(PathBuf::from(
                    args.next().context("--fingerprint needs a folder")?,
                ))
            }
            "-h" | "--help" => {
                println!(
                    "asfm-peers [--out DIR] [--runs N] [--only svd,spectral,rigid,lowrank]\n\
                     Exports the peer-benchmark data to DIR (default tools/peers/data) and\n\
                     writes asfm's timings to DIR/asfm.json.\n\
                     asfm-peers --fingerprint DIR: prints hashes of the segment stage's\n\
                     labels, embeddings and k-means runs on several scenes and seeds (the\n\
                     scenes' rayspaces cached in DIR), to diff two builds."
                );
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}` (see --help)"),
        }
    }
    Ok(opts)
}

/// Median of a sample (seconds); 0 for an empty one.
fn median(mut xs: Vec<f64>) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Whether timings are CPU time (`PEERS_CLOCK=cpu`: the process's CPU time, the sum over its
/// threads of `/proc/self/task/*/schedstat`, robust on a loaded shared machine when both sides
/// run on one thread) rather than wall time (the default).
fn cpu_clock() -> bool {
    std::env::var("PEERS_CLOCK").is_ok_and(|v| v == "cpu")
}

/// The process's CPU time in seconds (all threads), from `/proc/self/task/*/schedstat`.
fn process_cpu_s() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut ns = 0u64;
    for t in tasks.flatten() {
        if let Ok(text) = std::fs::read_to_string(t.path().join("schedstat"))
            && let Some(first) = text.split_whitespace().next()
        {
            ns += first.parse::<u64>().unwrap_or(0);
        }
    }
    ns as f64 * 1e-9
}

/// Runs `f` once to warm up, then `runs` times; the median time in seconds (wall, or CPU with
/// `PEERS_CLOCK=cpu`) and the last result. The process CPU time of `/proc/self/task/*/schedstat`
/// advances in scheduler ticks on some kernels (4 ms on the benchmark VM), so with the CPU
/// clock every timed run calls `f` as often as fits in [`CPU_BATCH_S`] by the warm-up's wall
/// time and reports the time per call.
fn time_median<T>(runs: usize, mut f: impl FnMut() -> Result<T>) -> Result<(f64, T)> {
    let cpu = cpu_clock();
    let warm = Instant::now();
    let mut last = f()?;
    let warm_s = warm.elapsed().as_secs_f64();
    let batch = if cpu {
        ((CPU_BATCH_S / warm_s.max(1e-6)).ceil() as usize).clamp(1, 1000)
    } else {
        1
    };
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let (t, c) = (Instant::now(), process_cpu_s());
        for _ in 0..batch {
            last = f()?;
        }
        times.push(if cpu {
            (process_cpu_s() - c) / batch as f64
        } else {
            t.elapsed().as_secs_f64()
        });
    }
    Ok((median(times), last))
}

/// The least CPU time of one timed run with `PEERS_CLOCK=cpu`, seconds (see [`time_median`]).
const CPU_BATCH_S: f64 = 0.2;

/// The adjusted Rand index of two labelings of the same items (1 = the same partition).
fn adjusted_rand_index(a: &[usize], b: &[usize]) -> f64 {
    use std::collections::BTreeMap;
    let n = a.len();
    if n < 2 || a.len() != b.len() {
        return f64::NAN;
    }
    let mut table: BTreeMap<(usize, usize), u64> = BTreeMap::new();
    let mut rows: BTreeMap<usize, u64> = BTreeMap::new();
    let mut cols: BTreeMap<usize, u64> = BTreeMap::new();
    for (&x, &y) in a.iter().zip(b) {
        *table.entry((x, y)).or_default() += 1;
        *rows.entry(x).or_default() += 1;
        *cols.entry(y).or_default() += 1;
    }
    let c2 = |m: u64| (m * m.saturating_sub(1) / 2) as f64;
    let index: f64 = table.values().map(|&m| c2(m)).sum();
    let sa: f64 = rows.values().map(|&m| c2(m)).sum();
    let sb: f64 = cols.values().map(|&m| c2(m)).sum();
    let expected = sa * sb / c2(n as u64);
    let max = 0.5 * (sa + sb);
    if (max - expected).abs() < f64::EPSILON {
        return 1.0;
    }
    (index - expected) / (max - expected)
}

fn npy<A, D>(dir: &Path, name: &str, a: &ndarray::ArrayBase<A, D>) -> Result<()>
where
    A: ndarray::Data,
    A::Elem: ndarray_npy::WritableElement,
    D: ndarray::Dimension,
{
    let path = dir.join(name);
    write_npy(&path, a).with_context(|| format!("writing {}", path.display()))
}

/// The scene every task reads.
struct Scene {
    sim: asfm_sim::Output,
    rayspace: asfm_types::RaySpace,
}

fn scene() -> Result<Scene> {
    let sim = asfm_sim::run(
        &asfm_sim::Input::default(),
        &asfm_sim::Params::default(),
        &NoProgress,
    )
    .map_err(|e| anyhow!("{e}"))?;
    let rayspace = asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: &sim.observations,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &NoProgress,
    )
    .map_err(|e| anyhow!("{e}"))?;
    Ok(Scene { sim, rayspace })
}

/// The 2F × P trajectory matrix with interleaved u/v rows and 0 where unseen.
fn trajectory_matrix(obs: &asfm_types::Observations) -> Array2<f64> {
    let (f, p) = (obs.frames(), obs.points());
    let mut w = Array2::<f64>::zeros((2 * f, p));
    for fi in 0..f {
        for (pi, uv) in obs.tracks.frame(fi) {
            w[[2 * fi, pi]] = uv[0];
            w[[2 * fi + 1, pi]] = uv[1];
        }
    }
    w
}

fn task_svd(scene: &Scene, dir: &Path, runs: usize) -> Result<Value> {
    let w = trajectory_matrix(&scene.sim.observations);
    npy(dir, "svd_w.npy", &w)?;
    let m = faer::Mat::<f64>::from_fn(w.nrows(), w.ncols(), |i, j| w[[i, j]]);
    let (t, svd) = time_median(runs, || {
        m.thin_svd().map_err(|e| anyhow!("faer SVD: {e:?}"))
    })?;
    let mt = m.transpose().to_owned();
    let (t_tall, _) = time_median(runs, || {
        mt.thin_svd().map_err(|e| anyhow!("faer SVD: {e:?}"))
    })?;
    let (t_values, _) = time_median(runs, || {
        m.singular_values().map_err(|e| anyhow!("faer SVD: {e:?}"))
    })?;
    let s = svd.S().column_vector();
    let mut sv: Vec<f64> = (0..s.nrows()).map(|i| s[i]).collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    npy(dir, "svd_s_asfm.npy", &Array1::from(sv.clone()))?;
    // reconstruction check of asfm's own factors
    let (u, v) = (svd.U(), svd.V());
    let mut err = 0.0f64;
    for i in 0..w.nrows() {
        for j in 0..w.ncols() {
            let mut x = 0.0;
            for c in 0..s.nrows() {
                x += u[(i, c)] * s[c] * v[(j, c)];
            }
            err = err.max((x - w[[i, j]]).abs());
        }
    }
    let scale = sv.first().copied().unwrap_or(1.0);
    Ok(json!({
        "size": format!("{} x {}", w.nrows(), w.ncols()),
        "asfm_s": t,
        "what": "faer thin SVD (U, s, V)",
        "reconstruction_rel": err / scale,
        "asfm_transposed_s": t_tall,
        "asfm_values_only_s": t_values,
    }))
}

/// The segment stage's spectral problem on its largest affinity component: the stage's
/// affinity graph, that component (points, share of k, seed), its index, and the labels the
/// stage's spectral step (`asfm_segment::spectral_labels`, steps 3-4, before the refinement
/// of step 5) gives its points.
struct SpectralProblem {
    graph: asfm_segment::AffinityGraph,
    component: asfm_segment::Component,
    index: usize,
    components: usize,
    stage_labels: Vec<usize>,
}

fn spectral_problem(
    obs: &asfm_types::Observations,
    rayspace: &asfm_types::RaySpace,
    params: &asfm_segment::Params,
) -> Result<SpectralProblem> {
    let input = asfm_segment::Input {
        observations: obs,
        rayspace: Some(rayspace),
    };
    let graph = asfm_segment::affinity_graph(&input, params).map_err(|e| anyhow!("{e}"))?;
    let spectral = asfm_segment::spectral_labels(&graph, params).map_err(|e| anyhow!("{e}"))?;
    let components = graph.components(params);
    let (index, component) = components
        .iter()
        .enumerate()
        .max_by_key(|(i, c)| (c.points.len(), std::cmp::Reverse(*i)))
        .ok_or_else(|| anyhow!("the affinity graph has no component"))?;
    let stage_labels = component
        .points
        .iter()
        .map(|&p| spectral[p].unwrap_or(usize::MAX))
        .collect();
    Ok(SpectralProblem {
        component: component.clone(),
        index,
        components: components.len(),
        stage_labels,
        graph,
    })
}

/// asfm's embedding and k-means restarts of one component split, exported for the peer that
/// runs the same algorithm from the same k-means++ starts: the embedding (n × k, before the
/// row normalization), the start rows of every restart (R × k), every restart's inertia, and
/// the kept labels (checked against `split_component`'s).
fn export_split(
    dir: &Path,
    tag: &str,
    graph: &asfm_segment::AffinityGraph,
    comp: &asfm_segment::Component,
    k: usize,
    params: &asfm_segment::Params,
    split_labels: &[usize],
) -> Result<Value> {
    let (lambdas, emb) =
        asfm_segment::spectral_embedding(graph, comp, k, params).map_err(|e| anyhow!("{e}"))?;
    let runs =
        asfm_segment::kmeans_restarts(emb.as_ref(), k, comp, params).map_err(|e| anyhow!("{e}"))?;
    let best = runs
        .iter()
        .enumerate()
        .fold(None::<(usize, f64)>, |acc, (i, r)| match acc {
            Some((_, b)) if b <= r.inertia => acc,
            _ => Some((i, r.inertia)),
        })
        .ok_or_else(|| anyhow!("no k-means restart"))?;
    let kept = &runs[best.0];
    if adjusted_rand_index(&kept.labels, split_labels) < 1.0 - 1e-12 {
        bail!("kmeans_restarts' best run is not split_component's labelling");
    }
    let n = emb.nrows();
    let e = Array2::from_shape_fn((n, k), |(i, j)| emb[(i, j)]);
    npy(dir, &format!("spectral_embedding_asfm{tag}.npy"), &e)?;
    let starts = Array2::from_shape_fn((runs.len(), k), |(r, c)| runs[r].starts[c] as i64);
    npy(dir, &format!("spectral_kmeans_starts{tag}.npy"), &starts)?;
    let inertia = Array1::from(runs.iter().map(|r| r.inertia).collect::<Vec<_>>());
    npy(
        dir,
        &format!("spectral_kmeans_inertia_asfm{tag}.npy"),
        &inertia,
    )?;
    Ok(json!({
        "lambdas": lambdas,
        "best_restart": best.0,
        "best_inertia": best.1,
        "restarts": runs.len(),
        "lloyd_iterations": runs.iter().map(|r| r.iterations).collect::<Vec<_>>(),
    }))
}

fn task_spectral(scene: &Scene, dir: &Path, runs: usize) -> Result<Value> {
    let params = asfm_segment::Params::default();
    let sp = spectral_problem(&scene.sim.observations, &scene.rayspace, &params)?;
    let (graph, comp) = (&sp.graph, &sp.component);
    let asfm_segment::SegmentCount::Fixed(k) = comp.k else {
        bail!("the segment k is not a fixed number");
    };
    let nodes = &comp.points;
    let (t, labels) = time_median(runs, || {
        asfm_segment::split_component(graph, comp, &params).map_err(|e| anyhow!("{e}"))
    })?;
    // where the time goes: the eigensolver alone, then k-means on its embedding
    let (t_eigen, (_, emb)) = time_median(runs, || {
        asfm_segment::spectral_embedding(graph, comp, k, &params).map_err(|e| anyhow!("{e}"))
    })?;
    let (t_kmeans, _) = time_median(runs, || {
        asfm_segment::kmeans_restarts(emb.as_ref(), k, comp, &params).map_err(|e| anyhow!("{e}"))
    })?;
    // the well-posed variant: k = the number of true parts among these points
    let truth_parts: std::collections::BTreeSet<usize> = nodes
        .iter()
        .map(|&p| scene.sim.truth.point_part[p])
        .collect();
    let k_true = truth_parts.len();
    let comp_true = asfm_segment::Component {
        k: asfm_segment::SegmentCount::Fixed(k_true),
        ..comp.clone()
    };
    let (t_true, labels_true) = time_median(runs, || {
        asfm_segment::split_component(graph, &comp_true, &params).map_err(|e| anyhow!("{e}"))
    })?;
    // the stage's spectral labels on these nodes: split_component is the stage's step
    let ari_stage = adjusted_rand_index(&labels, &sp.stage_labels);
    let truth: Vec<usize> = nodes
        .iter()
        .map(|&p| scene.sim.truth.point_part[p])
        .collect();
    let edges = graph.edges_within(nodes).map_err(|e| anyhow!("{e}"))?;
    let ri: Vec<i64> = edges.iter().map(|e| e.0 as i64).collect();
    let rj: Vec<i64> = edges.iter().map(|e| e.1 as i64).collect();
    let rw: Vec<f64> = edges.iter().map(|e| e.2).collect();
    npy(dir, "spectral_rows.npy", &Array1::from(ri))?;
    npy(dir, "spectral_cols.npy", &Array1::from(rj))?;
    npy(dir, "spectral_weights.npy", &Array1::from(rw))?;
    let as_i64 = |v: &[usize]| Array1::from(v.iter().map(|&x| x as i64).collect::<Vec<_>>());
    npy(dir, "spectral_labels_asfm.npy", &as_i64(&labels))?;
    npy(dir, "spectral_labels_truth.npy", &as_i64(&truth))?;
    npy(dir, "spectral_labels_asfm_ktrue.npy", &as_i64(&labels_true))?;
    let split = export_split(dir, "", graph, comp, k, &params, &labels)?;
    let split_true = export_split(
        dir,
        "_ktrue",
        graph,
        &comp_true,
        k_true,
        &params,
        &labels_true,
    )?;
    Ok(json!({
        "k_true": k_true,
        "asfm_ktrue_s": t_true,
        "eigen_s": t_eigen,
        "kmeans_s": t_kmeans,
        "kmeans_restarts": params.kmeans_restarts,
        "kmeans_max_iterations": params.kmeans_max_iterations,
        "split": split,
        "split_ktrue": split_true,
        "ari_asfm_ktrue_vs_truth": adjusted_rand_index(&labels_true, &truth),
        "size": format!("{} nodes, {} edges, k = {k}", nodes.len(), edges.len() / 2),
        "nodes": nodes.len(),
        "k": k,
        "asfm_s": t,
        "what": "embedding (normalized Laplacian, k smallest, block Lanczos on a Chebyshev filter) + NJW rows + k-means, segment defaults",
        "ari_component_vs_stage": ari_stage,
        "ari_asfm_vs_truth": adjusted_rand_index(&labels, &truth),
        "component": sp.index,
        "components": sp.components,
    }))
}

/// The rigid problem of one body, as `fit_body` sets it up with λrb fixed at `lambda`, no
/// outlier rejection and one long round, so that its LM is the one the peers run.
fn rigid_bench_params(lambda: f64, base: &asfm_rigid::Params) -> asfm_rigid::Params {
    asfm_rigid::Params {
        smoothness_weight_init: lambda,
        adapt_smoothness: false,
        reject_outliers: false,
        max_rounds: 1,
        round_iterations: 1000,
        cost_tolerance: 1e-10,
        ..base.clone()
    }
}

fn task_rigid(scene: &Scene, dir: &Path, runs: usize) -> Result<Value> {
    let obs = &scene.sim.observations;
    let truth = &scene.sim.truth;
    let part = truth
        .parts
        .iter()
        .position(|p| p.name.contains("panel"))
        .ok_or_else(|| anyhow!("no part named like a panel in the default satellite"))?;
    let points: Vec<usize> = (0..obs.points())
        .filter(|&p| truth.point_part[p] == part)
        .collect();
    let segment = part;
    let base = asfm_rigid::Params::default();
    // λrb: the value the stage itself ends with on this body (defaults: adaptation and outlier
    // rounds), so the benchmark problem is the one the last round solves.
    let full = asfm_rigid::fit_body(
        obs,
        &scene.rayspace,
        segment,
        &points,
        false,
        &base,
        &NoProgress,
    )
    .map_err(|e| anyhow!("{e}"))?;
    let lambda = full.smoothness_weight;
    let params = rigid_bench_params(lambda, &base);
    let (t_init, pre) = time_median(runs, || {
        asfm_rigid::prepare_body(obs, &scene.rayspace, segment, &points, false, &[], &params)
            .map_err(|e| anyhow!("{e}"))
    })?;
    let cost0 = pre.cost(pre.initial()).map_err(|e| anyhow!("{e}"))?;
    let (t_fit, (body, final_state)) = time_median(runs, || {
        pre.fit_from(pre.initial(), &NoProgress)
            .map_err(|e| anyhow!("{e}"))
    })?;
    let state_final = pre.cost(&final_state).map_err(|e| anyhow!("{e}"))?;
    // one code path: fit_body with the same parameters gives the same body (compared by the
    // bit-exact Debug text: a point without sightings has a NaN RMS, and NaN != NaN)
    let (t_fit_body, direct) = time_median(runs, || {
        asfm_rigid::fit_body(
            obs,
            &scene.rayspace,
            segment,
            &points,
            false,
            &params,
            &NoProgress,
        )
        .map_err(|e| anyhow!("{e}"))
    })?;
    if format!("{direct:?}") != format!("{body:?}") {
        bail!("prepare_body + fit_from differs from fit_body with the same parameters");
    }
    // export the problem: used points and sightings, renumbered
    let used_point = pre.point_used();
    let mut local = vec![usize::MAX; used_point.len()];
    let mut used_points = Vec::new();
    for (p, &used) in used_point.iter().enumerate() {
        if used {
            local[p] = used_points.len();
            used_points.push(p);
        }
    }
    let (mut of, mut op, mut ouv) = (Vec::new(), Vec::new(), Vec::new());
    for s in pre.sightings().iter().filter(|s| s.used) {
        of.push(s.frame as i64);
        op.push(local[s.point] as i64);
        ouv.extend_from_slice(&s.uv);
    }
    let cams = obs
        .cameras
        .as_ref()
        .ok_or_else(|| anyhow!("the default scene has no cameras"))?;
    let init = pre.initial();
    let nf = pre.frames().len();
    let nobs = of.len();
    let mut cam_r = Array3::<f64>::zeros((nf, 3, 3));
    let mut cam_c = Array2::<f64>::zeros((nf, 3));
    let mut cam_k = Array2::<f64>::zeros((nf, 4));
    let mut rot0 = Array3::<f64>::zeros((nf, 3, 3));
    let mut t0 = Array2::<f64>::zeros((nf, 3));
    for (f, &frame) in pre.frames().iter().enumerate() {
        let c = &cams[frame];
        let cam_from_w = c.w_from_cam.rotation.inverse().to_rotation_matrix();
        let center = c.w_from_cam.translation.vector;
        let r = init.rotations[f].to_rotation_matrix();
        for i in 0..3 {
            for j in 0..3 {
                cam_r[[f, i, j]] = cam_from_w[(i, j)];
                rot0[[f, i, j]] = r[(i, j)];
            }
            cam_c[[f, i]] = center[i];
            t0[[f, i]] = init.translations[f][i];
        }
        let k = &c.intrinsics;
        cam_k[[f, 0]] = k.fx;
        cam_k[[f, 1]] = k.fy;
        cam_k[[f, 2]] = k.cx;
        cam_k[[f, 3]] = k.cy;
    }
    let mut x0 = Array2::<f64>::zeros((used_points.len(), 3));
    for (i, &p) in used_points.iter().enumerate() {
        for a in 0..3 {
            x0[[i, a]] = init.shape[p][a];
        }
    }
    let d0 = init.origin_in_body;
    npy(dir, "rigid_cam_from_w.npy", &cam_r)?;
    npy(dir, "rigid_cam_center.npy", &cam_c)?;
    npy(dir, "rigid_cam_k.npy", &cam_k)?;
    npy(dir, "rigid_obs_frame.npy", &Array1::from(of))?;
    npy(dir, "rigid_obs_point.npy", &Array1::from(op))?;
    npy(
        dir,
        "rigid_obs_uv.npy",
        &Array2::from_shape_vec((nobs, 2), ouv)?,
    )?;
    npy(dir, "rigid_init_rot.npy", &rot0)?;
    npy(dir, "rigid_init_t.npy", &t0)?;
    npy(dir, "rigid_init_shape.npy", &x0)?;
    npy(
        dir,
        "rigid_init_origin.npy",
        &Array1::from(vec![d0.x, d0.y, d0.z]),
    )?;
    Ok(json!({
        "size": format!("{nf} frames, {} points, {nobs} sightings, {} unknowns",
            used_points.len(), 6 * nf + 3 * used_points.len() + 3),
        "part": truth.parts[part].name,
        "lambda": lambda,
        "min_depth": pre.min_depth(),
        "init_cost": cost0,
        "final_cost": body.cost,
        "state_final_cost": state_final,
        "iterations": body.iterations,
        "stage_iterations": full.iterations,
        "residuals": body.residual_count,
        "asfm_s": t_fit,
        "fit_body_s": t_fit_body,
        "init_s": t_init,
        "what": "Schur LM (PreparedBody::fit_from: one round, fixed λ, no rejection)",
    }))
}

fn task_lowrank(dir: &Path, runs: usize) -> Result<Value> {
    const STARTS: u64 = 8;
    let m = lowrank::planted(72, 319, 4, 0.77, 1.0);
    let values = Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| {
        if m.mask[(i, j)] {
            m.values[(i, j)]
        } else {
            f64::NAN
        }
    });
    npy(dir, "lowrank_m.npy", &values)?;
    let mut starts = Array3::<f64>::zeros((STARTS as usize, m.nrows(), 4));
    let mut rms = Vec::new();
    let mut iters = Vec::new();
    let mut times = Vec::new();
    for s in 0..STARTS {
        let u0 = lowrank::start(m.nrows(), 4, s);
        for i in 0..m.nrows() {
            for c in 0..4 {
                starts[[s as usize, i, c]] = u0[(i, c)];
            }
        }
        let params = asfm_factor::LowRankParams {
            restarts: 1,
            seed: s,
            ..Default::default()
        };
        let (t, rep) = time_median(runs.min(3), || {
            asfm_factor::low_rank_missing(&m, 4, &params).map_err(|e| anyhow!("{e}"))
        })?;
        times.push(t);
        rms.push(rep.best_rms);
        iters.push(rep.outcomes[0].iterations as i64);
    }
    npy(dir, "lowrank_starts.npy", &starts)?;
    npy(dir, "lowrank_rms_asfm.npy", &Array1::from(rms.clone()))?;
    npy(dir, "lowrank_iters_asfm.npy", &Array1::from(iters))?;
    let params = asfm_factor::LowRankParams::default();
    let missing = 1.0 - m.observed() as f64 / (m.nrows() * m.ncols()) as f64;
    Ok(json!({
        "size": format!("{} x {}, rank 4, {:.1} % missing, {STARTS} starts", m.nrows(), m.ncols(), 100.0 * missing),
        "asfm_s": median(times),
        "what": "low_rank_missing, one restart per start (time per restart)",
        "max_iterations": params.max_iterations,
        "tolerance": params.tolerance,
        "best_rms": rms.iter().copied().fold(f64::INFINITY, f64::min),
    }))
}

fn main() -> Result<()> {
    let opts = parse_args()?;
    if let Some(dir) = &opts.fingerprint {
        return fingerprint::run(dir);
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let wants = |t: &str| opts.only.as_ref().is_none_or(|o| o.iter().any(|x| x == t));
    let threads = rayon::current_num_threads();
    eprintln!(
        "asfm-peers: default scene, {threads} rayon thread(s), {} runs",
        opts.runs
    );
    let t = Instant::now();
    let sc = scene()?;
    eprintln!(
        "asfm-peers: scene and rayspace in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let mut tasks = serde_json::Map::new();
    if wants("svd") {
        tasks.insert("svd".into(), task_svd(&sc, &opts.out, opts.runs)?);
        eprintln!("asfm-peers: svd done");
    }
    if wants("spectral") {
        tasks.insert("spectral".into(), task_spectral(&sc, &opts.out, opts.runs)?);
        eprintln!("asfm-peers: spectral done");
    }
    if wants("rigid") {
        tasks.insert("rigid".into(), task_rigid(&sc, &opts.out, opts.runs)?);
        eprintln!("asfm-peers: rigid done");
    }
    if wants("lowrank") {
        tasks.insert("lowrank".into(), task_lowrank(&opts.out, opts.runs)?);
        eprintln!("asfm-peers: lowrank done");
    }
    let out = json!({
        "rayon_threads": threads,
        "faer_parallelism": format!("{:?}", faer::get_global_parallelism()),
        "runs": opts.runs,
        "clock": if cpu_clock() { "cpu" } else { "wall" },
        "scene": format!("{} frames, {} points", sc.sim.observations.frames(), sc.sim.observations.points()),
        "tasks": tasks,
    });
    let path = opts.out.join("asfm.json");
    std::fs::write(&path, serde_json::to_string_pretty(&out)?)
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("asfm-peers: wrote {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ari_is_one_for_relabelled_partitions_and_low_for_unrelated_ones() {
        assert!((adjusted_rand_index(&[0, 0, 1, 1, 2], &[5, 5, 3, 3, 9]) - 1.0).abs() < 1e-12);
        let a: Vec<usize> = (0..100).map(|i| i % 2).collect();
        let b: Vec<usize> = (0..100).map(|i| (i / 2) % 2).collect();
        assert!(adjusted_rand_index(&a, &b).abs() < 0.05);
    }

    /// The component split the benchmark times is the stage's own: the stage's spectral labels
    /// of the component's points are a relabelling of `split_component`'s (ARI 1), and with the
    /// refinement (step 5) off the stage's whole labelling is `spectral_labels` of
    /// `affinity_graph`.
    #[test]
    fn split_component_is_the_segment_stage() {
        let sim = asfm_sim::Params {
            frames: 30,
            points: 400,
            ..asfm_sim::Params::default()
        };
        let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
        let rs = asfm_rayspace::run(
            &asfm_rayspace::Input {
                observations: &scene.observations,
                noise_px: Some(0.5),
            },
            &asfm_rayspace::Params::default(),
            &NoProgress,
        )
        .unwrap();
        // without the refinement (step 5) the stage's labels are its spectral step's
        let params = asfm_segment::Params {
            k: asfm_segment::SegmentCount::Fixed(8),
            refine: asfm_segment::Refine::Off,
            ..asfm_segment::Params::default()
        };
        let sp = spectral_problem(&scene.observations, &rs, &params).unwrap();
        let asfm_segment::SegmentCount::Fixed(k) = sp.component.k else {
            panic!("a fixed k gives fixed shares");
        };
        assert!(
            k >= 2 && sp.component.points.len() > 20,
            "k {k} on {} nodes",
            sp.component.points.len()
        );
        let labels = asfm_segment::split_component(&sp.graph, &sp.component, &params).unwrap();
        assert_eq!(labels.iter().max(), Some(&(k - 1)), "{k} segments");
        let ari = adjusted_rand_index(&labels, &sp.stage_labels);
        assert!(
            (ari - 1.0).abs() < 1e-12,
            "ARI with the stage's labels {ari}"
        );
        let input = asfm_segment::Input {
            observations: &scene.observations,
            rayspace: Some(&rs),
        };
        let seg = asfm_segment::run(&input, &params, &NoProgress).unwrap();
        assert_eq!(
            asfm_segment::spectral_labels(&sp.graph, &params).unwrap(),
            seg.labels
        );
        // the exported matrix is the component's symmetric affinity
        let edges = sp.graph.edges_within(&sp.component.points).unwrap();
        assert!(!edges.is_empty());
        for &(i, j, w) in &edges {
            assert!(i != j && w > 0.0 && w <= 1.0);
            assert!(edges.contains(&(j, i, w)), "({i}, {j}) has no mirror");
        }
    }

    /// The benchmark's split of `fit_body` is `fit_body`: `prepare_body` + `fit_from` gives the
    /// same body, the cost of the final state is the cost it reports, the LM lowers the
    /// initial cost, and one iteration from the same start lands between the two.
    #[test]
    fn prepared_body_is_fit_body() {
        let (obs, rs, seg) = asfm_rigid::testing::cube_scene(12, 0.02, 0.5);
        let points = seg.members(0);
        let params = asfm_rigid::Params {
            init_seeds: 200,
            round_iterations: 200,
            cost_tolerance: 1e-12,
            ..rigid_bench_params(10.0, &asfm_rigid::Params::default())
        };
        let pre = asfm_rigid::prepare_body(&obs, &rs, 0, &points, false, &[], &params).unwrap();
        let cost0 = pre.cost(pre.initial()).unwrap();
        let (body, state) = pre.fit_from(pre.initial(), &NoProgress).unwrap();
        let direct =
            asfm_rigid::fit_body(&obs, &rs, 0, &points, false, &params, &NoProgress).unwrap();
        assert_eq!(format!("{body:?}"), format!("{direct:?}"));
        let fin = pre.cost(&state).unwrap();
        let rel = (fin - body.cost).abs() / body.cost;
        assert!(
            rel < 1e-12,
            "cost of the final state {fin} vs {}",
            body.cost
        );
        assert!(
            body.cost < cost0,
            "final {} not below the start {cost0}",
            body.cost
        );
        let one = asfm_rigid::Params {
            round_iterations: 1,
            ..params
        };
        let step = asfm_rigid::fit_body(&obs, &rs, 0, &points, false, &one, &NoProgress).unwrap();
        assert!(step.cost < cost0 && step.cost > body.cost * (1.0 - 1e-9));
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }

    #[test]
    fn trajectory_matrix_interleaves_and_zero_fills() {
        let mut tracks = asfm_types::TrajectoryMatrix::new(2, 3);
        tracks.set(1, 2, [4.0, 5.0]);
        let obs = asfm_types::Observations {
            times_s: vec![0.0, 1.0],
            cameras: None,
            tracks,
            point_ids: vec![0, 1, 2],
            source: "test".into(),
        };
        let w = trajectory_matrix(&obs);
        assert_eq!(w.shape(), &[4, 3]);
        assert_eq!((w[[2, 2]], w[[3, 2]]), (4.0, 5.0));
        assert_eq!(w.sum(), 9.0);
    }
}
