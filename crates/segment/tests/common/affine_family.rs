//! A family of affine multi-body scenes for the choice of the number of motions (`k = auto`
//! without cameras): 2-5 rigid bodies, σ 0.5-2 px, 20-40 frames, 30-100 points a body, of
//! four kinds (independent motions; an articulated chain of hinges, whose neighbouring
//! subspaces share two directions; degenerate bodies, one planar and one only translating;
//! and a mix of a hinged pair with independent bodies), every choice drawn from the seed.
//! Shared by `tests/affine_and_edges.rs` and `examples/auto_count.rs`.
#![allow(dead_code)]

use asfm_types::geom::{P3, Rot3, V3};
use asfm_types::{Observations, TrajectoryMatrix};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The kinds of scene in the family.
pub const KINDS: [&str; 4] = ["independent", "articulated", "degenerate", "mixed"];

/// One scene of the family.
pub struct FamilyScene {
    /// The tracks, complete, no cameras.
    pub obs: Observations,
    /// The true body of every track.
    pub truth: Vec<usize>,
    /// The number of bodies.
    pub bodies: usize,
    /// The noise, px per coordinate.
    pub sigma: f64,
    /// One of [`KINDS`].
    pub kind: &'static str,
    /// Frames.
    pub frames: usize,
}

fn unit(rng: &mut ChaCha8Rng) -> V3 {
    V3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize()
}

fn rot(axis: &V3, angle: f64) -> Rot3 {
    Rot3::from_axis_angle(&nalgebra::Unit::new_normalize(*axis), angle)
}

/// A free motion: axis, rate (rad/frame), start translation, velocity (model units).
struct Free {
    axis: V3,
    rate: f64,
    t0: V3,
    v: V3,
    start: Rot3,
}

impl Free {
    fn draw(rng: &mut ChaCha8Rng, rotating: bool) -> Free {
        let axis = unit(rng);
        let rate = if rotating {
            rng.random_range(0.02..0.08)
        } else {
            0.0
        };
        let t0 = V3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            0.0,
        );
        let v = V3::new(
            rng.random_range(-0.06..0.06),
            rng.random_range(-0.06..0.06),
            rng.random_range(-0.06..0.06),
        );
        let start = rot(&unit(rng), rng.random_range(0.0..3.0));
        Free {
            axis,
            rate,
            t0,
            v,
            start,
        }
    }
    fn at(&self, f: usize, x: &P3) -> P3 {
        rot(&self.axis, self.rate * f as f64) * (self.start * x) + self.t0 + self.v * f as f64
    }
}

/// The scene of a seed: the kind, count, noise, frames and sizes all drawn from it.
pub fn family_scene(seed: u64) -> FamilyScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5_eeda_11c0_u64);
    let bodies = rng.random_range(2..=5usize);
    let sigma = rng.random_range(0.5..2.0);
    let frames = rng.random_range(20..=40usize);
    let kind = KINDS[rng.random_range(0..KINDS.len())];
    scene_of(&mut rng, kind, bodies, sigma, frames)
}

/// A scene of a given kind, count, noise and length (sizes and motions from `seed`).
pub fn family_scene_of(
    kind: &'static str,
    bodies: usize,
    sigma: f64,
    frames: usize,
    seed: u64,
) -> FamilyScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0ff1_ce00u64);
    scene_of(&mut rng, kind, bodies, sigma, frames)
}

fn scene_of(
    rng: &mut ChaCha8Rng,
    kind: &'static str,
    bodies: usize,
    sigma: f64,
    frames: usize,
) -> FamilyScene {
    let sizes: Vec<usize> = (0..bodies).map(|_| rng.random_range(30..=100)).collect();
    // Shapes in each body's own frame: a unit cube (planar: z = 0 for the degenerate kind's
    // first body); hinged children are offset along x from their parent.
    let mut shape: Vec<P3> = Vec::new();
    let mut truth = Vec::new();
    let planar = |b: usize| kind == "degenerate" && b == 0;
    for (b, &m) in sizes.iter().enumerate() {
        for _ in 0..m {
            let z = if planar(b) {
                0.0
            } else {
                rng.random_range(-1.0..1.0)
            };
            shape.push(P3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                z,
            ));
            truth.push(b);
        }
    }
    // Which bodies hang on a hinge from the previous one.
    let hinged = |b: usize| match kind {
        "articulated" => b >= 1,
        "mixed" => b == 1,
        _ => false,
    };
    let translating = |b: usize| kind == "degenerate" && b == 1;
    let free: Vec<Free> = (0..bodies)
        .map(|b| Free::draw(rng, !translating(b)))
        .collect();
    let hinges: Vec<(V3, f64)> = (0..bodies)
        .map(|_| (unit(rng), rng.random_range(0.03..0.08)))
        .collect();
    let n = shape.len();
    let mut tracks = TrajectoryMatrix::new(frames, n);
    for f in 0..frames {
        for p in 0..n {
            let b = truth[p];
            // Walk up the chain: the point in its body's frame, then through every hinge.
            let mut x = shape[p];
            let mut c = b;
            while hinged(c) {
                let (axis, rate) = &hinges[c];
                // child frame: offset 2.2 along x from the parent, the hinge at offset 1.1
                let pivot = V3::new(1.1, 0.0, 0.0);
                x = P3::from(pivot + rot(axis, rate * f as f64) * (x.coords - pivot))
                    + V3::new(1.1, 0.0, 0.0);
                c -= 1;
            }
            let w = free[c].at(f, &x);
            let mut noise = || -> f64 {
                let z: f64 = StandardNormal.sample(rng);
                sigma * z
            };
            tracks.set(
                f,
                p,
                [500.0 + 100.0 * w.x + noise(), 500.0 + 100.0 * w.y + noise()],
            );
        }
    }
    let obs = Observations {
        times_s: (0..frames).map(|f| f as f64).collect(),
        cameras: None,
        tracks,
        point_ids: (0..n as u64).collect(),
        source: format!("test:affine-family:{kind}"),
    };
    FamilyScene {
        obs,
        truth,
        bodies,
        sigma,
        kind,
        frames,
    }
}

/// Misclassification of `labels` against `truth` under the best one-to-one matching of
/// segments to bodies (unmatched segments and unlabeled points count as wrong).
pub fn misclassification(labels: &[Option<usize>], truth: &[usize]) -> f64 {
    let bodies = truth.iter().max().map_or(0, |m| m + 1);
    let segs = labels.iter().flatten().max().map_or(0, |m| m + 1);
    let mut overlap = vec![vec![0usize; bodies]; segs];
    for (l, &t) in labels.iter().zip(truth) {
        if let Some(l) = l {
            overlap[*l][t] += 1;
        }
    }
    // best[mask] = most points matched using the segments so far and the bodies in mask
    let mut best = vec![0usize; 1 << bodies];
    for row in &overlap {
        let prev = best.clone();
        for mask in 0..(1usize << bodies) {
            for (t, &o) in row.iter().enumerate() {
                if mask & (1 << t) == 0 {
                    let m2 = mask | (1 << t);
                    best[m2] = best[m2].max(prev[mask] + o);
                }
            }
        }
    }
    let matched = best.iter().copied().max().unwrap_or(0);
    1.0 - matched as f64 / truth.len().max(1) as f64
}
