//! Feature points spread at random over the faces of the components.
//!
//! A face is drawn with probability proportional to `area × density` of its component, then a
//! point uniformly on the face. Samples that fall inside or on another component's box at the
//! home pose (e.g. the foot of an arm link standing on the body) are drawn again: they could
//! never be seen. Each point then gets its fading threshold τ, uniform in (0, 1).

use crate::satellite::{FACES_PER_BOX, box_faces, in_box};
use crate::{Error, Satellite};
use asfm_types::geom::{P3, V3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Attempts per point before giving up on a satellite whose faces are all covered.
const MAX_ATTEMPTS: usize = 10_000;

/// One feature point of the model, in its component frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelPoint {
    /// Component index.
    pub component: usize,
    /// Face index on the component (0..6: −x, +x, −y, +y, −z, +z).
    pub face: usize,
    /// Position in the component frame.
    pub p_in_comp: P3,
    /// Outward unit normal of its face in the component frame.
    pub n_in_comp: V3,
    /// Fading threshold τ in (0, 1).
    pub threshold: f64,
}

/// Draws `count` points on `sat` from the seed (stream 0 of ChaCha8 seeded with `seed`).
pub fn sample_points(sat: &Satellite, count: usize, seed: u64) -> Result<Vec<ModelPoint>, Error> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(0);
    let faces: Vec<_> = sat
        .components
        .iter()
        .map(|c| box_faces(c.shape.center, c.shape.half_extents))
        .collect();
    // Cumulative weights over (component, face).
    let mut cumulative = Vec::with_capacity(faces.len() * FACES_PER_BOX);
    let mut total = 0.0;
    for (c, fs) in faces.iter().enumerate() {
        for r in fs {
            total += 4.0 * r.half_u * r.half_v * sat.components[c].density;
            cumulative.push(total);
        }
    }
    if !(total > 0.0 && total.is_finite()) {
        return Err(Error::InvalidParam {
            field: "satellite.components".into(),
            problem: "the faces have no area".into(),
        });
    }
    let mut points = Vec::with_capacity(count);
    for _ in 0..count {
        let mut found = None;
        for _ in 0..MAX_ATTEMPTS {
            let x: f64 = rng.random::<f64>() * total;
            let k = cumulative
                .partition_point(|&c| c <= x)
                .min(cumulative.len() - 1);
            let (c, f) = (k / FACES_PER_BOX, k % FACES_PER_BOX);
            let r = &faces[c][f];
            let s: f64 = rng.random_range(-1.0..1.0);
            let t: f64 = rng.random_range(-1.0..1.0);
            let p = r.center + r.u * (s * r.half_u) + r.v * (t * r.half_v);
            let covered = sat
                .components
                .iter()
                .enumerate()
                .any(|(o, cs)| o != c && in_box(&p, cs.shape.center, cs.shape.half_extents));
            if !covered {
                found = Some((c, f, p, r.normal));
                break;
            }
        }
        let Some((component, face, p_in_comp, n_in_comp)) = found else {
            return Err(Error::InvalidParam {
                field: "satellite.components".into(),
                problem: "no free face area left to place points on".into(),
            });
        };
        // Open interval (0, 1): a threshold of exactly 0 would let a faded point through.
        let threshold = rng.random_range(1e-6..1.0 - 1e-6);
        points.push(ModelPoint {
            component,
            face,
            p_in_comp,
            n_in_comp,
            threshold,
        });
    }
    Ok(points)
}
