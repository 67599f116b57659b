//! # asfm-screen: the tracks' noise level and their gross outliers
//!
//! **Takes** the [`asfm_types::Observations`] (with or without cameras) and **gives** a
//! [`asfm_types::TrackScreen`]: the pixel noise σ every later stage derives its levels from,
//! and the sightings that are off their own track, which no later stage sees
//! ([`TrackScreen::apply`]).
//!
//! **Method** (ours; the seeds assume a known σ and no gross errors). A feature's image path
//! is smooth in time whatever moves it (the inspector's camera, a part's joint), so over a
//! short stretch it is a polynomial `x(t) = Σ_{j≤d} c_j t^j` of low degree d
//! ([`Params::degree`]) plus the tracker's noise. For every sighting k of a track:
//! - its neighbours are the `w` ([`Params::window`]) accepted sightings before and after it
//!   on the same track (more on one side at the track's ends, 2w in all);
//! - the polynomial is fitted to them by least squares (k itself left out), `x̂_k` its value at
//!   k's frame, and `v_k = 1 + e₀ᵀ (TᵀT)⁻¹ e₀` the variance factor of that prediction
//!   (T the Vandermonde matrix of the neighbours' times), so that for a good sighting
//!   `z_k = ‖x_k − x̂_k‖² / v_k ~ σ² χ²(2)`;
//! - the noise is `σ̂² = median(z) / m_c` over the accepted sightings, `m_c = −2 ln((1 + α)/2)`
//!   the median of a χ²(2) variable truncated at the rejection level `c = −2 ln α`; a median
//!   because a slid or drifting track the polynomial cannot follow inflates a mean;
//! - a sighting is rejected when `z_k > c σ̂²`: the χ²(2) test at the significance level
//!   α ([`Params::alpha`]: the share of good sightings lost).
//!
//! The rejections and σ̂ depend on each other, and a gross outlier spoils the fits of its
//! neighbours; so the first pass fits each neighbourhood robustly (least median of squares
//! over every (d+1)-subset of the neighbours, then least squares on the better half), and then
//! passes of plain least squares over the accepted neighbours alternate with σ̂ until no
//! decision changes ([`Params::max_iterations`]). A sighting with fewer than d + 2
//! neighbours cannot be judged: it is kept (`untested`) but supports no other sighting's fit.
//!
//! A given σ (`noise_px` a number) skips the measurement; the rejection test then uses it.
//!
//! **Determinism.** Tracks are processed in parallel (rayon) and collected in column order;
//! σ̂ is a median. The output is identical for any thread count.
//!
//! ```
//! use asfm_screen::{run, Input, Params};
//! let sim = asfm_sim::Params { frames: 30, points: 300, noise_px: 1.0, outlier_fraction: 0.05,
//!     ..asfm_sim::Params::default() };
//! let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
//! let screen = run(&Input { observations: &scene.observations }, &Params::default(),
//!     &asfm_types::NoProgress).unwrap();
//! assert!((screen.noise.sigma_px - 1.0).abs() < 0.15);
//! assert!(screen.rejected.len() > scene.truth.outliers.len() / 2);
//! ```
#![deny(missing_docs)]

use asfm_types::{
    NoiseEstimate, NoiseMethod, Observations, Progress, PxLevel, RejectReason, RejectedSighting,
    TrackScreen, ValidationError,
};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Bump when the output changes for the same input and params.
pub const STAGE_VERSION: u32 = 1;

/// The artifacts screen reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks (cameras are not used).
    pub observations: &'a Observations,
}

/// Parameters of the screen stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// σ, the tracks' pixel noise per coordinate: `"auto"` (default) measures it, a number
    /// > 0 gives it.
    pub noise_px: PxLevel,
    /// α: the significance level of the per-sighting test, the share of good sightings it
    /// rejects, in (0, 0.5). Default 10⁻³ (60 of the default scene's 60 000 sightings).
    pub alpha: f64,
    /// d: the degree of the local polynomial of a track's image path, 1 ..= 4. Default 2
    /// (docs/method/screen.md has the sensitivity).
    pub degree: usize,
    /// w: the accepted sightings on each side a sighting is predicted from, ≥ 1, with 2w ≥ d + 2
    /// and 2w ≤ 12. Default 3 (docs/method/screen.md).
    pub window: usize,
    /// Passes of (decisions, σ̂) after the robust first pass, at most, ≥ 1. Default 10.
    pub max_iterations: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            noise_px: PxLevel::Auto,
            alpha: 1e-3,
            degree: 2,
            window: 3,
            max_iterations: 10,
        }
    }
}

impl Params {
    /// Checks every field; the error names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: String| {
            Err(Error::InvalidParam {
                field: field.into(),
                problem,
            })
        };
        if let Some(p) = self.noise_px.problem() {
            return bad("noise_px", p);
        }
        if !(self.alpha > 0.0 && self.alpha < 0.5) {
            return bad("alpha", format!("must be in (0, 0.5), is {}", self.alpha));
        }
        if !(1..=4).contains(&self.degree) {
            return bad("degree", format!("must be 1 ..= 4, is {}", self.degree));
        }
        if self.window == 0 || 2 * self.window < self.degree + 2 || 2 * self.window > 12 {
            return bad(
                "window",
                format!(
                    "must be ≥ 1 with d + 2 ≤ 2w ≤ 12 (d = {}), is {}",
                    self.degree, self.window
                ),
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1".into());
        }
        Ok(())
    }

    /// The rejection level c = −2 ln α of `z / σ²` (the χ²(2) quantile at 1 − α).
    pub fn level(&self) -> f64 {
        -2.0 * self.alpha.ln()
    }
}

/// Errors of the screen stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of range.
    #[error("screen: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The observations are inconsistent.
    #[error("screen: invalid observations: {0}")]
    InvalidInput(#[from] ValidationError),
    /// Too few sightings can be judged to measure the noise.
    #[error(
        "screen: cannot measure the noise: only {tested} sightings have {needed} or more neighbours on their track (tracks too short); give it with `screen.noise_px = <pixels>`"
    )]
    TooFewSightings {
        /// Sightings that could be judged.
        tested: usize,
        /// The neighbours each needs.
        needed: usize,
    },
}

/// Fewest judged sightings σ̂ may rest on.
const MIN_SAMPLES: usize = 20;

/// One track: its frames and pixels.
struct Track {
    point: usize,
    frames: Vec<usize>,
    uvs: Vec<[f64; 2]>,
}

/// A sighting's leave-one-out statistic `z = ‖x − x̂‖² / v` and its window class (None: too
/// few neighbours).
type Stat = Option<(f64, u16)>;

/// Runs the stage.
pub fn run(input: &Input, params: &Params, progress: &dyn Progress) -> Result<TrackScreen, Error> {
    params.validate()?;
    use asfm_types::Artifact;
    input.observations.validate()?;
    let obs = input.observations;
    let tracks: Vec<Track> = (0..obs.points())
        .map(|p| {
            let t = obs.tracks.track(p);
            Track {
                point: p,
                frames: t.iter().map(|(f, _)| *f).collect(),
                uvs: t.iter().map(|(_, uv)| *uv).collect(),
            }
        })
        .collect();
    let total = params.max_iterations as u64 + 1;
    progress.start("screening tracks", total);
    let c = params.level();

    // The robust first pass.
    let mut stats: Vec<Vec<Stat>> = tracks
        .par_iter()
        .map(|t| {
            let all = vec![true; t.frames.len()];
            pass(t, |k| robust_stat(t, k, &all, params))
        })
        .collect();
    progress.advance(1);
    // The first scales, before anything is rejected: the lower quartile of each class against
    // χ²(2)'s (−2 ln 0.75), which a class holds to while up to 3/4 of it is gross (a median
    // lets a class of track ends, where outliers crowd, set its scale from the outliers).
    let mut scales = class_scales(&stats, None, 0.25, -2.0 * 0.75f64.ln(), params)?;
    // Which sightings support their neighbours' fits: the judged ones that pass. A sighting
    // too isolated to be judged is kept in the data but supports no fit (a gross error at a
    // track's end would otherwise spoil its neighbours' predictions).
    let decide = |stats: &[Vec<Stat>], scales: &Scales| -> Vec<Vec<bool>> {
        stats
            .iter()
            .map(|s| {
                s.iter()
                    .map(|z| z.is_some_and(|(z, class)| z <= c * scales.of(class)))
                    .collect()
            })
            .collect()
    };
    let mut accepted = decide(&stats, &scales);
    let m_c = -2.0 * ((1.0 + params.alpha) / 2.0).ln();
    for _ in 0..params.max_iterations {
        stats = tracks
            .par_iter()
            .zip(&accepted)
            .map(|(t, ok)| pass(t, |k| plain_stat(t, k, ok, params)))
            .collect();
        progress.advance(1);
        scales = class_scales(&stats, Some(&accepted), 0.5, m_c, params)?;
        let next = decide(&stats, &scales);
        let changed = next != accepted;
        accepted = next;
        if !changed {
            break;
        }
    }
    progress.finish();
    // The noise itself from the tightest symmetric windows (two accepted sightings on each
    // side within two frames, degree d): the least path bias, where a w-frame window already
    // carries some when the parts turn fast per frame (the w-frame scales above stay the
    // test's, bias included).
    let (sigma2, samples) = match params.noise_px {
        PxLevel::Px(s) => (s * s, 0),
        PxLevel::Auto => {
            let tight = Params {
                window: (params.degree + 2).div_ceil(2),
                ..params.clone()
            };
            let mut z: Vec<f64> = tracks
                .par_iter()
                .zip(&accepted)
                .flat_map_iter(|(t, ok)| {
                    (0..t.frames.len())
                        .filter(|&k| ok[k])
                        .filter_map(|k| plain_stat(t, k, ok, &tight))
                        .filter(|(_, class)| *class == 0)
                        .map(|(z, _)| z)
                })
                .collect();
            if z.len() < MIN_SAMPLES {
                (scales.noise, 0)
            } else {
                let n = z.len();
                (median(&mut z) / m_c, n)
            }
        }
    };
    // The sightings no judged sighting could support get a last, robust look with the other
    // unjudged ones as support too (a short track's gross error is still caught); they never
    // support a judged sighting's fit.
    let usable: Vec<Vec<bool>> = accepted
        .iter()
        .zip(&stats)
        .map(|(ok, st)| ok.iter().zip(st).map(|(a, z)| *a || z.is_none()).collect())
        .collect();
    // What even that cannot judge is interpolated from its few neighbours with no spare (a
    // track of three or four sightings): a gross error then fails its own test and its
    // neighbours', and the whole inconsistent group goes; a lost good sighting of so short a
    // track costs little, a kept gross error costs its track.
    let mut stats: Vec<Vec<Stat>> = tracks
        .par_iter()
        .zip(&usable)
        .zip(&stats)
        .map(|((t, usable), st)| {
            pass(t, |k| {
                st[k]
                    .or_else(|| robust_stat(t, k, usable, params))
                    .or_else(|| spare_free_stat(t, k, usable, params))
            })
        })
        .collect();
    // The classes the last look made get their own scales (over the sightings it judged
    // and the accepted ones: at most the outliers' share of them is gross).
    let last_scales = class_scales(&stats, Some(&usable), 0.5, m_c, params)?;
    for (class, scale) in last_scales.ends {
        scales.ends.entry(class).or_insert(scale);
    }
    for st in &mut stats {
        for z in st.iter_mut() {
            if let Some((v, class)) = z
                && !v.is_finite()
            {
                *z = Some((f64::MAX, *class));
            }
        }
    }

    let mut rejected = Vec::new();
    let (mut tested, mut untested) = (0, 0);
    for (t, s) in tracks.iter().zip(&stats) {
        for (k, z) in s.iter().enumerate() {
            match z {
                None => untested += 1,
                Some((z, class)) => {
                    tested += 1;
                    let scale = scales.of(*class);
                    if *z > c * scale {
                        rejected.push(RejectedSighting {
                            frame: t.frames[k],
                            point: t.point,
                            stage: "screen".into(),
                            reason: RejectReason::OffTrack,
                            statistic: z / scale,
                        });
                    }
                }
            }
        }
    }
    let (method, samples) = match params.noise_px {
        PxLevel::Px(_) => (NoiseMethod::Given, 0),
        PxLevel::Auto => (
            NoiseMethod::TrackSmoothness {
                degree: params.degree,
                window: params.window,
            },
            samples,
        ),
    };
    Ok(TrackScreen {
        noise: NoiseEstimate {
            sigma_px: sigma2.sqrt(),
            method,
            samples,
        },
        rejected,
        alpha: params.alpha,
        untested,
        tested,
    })
}

/// The squared scales of the statistic: σ² (class 0, the noise) and each end class's own
/// (never below σ²: the bias of an extrapolation only adds).
struct Scales {
    noise: f64,
    ends: std::collections::BTreeMap<u16, f64>,
    /// Every end class pooled, for a class too rare for a scale of its own.
    pooled_ends: f64,
}

impl Scales {
    fn of(&self, class: u16) -> f64 {
        if class == 0 {
            self.noise
        } else {
            self.ends.get(&class).copied().unwrap_or(self.pooled_ends)
        }
    }
}

/// The scales from the statistics of the accepted sightings (all when `accepted` is None):
/// the `q`-quantile over m per class (m: the reference law's q-quantile), the noise class
/// given when `noise_px` is a number.
fn class_scales(
    stats: &[Vec<Stat>],
    accepted: Option<&[Vec<bool>]>,
    q: f64,
    m: f64,
    params: &Params,
) -> Result<Scales, Error> {
    let mut by_class: std::collections::BTreeMap<u16, Vec<f64>> = Default::default();
    for (p, s) in stats.iter().enumerate() {
        for (k, z) in s.iter().enumerate() {
            if let Some((z, class)) = z
                && accepted.is_none_or(|a| a[p][k])
            {
                by_class.entry(*class).or_default().push(*z);
            }
        }
    }
    let noise = match params.noise_px {
        PxLevel::Px(s) => s * s,
        PxLevel::Auto => {
            // The symmetric windows, or every judged sighting when the tracks are too short
            // for enough of those (an upper bound of σ̂; the tight windows refine it).
            let mut z: Vec<f64> = by_class.get(&0).cloned().unwrap_or_default();
            if z.len() < MIN_SAMPLES {
                z = by_class.values().flatten().copied().collect();
            }
            if z.len() < MIN_SAMPLES {
                return Err(Error::TooFewSightings {
                    tested: z.len(),
                    needed: params.degree + 2,
                });
            }
            quantile(&mut z, q) / m
        }
    };
    let mut pooled: Vec<f64> = by_class
        .iter()
        .filter(|(class, _)| **class != 0)
        .flat_map(|(_, z)| z.iter().copied())
        .collect();
    let pooled_ends = if pooled.len() >= MIN_SAMPLES {
        (quantile(&mut pooled, q) / m).max(noise)
    } else {
        noise
    };
    let ends = by_class
        .into_iter()
        .filter(|(class, z)| *class != 0 && z.len() >= MIN_SAMPLES)
        .map(|(class, mut z)| (class, (quantile(&mut z, q) / m).max(noise)))
        .collect();
    Ok(Scales {
        noise,
        ends,
        pooled_ends,
    })
}

/// The q-quantile of `v` (the lower one of the two nearest ranks; sorted in place; `v`
/// non-empty). q = 0.5 is [`median`] for odd lengths.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if q == 0.5 {
        return median(v);
    }
    v.sort_unstable_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).floor() as usize]
}

/// The median of `v` (sorted in place; `v` non-empty, NaN otherwise).
fn median(v: &mut [f64]) -> f64 {
    asfm_types::stats::median(v).unwrap_or(f64::NAN)
}

/// The neighbours of sighting k (frames `frames`) among the sightings `usable` marks, and
/// their class. The window is in time, so that a rejection never widens it and a gap in the
/// track is never bridged: the same number j of sightings on each side within w frames when
/// j ≥ ⌈(d + 2)/2⌉ (class 0: a symmetric window, where the path's odd-order terms cancel in
/// the prediction), else up to 2w sightings within 2w frames from both sides (class
/// 1 + 16 × before + after: a track's end, an extrapolation whose bias the class's own scale
/// absorbs).
fn neighbours(
    frames: &[usize],
    k: usize,
    w: usize,
    d: usize,
    usable: impl Fn(usize) -> bool,
) -> (Vec<usize>, u16) {
    let fk = frames[k];
    let before: Vec<usize> = (0..k)
        .rev()
        .take_while(|&j| fk - frames[j] <= 2 * w)
        .filter(|&j| usable(j))
        .take(2 * w)
        .collect();
    let after: Vec<usize> = (k + 1..frames.len())
        .take_while(|&j| frames[j] - fk <= 2 * w)
        .filter(|&j| usable(j))
        .take(2 * w)
        .collect();
    let near = |v: &[usize]| v.iter().filter(|&&j| frames[j].abs_diff(fk) <= w).count();
    let j = near(&before).min(near(&after));
    let (nb, na, class) = if 2 * j >= d + 2 {
        (j, j, 0)
    } else {
        let na = after.len().min(2 * w - before.len().min(w));
        let nb = before.len().min(2 * w - na);
        (nb, na, 1 + 16 * nb as u16 + na as u16)
    };
    let mut out: Vec<usize> = before[..nb].iter().rev().copied().collect();
    out.extend_from_slice(&after[..na]);
    (out, class)
}

/// The least-squares polynomial of degree d through `(t_i, x_i)`; returns the prediction at
/// t = 0 and its variance factor v = 1 + [(TᵀT)⁻¹]₀₀ (None when the fit is singular).
fn predict(ts: &[f64], xs: &[[f64; 2]], d: usize) -> Option<([f64; 2], f64)> {
    let m = ts.len();
    let scale = ts.iter().fold(0.0f64, |a, t| a.max(t.abs())).max(1.0);
    let t = DMatrix::from_fn(m, d + 1, |i, j| (ts[i] / scale).powi(j as i32));
    let ata = t.transpose() * &t;
    let chol = ata.cholesky()?;
    let inv00 = chol.solve(&DVector::from_fn(d + 1, |j, _| (j == 0) as u8 as f64))[0];
    let mut out = [0.0; 2];
    for (c, o) in out.iter_mut().enumerate() {
        let y = DVector::from_fn(m, |i, _| xs[i][c]);
        *o = chol.solve(&(t.transpose() * y))[0];
    }
    (inv00.is_finite() && inv00 > 0.0).then_some((out, 1.0 + inv00))
}

/// The statistic of sighting k predicted from the sightings `nb`.
fn stat(track: &Track, k: usize, nb: &[usize], d: usize) -> Option<f64> {
    let f0 = track.frames[k] as f64;
    let ts: Vec<f64> = nb.iter().map(|&j| track.frames[j] as f64 - f0).collect();
    let xs: Vec<[f64; 2]> = nb.iter().map(|&j| track.uvs[j]).collect();
    let (x, v) = predict(&ts, &xs, d)?;
    let r = [track.uvs[k][0] - x[0], track.uvs[k][1] - x[1]];
    Some((r[0] * r[0] + r[1] * r[1]) / v)
}

/// One statistic per sighting of `track`, by `judge`.
fn pass(track: &Track, judge: impl Fn(usize) -> Stat) -> Vec<Stat> {
    (0..track.frames.len()).map(judge).collect()
}

/// Sighting k's neighbours among the `usable` ones (see [`neighbours`]).
fn usable_neighbours(
    track: &Track,
    k: usize,
    usable: &[bool],
    params: &Params,
) -> (Vec<usize>, u16) {
    neighbours(&track.frames, k, params.window, params.degree, |j| {
        usable[j]
    })
}

/// The robust judgement (the first pass and the last look): the neighbourhood fitted by
/// least median of squares over every (deg+1)-subset, then least squares on the better half.
fn robust_stat(track: &Track, k: usize, usable: &[bool], params: &Params) -> Stat {
    let (nb, class) = usable_neighbours(track, k, usable, params);
    let (d, class) = fit_degree(nb.len(), class, params.degree, 2)?;
    let f0 = track.frames[k] as f64;
    let ts: Vec<f64> = nb.iter().map(|&j| track.frames[j] as f64 - f0).collect();
    let xs: Vec<[f64; 2]> = nb.iter().map(|&j| track.uvs[j]).collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for_each_subset(nb.len(), d + 1, &mut |subset| {
        let res: Vec<f64> = (0..nb.len())
            .map(|i| {
                let p = lagrange(subset, &ts, &xs, ts[i]);
                let r = [xs[i][0] - p[0], xs[i][1] - p[1]];
                r[0] * r[0] + r[1] * r[1]
            })
            .collect();
        let mut sorted = res.clone();
        let score = median(&mut sorted);
        if score.is_finite() && best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, res));
        }
    });
    let (_, res) = best?;
    let mut order: Vec<usize> = (0..nb.len()).collect();
    order.sort_by(|&a, &b| res[a].total_cmp(&res[b]).then(a.cmp(&b)));
    let keep = (nb.len() / 2 + 1).max(d + 1).min(nb.len());
    let mut half: Vec<usize> = order[..keep].iter().map(|&i| nb[i]).collect();
    half.sort_unstable();
    stat(track, k, &half, d).map(|z| (z, class))
}

/// The last resort of a sighting no spare-keeping fit can judge: the interpolating
/// polynomial through its usable neighbours (degree n − 1 ≤ d, at least one neighbour:
/// degree 0 holds the neighbour's pixel), class bit 14.
fn spare_free_stat(track: &Track, k: usize, usable: &[bool], params: &Params) -> Stat {
    let (nb, class) = usable_neighbours(track, k, usable, params);
    if nb.is_empty() {
        return None;
    }
    let deg = (nb.len() - 1).min(params.degree);
    let class = (1 << 14) | (class & 0x1ff) | ((deg as u16) << 9);
    stat(track, k, &nb, deg).map(|z| (z, class))
}

/// The later passes: plain least squares over the accepted neighbours.
fn plain_stat(track: &Track, k: usize, accepted: &[bool], params: &Params) -> Stat {
    let (nb, class) = usable_neighbours(track, k, accepted, params);
    let (d, class) = fit_degree(nb.len(), class, params.degree, 1)?;
    stat(track, k, &nb, d).map(|z| (z, class))
}

/// The degree a window of `n` neighbours of class `class` is fitted with, and the class with
/// that degree in it (bits 9-11 of an end class), or None when it cannot be judged. A
/// symmetric window (class 0) takes d; an extrapolation takes d + 1 when there are d + 3
/// neighbours (its bias is odd-order, which a symmetric window cancels), else the highest
/// degree ≥ 1 the neighbours leave one spare sighting for (a short track or one thinned by
/// rejections, judged more loosely by its class's scale than not at all). A robust fit
/// (`spare` = 2) leaves two: with one spare, a gross error among the neighbours and the
/// sighting itself cannot be told apart.
fn fit_degree(n: usize, class: u16, d: usize, spare: usize) -> Option<(usize, u16)> {
    if class == 0 && n > d + spare {
        return Some((d, 0));
    }
    let top = if class == 0 { d } else { d + 1 };
    let deg = (1..=top).rev().find(|deg| n > deg + spare)?;
    let class = if class == 0 { 1 << 15 } else { class };
    Some((deg, class | ((deg + 2 - d.min(deg + 1)) as u16) << 9))
}

/// The interpolating polynomial through the points `subset` of `(ts, xs)`, at `t`.
fn lagrange(subset: &[usize], ts: &[f64], xs: &[[f64; 2]], t: f64) -> [f64; 2] {
    let mut out = [0.0; 2];
    for &i in subset {
        let mut l = 1.0;
        for &j in subset {
            if i != j {
                l *= (t - ts[j]) / (ts[i] - ts[j]);
            }
        }
        out[0] += l * xs[i][0];
        out[1] += l * xs[i][1];
    }
    out
}

/// Calls `f` with every r-subset of 0..n in lexicographic order.
fn for_each_subset(n: usize, r: usize, f: &mut dyn FnMut(&[usize])) {
    if r > n {
        return;
    }
    let mut idx: Vec<usize> = (0..r).collect();
    loop {
        f(&idx);
        let mut i = r;
        loop {
            if i == 0 {
                return;
            }
            i -= 1;
            if idx[i] != i + n - r {
                break;
            }
            if i == 0 {
                return;
            }
        }
        idx[i] += 1;
        for j in i + 1..r {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_are_all_enumerated_once() {
        let mut seen = Vec::new();
        for_each_subset(5, 3, &mut |s| seen.push(s.to_vec()));
        assert_eq!(seen.len(), 10);
        assert_eq!(seen[0], vec![0, 1, 2]);
        assert_eq!(seen[9], vec![2, 3, 4]);
        let mut one = 0;
        for_each_subset(3, 3, &mut |_| one += 1);
        assert_eq!(one, 1);
    }

    #[test]
    fn neighbours_take_w_each_side_and_fill_at_the_ends() {
        let nb = |k, n, usable: &dyn Fn(usize) -> bool| {
            let frames: Vec<usize> = (0..n).collect();
            neighbours(&frames, k, 2, 2, usable)
        };
        assert_eq!(nb(5, 20, &|_| true), (vec![3, 4, 6, 7], 0));
        assert_eq!(nb(0, 20, &|_| true), (vec![1, 2, 3, 4], 1 + 4));
        assert_eq!(nb(19, 20, &|_| true), (vec![15, 16, 17, 18], 1 + 64));
        assert_eq!(nb(1, 20, &|_| true), (vec![0, 2, 3, 4], 1 + 16 + 3));
        assert_eq!(nb(5, 20, &|j| j != 4), (vec![2, 3, 6, 7], 1 + 32 + 2));
        assert_eq!(nb(1, 3, &|_| true), (vec![0, 2], 1 + 16 + 1));
        // Two each side and more on one: the window stays symmetric.
        assert_eq!(nb(2, 20, &|_| true), (vec![0, 1, 3, 4], 0));
        // A rejected neighbour is not replaced by a farther one beyond w frames.
        assert_eq!(nb(5, 20, &|j| j != 4 && j != 3), (vec![1, 2, 6, 7], 35));
        // A gap is not bridged.
        let frames = [0, 1, 2, 3, 40, 41, 42, 43];
        assert_eq!(
            neighbours(&frames, 3, 2, 2, |_| true),
            (vec![0, 1, 2], 1 + 48)
        );
    }

    #[test]
    fn a_quadratic_path_is_predicted_exactly_and_the_variance_factor_is_right() {
        let ts = [-2.0, -1.0, 1.0, 2.0];
        let xs: Vec<[f64; 2]> = ts.iter().map(|t| [3.0 + t * t, 1.0 - 2.0 * t]).collect();
        let (x, v) = predict(&ts, &xs, 2).unwrap();
        assert!((x[0] - 3.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
        // Symmetric quadratic fit: the intercept's variance factor, by hand from TᵀT.
        // Σ1 = 4, Σt² = 10, Σt⁴ = 34 (scaled by 2: t/2 → Σ = 4, 2.5, 2.125).
        let (a, b, c) = (4.0, 2.5, 2.125);
        let inv00 = c / (a * c - b * b);
        assert!((v - (1.0 + inv00)).abs() < 1e-12, "{v}");
    }
}
