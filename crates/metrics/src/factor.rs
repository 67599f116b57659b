//! Scores of the affine path's factorization (`factor.asfm`): the 3D shape error of every
//! segment after the best similarity alignment.
//!
//! An affine factorization gives each segment's shape up to a similarity (under weak
//! perspective the scale is frame 0's pixels per unit) and, beyond that, up to the
//! depth-reversal (Necker) ambiguity: the mirror image of the shape with mirrored camera rows
//! explains the same images. So each segment's recovered shape `S` is aligned to the true
//! shape `X` (its points in w at one frame) by Umeyama's least-squares similarity
//! `x ≈ c R s + t` twice, once with `R` a proper rotation and once for the mirrored shape
//! `diag(1, 1, −1) S`, and the better of the two is kept; a segment whose mirror won is
//! counted in `factor.mirrored_segments`.
//!
//! The error of one segment in frame f is `Σ_i ‖x_i − (c R s_i + t)‖ / Σ_i ‖x_i − x̄‖`:
//! the seed's E3D (seed 001 eq. 21) with the norm of the centred true points in the
//! denominator, because a shape known only up to a similarity has no origin (ours). It is
//! pooled over every frame of the truth (sums of numerators and denominators), each frame
//! aligned on its own: for a segment that is one rigid part all frames agree; for a segment
//! that mixes parts no similarity fits every frame and the error shows it. `factor.e3d`
//! pools every segment's sums; `factor.e3d_worst_segment` is the largest segment error.

use asfm_types::geom::{P3, V3};
use asfm_types::{Factorization, GroundTruth};
use nalgebra::Matrix3;

/// The best similarity `x ≈ c R s + t` (Umeyama 1991) between paired point sets, with `R` a
/// proper rotation. `None` for fewer than two points or a source of zero spread.
pub fn umeyama(src: &[V3], dst: &[V3]) -> Option<(f64, Matrix3<f64>, V3)> {
    let n = src.len();
    if n < 2 || dst.len() != n {
        return None;
    }
    let nf = n as f64;
    let ms = src.iter().sum::<V3>() / nf;
    let md = dst.iter().sum::<V3>() / nf;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for (s, d) in src.iter().zip(dst) {
        cov += (d - md) * (s - ms).transpose();
        var_s += (s - ms).norm_squared();
    }
    if var_s.is_nan() || var_s <= 0.0 || !cov.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = if (u * vt).determinant() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let e = Matrix3::from_diagonal(&V3::new(1.0, 1.0, d));
    let r = u * e * vt;
    let sv = svd.singular_values;
    let c = (sv[0] + sv[1] + d * sv[2]) / var_s;
    let t = md - c * r * ms;
    Some((c, r, t))
}

/// The summed errors of a similarity-aligned shape against the truth: (Σ ‖x − (c R s + t)‖,
/// Σ ‖x − x̄‖).
fn aligned_error(src: &[V3], dst: &[V3]) -> Option<(f64, f64)> {
    let (c, r, t) = umeyama(src, dst)?;
    let nf = dst.len() as f64;
    let md = dst.iter().sum::<V3>() / nf;
    let num = src
        .iter()
        .zip(dst)
        .map(|(s, d)| (d - (c * r * s + t)).norm())
        .sum();
    let den = dst.iter().map(|d| (d - md).norm()).sum();
    Some((num, den))
}

/// The shape error of one segment.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentShapeError {
    /// The segment.
    pub segment: usize,
    /// Points scored (those with a truth position).
    pub points: usize,
    /// Σ over frames and points of the aligned distance, truth units.
    pub error_sum: f64,
    /// Σ over frames and points of the centred true norms, truth units.
    pub norm_sum: f64,
    /// `error_sum / norm_sum`.
    pub e3d: f64,
    /// Whether the mirrored shape fitted better (the depth-reversal ambiguity).
    pub mirrored: bool,
}

/// Scores of a factorization.
#[derive(Debug, Clone, PartialEq)]
pub struct FactorScores {
    /// Every scored segment (segments with fewer than three points with truth are left out).
    pub segments: Vec<SegmentShapeError>,
    /// Pooled over every scored segment.
    pub e3d: f64,
    /// The largest segment error.
    pub e3d_worst_segment: f64,
    /// Segments whose mirror image fitted better.
    pub mirrored_segments: usize,
    /// Mean over segments of the factorization's own RMS over observed entries, pixels.
    pub rms_px: f64,
}

/// The shape error of every segment of `factor` against the truth's 3D, or `None` when the
/// truth has no 3D or no segment can be scored. Point indices outside the truth are skipped.
pub fn score(factor: &Factorization, truth: &GroundTruth) -> Option<FactorScores> {
    let frames = truth.frames()?;
    truth.points_in_part.as_ref()?;
    let mirror = Matrix3::from_diagonal(&V3::new(1.0, 1.0, -1.0));
    let mut segments = Vec::new();
    for sf in &factor.segments {
        let pairs: Vec<(usize, P3)> = sf
            .points
            .iter()
            .zip(&sf.shape)
            .filter(|(p, s)| **p < truth.points() && s.coords.iter().all(|x| x.is_finite()))
            .map(|(&p, s)| (p, *s))
            .collect();
        if pairs.len() < 3 {
            continue;
        }
        let src: Vec<V3> = pairs.iter().map(|(_, s)| s.coords).collect();
        let src_m: Vec<V3> = src.iter().map(|s| mirror * s).collect();
        let mut best: Option<(f64, f64, bool)> = None;
        for (cand, mirrored) in [(&src, false), (&src_m, true)] {
            let mut num = 0.0;
            let mut den = 0.0;
            let mut ok = true;
            for f in 0..frames {
                let dst: Vec<V3> = pairs
                    .iter()
                    .filter_map(|(p, _)| truth.point_in_w(f, *p).map(|x| x.coords))
                    .collect();
                match aligned_error(cand, &dst) {
                    Some((a, b)) => {
                        num += a;
                        den += b;
                    }
                    None => ok = false,
                }
            }
            if ok && den > 0.0 && best.is_none_or(|(bn, bd, _)| num / den < bn / bd) {
                best = Some((num, den, mirrored));
            }
        }
        if let Some((num, den, mirrored)) = best {
            segments.push(SegmentShapeError {
                segment: sf.segment,
                points: pairs.len(),
                error_sum: num,
                norm_sum: den,
                e3d: num / den,
                mirrored,
            });
        }
    }
    if segments.is_empty() {
        return None;
    }
    let num: f64 = segments.iter().map(|s| s.error_sum).sum();
    let den: f64 = segments.iter().map(|s| s.norm_sum).sum();
    Some(FactorScores {
        e3d: num / den,
        e3d_worst_segment: segments.iter().map(|s| s.e3d).fold(0.0, f64::max),
        mirrored_segments: segments.iter().filter(|s| s.mirrored).count(),
        rms_px: factor.segments.iter().map(|s| s.rms_px).sum::<f64>()
            / factor.segments.len().max(1) as f64,
        segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use asfm_types::SegmentFactorization;
    use nalgebra::Rotation3;

    /// A factorization of the simulated (affine) hand whose every segment is the true part
    /// shape at frame 0 under a similarity, mirrored for odd parts, plus `noise` on the shape.
    fn hand_factorization(noise: f64) -> (Factorization, GroundTruth) {
        let sim = asfm_sim::hand::simulate(&asfm_sim::hand::HandParams::default()).unwrap();
        let truth = sim.truth.ground_truth();
        let mut segments = Vec::new();
        for k in 0..truth.parts.len() {
            let points: Vec<usize> = (0..truth.points())
                .filter(|&p| truth.point_part[p] == k)
                .collect();
            let r = Rotation3::from_euler_angles(0.3 * k as f64, -0.2, 1.1).into_inner();
            let m = if k % 2 == 1 {
                Matrix3::from_diagonal(&V3::new(1.0, -1.0, 1.0))
            } else {
                Matrix3::identity()
            };
            let shape = points
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    let x = truth.point_in_w(0, p).unwrap().coords;
                    let wobble = V3::new(
                        (i as f64 * 1.7).sin(),
                        (i as f64 * 2.3).cos(),
                        (i as f64 * 0.9).sin(),
                    );
                    P3::from(60.0 * m * r * x + V3::new(5.0, -3.0, 2.0) + noise * wobble)
                })
                .collect();
            segments.push(SegmentFactorization {
                segment: k,
                points,
                motion: vec![[[0.0; 3]; 2]; 38],
                translation: vec![[0.0; 2]; 38],
                shape,
                rms_px: 0.0,
                rank: 3,
            });
        }
        (
            Factorization {
                segments,
                singular_values: Vec::new(),
                total_rank: 0,
            },
            truth,
        )
    }

    #[test]
    fn a_similar_or_mirrored_shape_scores_zero_and_mirrors_are_counted() {
        let (fac, truth) = hand_factorization(0.0);
        let s = score(&fac, &truth).unwrap();
        assert_eq!(s.segments.len(), 16);
        assert!(s.e3d < 1e-9, "e3d {}", s.e3d);
        assert!(s.e3d_worst_segment < 1e-9, "{}", s.e3d_worst_segment);
        assert_eq!(s.mirrored_segments, 8);
        for seg in &s.segments {
            assert_eq!(
                seg.mirrored,
                seg.segment % 2 == 1,
                "segment {}",
                seg.segment
            );
        }
    }

    #[test]
    fn shape_noise_shows_in_the_error_and_a_mixed_segment_fails() {
        let (fac, truth) = hand_factorization(3.0); // 3 px on a 60 px/cm shape: 0.05 cm
        let s = score(&fac, &truth).unwrap();
        assert!(s.e3d > 1e-3 && s.e3d < 0.2, "e3d {}", s.e3d);
        // two parts in one segment: their relative pose changes, no similarity fits
        let (mut fac, truth) = hand_factorization(0.0);
        let (a, b) = (fac.segments[1].clone(), fac.segments[2].clone());
        fac.segments = vec![SegmentFactorization {
            segment: 0,
            points: a.points.iter().chain(&b.points).copied().collect(),
            shape: fac.segments[1]
                .points
                .iter()
                .chain(&fac.segments[2].points)
                .map(|&p| P3::from(truth.point_in_w(0, p).unwrap().coords * 60.0))
                .collect(),
            ..a
        }];
        let s = score(&fac, &truth).unwrap();
        assert!(s.e3d > 0.02, "a two-part segment scored {}", s.e3d);
        assert!(s.segments[0].e3d == s.e3d_worst_segment);
    }

    #[test]
    fn umeyama_recovers_a_known_similarity_and_refuses_degenerate_input() {
        let src: Vec<V3> = (0..6)
            .map(|i| V3::new(i as f64, (i * i) as f64 * 0.3, (i as f64).sin()))
            .collect();
        let r = Rotation3::from_euler_angles(0.4, -0.7, 0.2).into_inner();
        let dst: Vec<V3> = src
            .iter()
            .map(|s| 2.5 * r * s + V3::new(1.0, 2.0, 3.0))
            .collect();
        let (c, rr, t) = umeyama(&src, &dst).unwrap();
        assert!((c - 2.5).abs() < 1e-12, "{c}");
        assert!((rr - r).norm() < 1e-12);
        assert!((t - V3::new(1.0, 2.0, 3.0)).norm() < 1e-10);
        assert!(umeyama(&src[..1], &dst[..1]).is_none());
        let same = vec![V3::zeros(); 4];
        assert!(umeyama(&same, &dst[..4]).is_none());
    }
}
