//! Times the phases of the segment stage's split of the default scene's largest component:
//! `cargo run --release -p asfm-segment --example split_profile [REPS] [km|emb]` (wall time;
//! `km` or `emb` repeats only the k-means restarts or only the embedding, for
//! `perf stat -e task-clock` / `perf record`; `SPECTRUM=1` prints the 80 smallest eigenvalues).
use asfm_segment::{
    Params, SegmentCount, affinity_graph, kmeans_restarts, spectral_embedding, split_component,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Wall time, ms, since an arbitrary origin.
fn cpu_ms() -> f64 {
    use std::sync::OnceLock;
    static T0: OnceLock<std::time::Instant> = OnceLock::new();
    T0.get_or_init(std::time::Instant::now)
        .elapsed()
        .as_secs_f64()
        * 1e3
}

struct Clock(f64);
impl Clock {
    fn start() -> Self {
        Self(cpu_ms())
    }
    fn ms(&self) -> f64 {
        cpu_ms() - self.0
    }
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let sim = asfm_sim::Params::default();
    let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
    let rs = asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &asfm_types::NoProgress,
    )
    .unwrap();
    let params = Params::default();
    let input = asfm_segment::Input {
        observations: &scene.observations,
        rayspace: Some(&rs),
    };
    let graph = affinity_graph(&input, &params).unwrap();
    let comps = graph.components(&params);
    let big = comps.iter().max_by_key(|c| c.points.len()).unwrap();
    let SegmentCount::Fixed(k) = big.k else {
        panic!()
    };
    println!("component {} nodes, k = {k}", big.points.len());
    if std::env::args().nth(2).as_deref() == Some("km") {
        let (_, emb) = spectral_embedding(&graph, big, k, &params).unwrap();
        for _ in 0..reps {
            std::hint::black_box(kmeans_restarts(emb.as_ref(), k, big, &params).unwrap());
        }
        return;
    }
    if std::env::args().nth(2).as_deref() == Some("emb") {
        for _ in 0..reps {
            std::hint::black_box(spectral_embedding(&graph, big, k, &params).unwrap());
        }
        return;
    }
    let (mut te, mut tk, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let t = Clock::start();
        let (_, emb) = spectral_embedding(&graph, big, k, &params).unwrap();
        te.push(t.ms());
        let t = Clock::start();
        let runs = kmeans_restarts(emb.as_ref(), k, big, &params).unwrap();
        tk.push(t.ms());
        std::hint::black_box(runs);
        let t = Clock::start();
        let l = split_component(&graph, big, &params).unwrap();
        ts.push(t.ms());
        std::hint::black_box(l);
    }
    let (_, emb) = spectral_embedding(&graph, big, k, &params).unwrap();
    let runs = kmeans_restarts(emb.as_ref(), k, big, &params).unwrap();
    let iters: Vec<usize> = runs.iter().map(|r| r.iterations).collect();
    let inertia: Vec<f64> = runs.iter().map(|r| r.inertia).collect();
    println!(
        "wall median/min: embedding {:.2}/{:.2} ms, kmeans {:.2}/{:.2} ms, split {:.2}/{:.2} ms",
        median(te.clone()),
        te.iter().copied().fold(f64::INFINITY, f64::min),
        median(tk.clone()),
        tk.iter().copied().fold(f64::INFINITY, f64::min),
        median(ts.clone()),
        ts.iter().copied().fold(f64::INFINITY, f64::min)
    );
    println!("edges {}", graph.edge_count());
    if std::env::var("SPECTRUM").is_ok() {
        let dense = Params {
            dense_eigen_max: 100_000,
            ..params.clone()
        };
        let (l, _) = spectral_embedding(&graph, big, 80, &dense).unwrap();
        println!("lambda {:.4?}", l);
    }
    println!("lloyd iterations {iters:?}\ninertia {inertia:.4?}");
}
