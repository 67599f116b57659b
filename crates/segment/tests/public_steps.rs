//! The stage's public steps (`affinity_graph`, `AffinityGraph::components`,
//! `split_component`, `spectral_labels`) put together give `run`'s labels, and the exported
//! affinity is the symmetric matrix the stage clusters.
mod common;

use asfm_segment::{
    Input, Params, SegmentCount, affinity_graph, kmeans_restarts, spectral_embedding,
    spectral_labels, split_component,
};
use asfm_types::NoProgress;

#[test]
fn public_steps_rebuild_the_stage_labels() {
    let sim = common::sim_scene(&asfm_sim::Params {
        frames: 30,
        points: 400,
        ..asfm_sim::Params::default()
    });
    let rs = common::rayspace(&sim.observations);
    let input = Input {
        observations: &sim.observations,
        rayspace: Some(&rs),
    };
    // The spectral steps alone (the refinement, step 5, is checked below).
    let params = Params {
        k: SegmentCount::Fixed(8),
        refine: asfm_segment::Refine::Off,
        ..Params::default()
    };
    let seg = asfm_segment::run(&input, &params, &NoProgress).unwrap();
    let refined = asfm_segment::run(
        &input,
        &Params {
            refine: asfm_segment::Refine::Motions,
            ..params.clone()
        },
        &NoProgress,
    )
    .unwrap();
    let step5 = asfm_segment::refine_labels(&input, &params, &seg.labels, seg.main_body).unwrap();
    assert_eq!(
        step5.labels, refined.labels,
        "refine_labels after spectral_labels is the stage"
    );
    assert_eq!(refined.main_body.is_some(), step5.has_main_body);
    let graph = affinity_graph(&input, &params).unwrap();
    assert_eq!(graph.points(), 400);
    assert!(graph.has_main_body() && graph.edge_count() > 0);
    assert!(
        graph.active().iter().all(|&p| !graph.main_body()[p]),
        "the main body is not clustered"
    );
    assert_eq!(spectral_labels(&graph, &params).unwrap(), seg.labels);

    // Every component's split has its share of k, and the shares add up to k.
    let components = graph.components(&params);
    let mut total = usize::from(graph.has_main_body());
    for c in &components {
        let SegmentCount::Fixed(k) = c.k else {
            panic!("fixed k, fixed shares")
        };
        total += k;
        let labels = split_component(&graph, c, &params).unwrap();
        assert_eq!(labels.len(), c.points.len());
        assert!(labels.iter().all(|&l| l < k));
        // the stage labels these points with k distinct segments too, one for one
        let mut pairs: Vec<(usize, usize)> = labels
            .iter()
            .zip(&c.points)
            .map(|(&l, &p)| (l, seg.labels[p].unwrap()))
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        let local: std::collections::BTreeSet<usize> = pairs.iter().map(|x| x.0).collect();
        let global: std::collections::BTreeSet<usize> = pairs.iter().map(|x| x.1).collect();
        assert!(pairs.len() == local.len() && pairs.len() == global.len());
        let (lambdas, vectors) = spectral_embedding(&graph, c, k, &params).unwrap();
        assert_eq!((vectors.nrows(), vectors.ncols()), (c.points.len(), k));
        assert!(lambdas.windows(2).all(|w| w[0] <= w[1] + 1e-12));
        assert!(lambdas[0].abs() < 1e-8, "a connected component has λ₁ = 0");
        // k-means restarts: split_component keeps the first of lowest inertia
        let runs = kmeans_restarts(vectors.as_ref(), k, c, &params).unwrap();
        if k > 1 {
            assert_eq!(runs.len(), params.kmeans_restarts);
            let best = runs
                .iter()
                .fold(&runs[0], |b, r| if r.inertia < b.inertia { r } else { b });
            assert_eq!(best.labels, labels);
            for r in &runs {
                assert_eq!(r.starts.len(), k);
                let distinct: std::collections::BTreeSet<usize> =
                    r.starts.iter().copied().collect();
                assert_eq!(distinct.len(), k, "k-means++ picks distinct rows");
                assert!(r.inertia >= best.inertia && r.inertia.is_finite());
            }
        }
    }
    assert_eq!(total, 8);

    // The exported affinity is symmetric with weights in (0, 1], between component points.
    let big = components.iter().max_by_key(|c| c.points.len()).unwrap();
    let edges = graph.edges_within(&big.points).unwrap();
    let n = big.points.len();
    let mut dense = vec![0.0f64; n * n];
    for &(i, j, w) in &edges {
        assert!(i < n && j < n && i != j && w > 0.0 && w <= 1.0);
        dense[i * n + j] = w;
    }
    for i in 0..n {
        for j in 0..n {
            assert_eq!(dense[i * n + j].to_bits(), dense[j * n + i].to_bits());
        }
    }
    let (nb, w) = graph.neighbours(big.points[0]).unwrap();
    assert_eq!(nb.len(), w.len());
    assert!(graph.neighbours(400).is_none());
    assert!(graph.edges_within(&[3, 1]).is_err(), "nodes must increase");
    assert!(
        graph.edges_within(&[1, 400]).is_err(),
        "nodes must be points"
    );
}
