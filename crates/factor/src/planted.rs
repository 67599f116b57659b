//! Planted missing-data problems with track-shaped masks (for tests, benches and examples).
//!
//! Real tracks see a point in one run of consecutive frames. [`banded_tracks`] plants such a
//! problem: a rigid object on a turntable seen by a scaled-orthographic camera (the Oxford
//! Dinosaur's setting: 36 frames, 10° apart), so that the 2F × P measurement matrix is
//! `M = U Vᵀ` with the camera rows `U = [s_f r_{f,1}ᵀ  t_{f,u}; s_f r_{f,2}ᵀ  t_{f,v}]`
//! (2F × 4) and the points `V = [X_pᵀ 1]` (P × 4): rank 4, three for the motion and one for
//! the translation. Every column is observed on one run of consecutive frames (both rows of a
//! frame together); the run length is `min_run` plus a geometric number of extra frames with
//! mean `mean_run − min_run`, capped at the number of frames, and the first frame is uniform
//! over the frames where the run fits. Observed entries get Gaussian noise σ. Units: the
//! image is about 500 wide (the object spans ±150 around the image centre (250, 250)).
//!
//! **Identifiability.** A column seen in two frames has 4 entries, as many as the rank: it fits
//! any `U` exactly and says nothing about it. A column seen in three frames or more constrains
//! the 6 × 4 block of `U` on those frames. Three consecutive frames seen together by at least
//! `rank` generic columns determine that block up to `U → U G`, and two such windows that share
//! two frames (4 rows, a generically invertible 4 × 4 block) agree on `G`: so if every window
//! `f, f+1, f+2` is covered by ≥ 4 columns, the whole `U` is determined up to one `G` (a
//! sufficient condition, checked by [`banded_tracks`]; with the defaults each window is
//! covered by about 70 columns).

use crate::Error;
use crate::measurement::MatrixWithMask;
use nalgebra::{DMatrix, Matrix3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Parameters of [`banded_tracks`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BandedParams {
    /// Frames F (default 36, 10° apart on the turntable; ≥ 3). The matrix has 2F rows.
    pub frames: usize,
    /// Tracks P, the columns (default 5 000; ≥ 1).
    pub tracks: usize,
    /// Fewest frames a track is seen in (default 2, so a column has at least 4 = rank
    /// entries; ≥ 2).
    pub min_run: usize,
    /// Mean number of frames a track is seen in (default 3.2: fill `3.2 / 36 ≈ 8.9 %`, that of
    /// the full Dinosaur sequence; in `[min_run, frames]`).
    pub mean_run: f64,
    /// Noise σ on every observed entry, image units (default 0.5; ≥ 0).
    pub sigma: f64,
    /// Seed (default 0): ChaCha8.
    pub seed: u64,
}

impl Default for BandedParams {
    fn default() -> Self {
        Self {
            frames: 36,
            tracks: 5000,
            min_run: 2,
            mean_run: 3.2,
            sigma: 0.5,
            seed: 0,
        }
    }
}

impl BandedParams {
    /// Checks every field; names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: String| {
            Err(Error::InvalidParam {
                field: field.into(),
                problem,
            })
        };
        if self.frames < 3 {
            return bad("frames", format!("must be at least 3, is {}", self.frames));
        }
        if self.tracks == 0 {
            return bad("tracks", "must be at least 1".into());
        }
        if self.min_run < 2 || self.min_run > self.frames {
            return bad(
                "min_run",
                format!("must be in 2..={}, is {}", self.frames, self.min_run),
            );
        }
        if !(self.mean_run >= self.min_run as f64 && self.mean_run <= self.frames as f64) {
            return bad(
                "mean_run",
                format!(
                    "must be in [{}, {}], is {}",
                    self.min_run, self.frames, self.mean_run
                ),
            );
        }
        if !(self.sigma >= 0.0 && self.sigma.is_finite()) {
            return bad(
                "sigma",
                format!("must be finite and ≥ 0, is {}", self.sigma),
            );
        }
        Ok(())
    }
}

/// A planted banded problem: the observed matrix and the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantedTracks {
    /// The noisy observed 2F × P matrix (interleaved u/v rows) with its track-shaped mask.
    pub observed: MatrixWithMask,
    /// The clean rank-4 matrix `U Vᵀ`, every entry.
    pub clean: DMatrix<f64>,
    /// Camera rows `U` (2F × 4): `[s r₁ᵀ t_u; s r₂ᵀ t_v]` per frame.
    pub motion: DMatrix<f64>,
    /// Points `V` (P × 4): `[X_pᵀ 1]`.
    pub shape: DMatrix<f64>,
    /// Run of every track: (first frame, number of frames).
    pub runs: Vec<(usize, usize)>,
}

impl PlantedTracks {
    /// RMS of `x − observed` over the observed entries (e.g. of the clean matrix: the noise
    /// actually drawn).
    pub fn rms_observed(&self, x: &DMatrix<f64>) -> f64 {
        let m = &self.observed;
        let mut s = 0.0;
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                if m.mask[(i, j)] {
                    s += (m.values[(i, j)] - x[(i, j)]).powi(2);
                }
            }
        }
        (s / m.observed().max(1) as f64).sqrt()
    }

    /// RMS of `x − clean` over every entry (the completion error).
    pub fn rms_completion(&self, x: &DMatrix<f64>) -> f64 {
        let d = x - &self.clean;
        (d.norm_squared() / d.len().max(1) as f64).sqrt()
    }
}

/// Plants a turntable sequence with track-shaped (banded) visibility; see the module docs.
/// Errors: an invalid parameter, or runs so short that some window of three consecutive
/// frames is covered by fewer than 4 tracks (`Degenerate`: the rank-4 factorization would not
/// be determined; lengthen `mean_run` or add tracks).
pub fn banded_tracks(p: &BandedParams) -> Result<PlantedTracks, Error> {
    p.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let f_count = p.frames;
    // the camera: turntable about the object's z axis, 10° per frame for 36 frames (a full
    // turn over the sequence), elevation 25°, scale 1 ± 5 %, translation drifting ±10
    let elevation = 25f64.to_radians();
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), -(90f64.to_radians() - elevation));
    let mut motion = DMatrix::zeros(2 * f_count, 4);
    for f in 0..f_count {
        let phase = f as f64 / f_count as f64 * std::f64::consts::TAU;
        let spin = Rotation3::from_axis_angle(&Vector3::z_axis(), phase);
        let r: Matrix3<f64> = (tilt * spin).into_inner();
        let s = 1.0 + 0.05 * (phase * 2.0).sin();
        let t = [
            250.0 + 10.0 * phase.sin(),
            250.0 + 10.0 * (phase * 0.5).cos(),
        ];
        for a in 0..2 {
            for c in 0..3 {
                motion[(2 * f + a, c)] = s * r[(a, c)];
            }
            motion[(2 * f + a, 3)] = t[a];
        }
    }
    // points uniform in an ellipsoid of half-axes 150, 150, 100
    let mut shape = DMatrix::zeros(p.tracks, 4);
    for j in 0..p.tracks {
        let x = loop {
            let x = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            if x.norm_squared() <= 1.0 {
                break x;
            }
        };
        shape[(j, 0)] = 150.0 * x[0];
        shape[(j, 1)] = 150.0 * x[1];
        shape[(j, 2)] = 100.0 * x[2];
        shape[(j, 3)] = 1.0;
    }
    let clean = &motion * shape.transpose();
    // runs: min_run + geometric extra frames with mean `mean_run − min_run`
    let extra_mean = p.mean_run - p.min_run as f64;
    let q = extra_mean / (1.0 + extra_mean); // P(one more frame)
    let mut runs = Vec::with_capacity(p.tracks);
    let mut observed = MatrixWithMask {
        values: DMatrix::zeros(2 * f_count, p.tracks),
        mask: DMatrix::from_element(2 * f_count, p.tracks, false),
    };
    for j in 0..p.tracks {
        let mut len = p.min_run;
        while len < f_count && rng.random_range(0.0..1.0) < q {
            len += 1;
        }
        let first = rng.random_range(0..=f_count - len);
        runs.push((first, len));
        for f in first..first + len {
            for i in [2 * f, 2 * f + 1] {
                observed.mask[(i, j)] = true;
                observed.values[(i, j)] =
                    clean[(i, j)] + p.sigma * rng.sample::<f64, _>(StandardNormal);
            }
        }
    }
    // identifiability (sufficient): every window of three consecutive frames seen by ≥ 4 tracks
    for f in 0..f_count - 2 {
        let n = runs
            .iter()
            .filter(|&&(a, l)| a <= f && f + 3 <= a + l)
            .count();
        if n < 4 {
            return Err(Error::Degenerate(format!(
                "frames {f}..={} are seen together by {n} tracks, fewer than 4: the rank-4 \
                 factorization is not determined (lengthen mean_run or add tracks)",
                f + 2
            )));
        }
    }
    crate::lowrank::check_problem(&observed, 4)?;
    Ok(PlantedTracks {
        observed,
        clean,
        motion,
        shape,
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_banded_problem_has_the_dinosaur_fill_and_rank_4() {
        let pl = banded_tracks(&BandedParams::default()).unwrap();
        let fill = pl.observed.observed() as f64 / (72.0 * 5000.0);
        assert!((fill - 3.2 / 36.0).abs() < 0.004, "fill {fill}");
        assert!(pl.runs.iter().all(|&(_, l)| l >= 2));
        let s = pl.clean.clone().svd(false, false).singular_values;
        assert!(s[4] < 1e-9 * s[0], "rank above 4: {:?}", s.as_slice());
        assert!(s[3] > 1e-3 * s[0], "rank below 4: {:?}", s.as_slice());
    }

    #[test]
    fn too_short_runs_are_reported() {
        let e = banded_tracks(&BandedParams {
            tracks: 20,
            mean_run: 2.0,
            ..BandedParams::default()
        })
        .unwrap_err();
        assert!(matches!(e, Error::Degenerate(_)), "{e}");
        let e = banded_tracks(&BandedParams {
            mean_run: 1.0,
            ..BandedParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("mean_run"), "{e}");
    }
}
