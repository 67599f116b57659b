//! Tomasi-Kanade, the rank-4 form and multibody grouping on constructed affine scenes.

use asfm_factor::linalg::similarity_procrustes;
use asfm_factor::{
    CameraModel, Error, MultibodyParams, homogeneous_rank4, multibody, tomasi_kanade,
};
use nalgebra::{DMatrix, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random rigid body: shape 3 × P (not centred), and for every frame a rotation, a
/// weak-perspective scale and an image translation; returns (W, shape).
fn scene(
    points: usize,
    frames: usize,
    weak: bool,
    seed: u64,
) -> (DMatrix<f64>, DMatrix<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shape = DMatrix::from_fn(3, points, |r, _| {
        rng.random_range(-5.0..5.0) * [1.0, 0.8, 0.6][r] + 1.0
    });
    let mut w = DMatrix::zeros(2 * frames, points);
    let mut scales = Vec::new();
    for f in 0..frames {
        let rot = Rotation3::from_euler_angles(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-3.0..3.0),
        );
        let s = if weak {
            rng.random_range(20.0..30.0)
        } else {
            1.0
        };
        let t = [
            rng.random_range(-100.0..100.0),
            rng.random_range(-100.0..100.0),
        ];
        scales.push(s);
        for p in 0..points {
            let x = rot * Vector3::new(shape[(0, p)], shape[(1, p)], shape[(2, p)]);
            w[(2 * f, p)] = s * x[0] + t[0] + 500.0;
            w[(2 * f + 1, p)] = s * x[1] + t[1] + 500.0;
        }
    }
    (w, shape, scales)
}

fn centre(x: &DMatrix<f64>) -> DMatrix<f64> {
    let mut c = x.clone();
    for r in 0..c.nrows() {
        let m = c.row(r).mean();
        for v in c.row_mut(r).iter_mut() {
            *v -= m;
        }
    }
    c
}

/// max |recovered − s B truth| after the best B ∈ O(3) at the known scale.
fn shape_error(rec: &DMatrix<f64>, truth: &DMatrix<f64>, scale: f64) -> f64 {
    let t = centre(truth) * scale;
    let r = centre(rec);
    let (_, b) = similarity_procrustes(&r, &t);
    let bd = DMatrix::from_fn(3, 3, |i, j| b[(i, j)]);
    (r - bd * t).abs().max()
}

#[test]
fn tk_is_exact_on_noise_free_orthographic_data() {
    let (w, shape, _) = scene(30, 12, false, 1);
    let rf = tomasi_kanade(&w, CameraModel::Orthographic).unwrap();
    assert!(rf.rms <= 1e-9, "reprojection rms {}", rf.rms);
    let e = shape_error(&rf.shape, &shape, 1.0);
    assert!(
        e <= 1e-9,
        "shape differs from the truth by {e} after the best rotation"
    );
    assert!(!rf.metric_fallback);
}

#[test]
fn tk_is_exact_on_noise_free_weak_perspective_data() {
    let (w, shape, scales) = scene(25, 15, true, 2);
    let rf = tomasi_kanade(&w, CameraModel::WeakPerspective).unwrap();
    assert!(rf.rms <= 1e-9, "reprojection rms {}", rf.rms);
    // frame 0 fixes the scale: the shape is s_0 × the truth
    let e = shape_error(&rf.shape, &shape, scales[0]);
    eprintln!(
        "weak-perspective TK: rms {:.2e}, shape error {e:.2e}",
        rf.rms
    );
    assert!(e <= 1e-9, "shape differs from s0 × truth by {e}");
    for f in 0..15 {
        let (_, s) = rf.rotation(f);
        assert!(
            (s - scales[f] / scales[0]).abs() < 1e-9,
            "scale of frame {f}"
        );
    }
}

#[test]
fn homogeneous_rank4_is_exact_and_its_shape_is_homogeneous() {
    let (w, shape, _) = scene(20, 12, false, 3);
    let h = homogeneous_rank4(&w, CameraModel::Orthographic).unwrap();
    assert!(h.rms <= 1e-9, "rank-4 reprojection rms {}", h.rms);
    for p in 0..20 {
        assert!((h.shape[(3, p)] - 1.0).abs() < 1e-9, "homogeneous row {p}");
    }
    let x = h.shape.rows(0, 3).into_owned();
    let e = shape_error(&x, &shape, 1.0);
    eprintln!("rank-4 form: rms {:.2e}, shape error {e:.2e}", h.rms);
    assert!(e <= 1e-9, "rank-4 shape differs by {e}");
}

#[test]
fn degenerate_rigid_inputs_are_clear_errors() {
    // coplanar points
    let (mut w, _, _) = scene(10, 8, false, 4);
    let flat = {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let pts: Vec<Vector3<f64>> = (0..10)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    0.0,
                )
            })
            .collect();
        for f in 0..8 {
            let rot = Rotation3::from_euler_angles(0.3 * f as f64, 0.2, 0.1 * f as f64);
            for (p, x) in pts.iter().enumerate() {
                let y = rot * x;
                w[(2 * f, p)] = y[0];
                w[(2 * f + 1, p)] = y[1];
            }
        }
        w.clone()
    };
    let e = tomasi_kanade(&flat, CameraModel::Orthographic).unwrap_err();
    assert!(matches!(e, Error::Degenerate(_)), "{e}");
    assert!(e.to_string().contains("coplanar"), "{e}");
    // fewer than four points
    let (w3, _, _) = scene(3, 8, false, 5);
    let e = tomasi_kanade(&w3, CameraModel::Orthographic).unwrap_err();
    assert!(e.to_string().contains("at least four"), "{e}");
    // no rotation: every frame the same view (rank-deficient data)
    let (w1, _, _) = scene(10, 1, false, 6);
    let still = DMatrix::from_fn(16, 10, |r, c| w1[(r % 2, c)] + (r / 2) as f64);
    let e = tomasi_kanade(&still, CameraModel::Orthographic).unwrap_err();
    assert!(matches!(e, Error::Degenerate(_)), "{e}");
    // non-finite input
    let mut bad = w1.clone();
    bad[(0, 0)] = f64::NAN;
    assert!(matches!(
        tomasi_kanade(&bad, CameraModel::Orthographic),
        Err(Error::Degenerate(_)) | Err(Error::BadInput(_))
    ));
}

fn bodies(sizes: &[usize], frames: usize, seed: u64) -> (DMatrix<f64>, Vec<usize>) {
    let mut blocks = Vec::new();
    let mut labels = Vec::new();
    for (k, &n) in sizes.iter().enumerate() {
        let (w, _, _) = scene(n, frames, k % 2 == 1, seed + 17 * k as u64);
        blocks.push(w);
        labels.extend(std::iter::repeat_n(k, n));
    }
    // interleave the columns so grouping cannot rely on order
    let total: usize = sizes.iter().sum();
    let mut order: Vec<usize> = (0..total).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for i in (1..total).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
    let all = DMatrix::from_fn(2 * frames, total, |r, c| {
        let mut idx = c;
        for b in &blocks {
            if idx < b.ncols() {
                return b[(r, idx)];
            }
            idx -= b.ncols();
        }
        unreachable!()
    });
    let w = DMatrix::from_fn(2 * frames, total, |r, c| all[(r, order[c])]);
    (w, order.iter().map(|&o| labels[o]).collect())
}

fn same_partition(groups: &[Vec<usize>], truth: &[usize]) -> bool {
    groups
        .iter()
        .all(|g| g.iter().all(|&p| truth[p] == truth[g[0]]))
        && groups.len() == truth.iter().max().map_or(0, |m| m + 1)
}

#[test]
fn multibody_grouping_is_exact_on_two_and_three_bodies() {
    for (sizes, seed) in [(vec![12, 9], 10u64), (vec![10, 14, 8], 20)] {
        let (w, truth) = bodies(&sizes, 12, seed);
        let rep = multibody(&w, &MultibodyParams::default()).unwrap();
        assert_eq!(
            rep.rank,
            4 * sizes.len(),
            "total rank, σ = {:?}",
            rep.singular_values
        );
        assert!(
            same_partition(&rep.groups, &truth),
            "groups {:?}",
            rep.groups
        );
        assert!(
            rep.group_ranks.iter().all(|&r| r == 4),
            "{:?}",
            rep.group_ranks
        );
        // Q vanishes between bodies
        for i in 0..truth.len() {
            for j in 0..truth.len() {
                if truth[i] != truth[j] {
                    assert!(rep.q[(i, j)].abs() < 1e-9, "Q[{i},{j}] = {}", rep.q[(i, j)]);
                }
            }
        }
    }
}
