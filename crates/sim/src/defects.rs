//! Tracker defects (issue 21): slides onto a neighbouring feature, random-walk drift and
//! re-detection under a new track id, applied to the simulated tracks after the noise and the
//! gross outliers. Every draw comes from their own ChaCha8 stream ([`DEFECT_STREAM`]), so the
//! scene without defects is the same as before they existed. The rules are in
//! docs/method/sim.md, "Tracker defects".

use crate::Params;
use asfm_types::{FrameIdx, PointIdx, Slide};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The ChaCha8 stream of the tracker defects (after every frame's stream and the pose
/// errors' stream).
pub const DEFECT_STREAM: u64 = u64::MAX - 2;

/// The fewest sightings a slid track keeps on each side of its switch: before it (its own)
/// and from it on (the followed feature's).
pub const MIN_SIDE: usize = 3;

/// The tracks of the scene as the defects see them: frame-major F × P arrays.
pub(crate) struct Tracks {
    pub frames: usize,
    pub points: usize,
    pub uv: Vec<[f64; 2]>,
    pub visible: Vec<bool>,
    /// Whether a sighting is a gross outlier.
    pub outlier: Vec<bool>,
}

/// What the defects did, for the truth.
#[derive(Debug, Default)]
pub(crate) struct Record {
    /// The slid tracks, sorted by track.
    pub slides: Vec<Slide>,
    /// The drifting tracks, sorted.
    pub drifting: Vec<PointIdx>,
    /// (new column, original point), sorted by new column.
    pub redetected: Vec<(PointIdx, PointIdx)>,
    /// The model point of every column (the identity for the first P).
    pub origin: Vec<PointIdx>,
}

/// Whether any defect is on.
pub(crate) fn any(params: &Params) -> bool {
    params.slide_fraction > 0.0 || params.drift_fraction > 0.0 || params.redetect
}

/// A uniformly random permutation of `items` (Fisher-Yates).
fn shuffled(mut items: Vec<usize>, rng: &mut ChaCha8Rng) -> Vec<usize> {
    for i in (1..items.len()).rev() {
        let j = rng.random_range(0..=i);
        items.swap(i, j);
    }
    items
}

/// How many of `n` tracks a share `fraction` is (rounded to the nearest).
fn share(fraction: f64, n: usize) -> usize {
    ((fraction * n as f64).round() as usize).min(n)
}

/// Applies the defects of `params` to `t`; `clean` holds the noiseless pixel of every visible
/// (frame, point) of the scene (frame-major, same layout as `t`).
pub(crate) fn apply(params: &Params, t: &mut Tracks, clean: &[[f64; 2]]) -> Record {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    rng.set_stream(DEFECT_STREAM);
    let mut record = Record::default();
    if params.slide_fraction > 0.0 {
        record.slides = slide(params, t, clean, &mut rng);
    }
    if params.drift_fraction > 0.0 {
        record.drifting = drift(params, t, &mut rng);
    }
    record.origin = (0..t.points).collect();
    if params.redetect {
        redetect(t, &mut record);
    }
    record
}

fn seen_points(t: &Tracks) -> Vec<usize> {
    (0..t.points)
        .filter(|&p| (0..t.frames).any(|f| t.visible[f * t.points + p]))
        .collect()
}

/// The slides: each chosen track keeps its sightings before a switch frame `s` (drawn
/// uniformly among the valid ones) and from `s` on shows the image-nearest other feature
/// visible in `s`, offset kept, while that feature stays visible; then it ends.
fn slide(params: &Params, t: &mut Tracks, clean: &[[f64; 2]], rng: &mut ChaCha8Rng) -> Vec<Slide> {
    let np = t.points;
    let vis0 = t.visible.clone();
    let seen = seen_points(t);
    let target = share(params.slide_fraction, seen.len());
    let mut slides = Vec::with_capacity(target);
    for p in shuffled(seen, rng) {
        if slides.len() == target {
            break;
        }
        let own: Vec<FrameIdx> = (0..t.frames).filter(|&f| vis0[f * np + p]).collect();
        // Valid switches: at least MIN_SIDE own sightings before, and a nearest other feature
        // visible for at least MIN_SIDE consecutive frames from the switch on.
        let mut valid: Vec<(FrameIdx, PointIdx)> = Vec::new();
        for &s in own.iter().skip(MIN_SIDE) {
            let at = clean[s * np + p];
            let nearest = (0..np)
                .filter(|&q| q != p && vis0[s * np + q])
                .map(|q| {
                    let c = clean[s * np + q];
                    ((c[0] - at[0]).powi(2) + (c[1] - at[1]).powi(2), q)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let Some((_, q)) = nearest else { continue };
            let run = (s..t.frames).take_while(|&f| vis0[f * np + q]).count();
            if run >= MIN_SIDE {
                valid.push((s, q));
            }
        }
        if valid.is_empty() {
            continue;
        }
        let (s, q) = valid[rng.random_range(0..valid.len())];
        let offset = [
            clean[s * np + p][0] - clean[s * np + q][0],
            clean[s * np + p][1] - clean[s * np + q][1],
        ];
        let mut following = true;
        for f in s..t.frames {
            let i = f * np + p;
            following = following && vis0[f * np + q];
            t.outlier[i] = false;
            if following {
                let du: f64 = rng.sample(StandardNormal);
                let dv: f64 = rng.sample(StandardNormal);
                let c = clean[f * np + q];
                t.uv[i] = [
                    c[0] + offset[0] + params.noise_px * du,
                    c[1] + offset[1] + params.noise_px * dv,
                ];
                t.visible[i] = true;
            } else {
                t.uv[i] = [0.0, 0.0];
                t.visible[i] = false;
            }
        }
        slides.push(Slide {
            point: p,
            frame: s,
            followed: q,
        });
    }
    slides.sort_by_key(|s| s.point);
    slides
}

/// The drift: each chosen track's sightings (but its gross outliers) move by a Gaussian random
/// walk that starts at zero in its first sighting and takes a step of standard deviation
/// `drift_px` per coordinate in every later frame (seen or not).
fn drift(params: &Params, t: &mut Tracks, rng: &mut ChaCha8Rng) -> Vec<PointIdx> {
    let np = t.points;
    let seen = seen_points(t);
    let target = share(params.drift_fraction, seen.len());
    let mut chosen: Vec<PointIdx> = shuffled(seen, rng).into_iter().take(target).collect();
    chosen.sort_unstable();
    for &p in &chosen {
        let Some(first) = (0..t.frames).find(|&f| t.visible[f * np + p]) else {
            continue;
        };
        let mut walk = [0.0, 0.0];
        for f in first..t.frames {
            if f > first {
                let du: f64 = rng.sample(StandardNormal);
                let dv: f64 = rng.sample(StandardNormal);
                walk[0] += params.drift_px * du;
                walk[1] += params.drift_px * dv;
            }
            let i = f * np + p;
            if t.visible[i] && !t.outlier[i] {
                t.uv[i][0] += walk[0];
                t.uv[i][1] += walk[1];
            }
        }
    }
    chosen
}

/// The re-detection: every visibility run of a track after its first (a gap of at least one
/// frame before it) becomes a new column, appended in the order (track, run).
fn redetect(t: &mut Tracks, record: &mut Record) {
    let (nf, np) = (t.frames, t.points);
    // (original column, first frame, end frame) of every run after the first.
    let mut pieces: Vec<(PointIdx, FrameIdx, FrameIdx)> = Vec::new();
    for p in 0..np {
        let mut runs = 0;
        let mut f = 0;
        while f < nf {
            if !t.visible[f * np + p] {
                f += 1;
                continue;
            }
            let start = f;
            while f < nf && t.visible[f * np + p] {
                f += 1;
            }
            if runs > 0 {
                pieces.push((p, start, f));
            }
            runs += 1;
        }
    }
    if pieces.is_empty() {
        return;
    }
    let cols = np + pieces.len();
    let mut uv = vec![[0.0, 0.0]; nf * cols];
    let mut visible = vec![false; nf * cols];
    let mut outlier = vec![false; nf * cols];
    for f in 0..nf {
        for p in 0..np {
            uv[f * cols + p] = t.uv[f * np + p];
            visible[f * cols + p] = t.visible[f * np + p];
            outlier[f * cols + p] = t.outlier[f * np + p];
        }
    }
    for (k, &(p, start, end)) in pieces.iter().enumerate() {
        let c = np + k;
        for f in start..end {
            let (from, to) = (f * cols + p, f * cols + c);
            uv[to] = uv[from];
            visible[to] = true;
            outlier[to] = outlier[from];
            uv[from] = [0.0, 0.0];
            visible[from] = false;
            outlier[from] = false;
        }
        record.redetected.push((c, p));
        record.origin.push(p);
        for s in record.slides.iter_mut() {
            if s.point == p && (start..end).contains(&s.frame) {
                s.point = c;
            }
        }
    }
    record.slides.sort_by_key(|s| s.point);
    t.points = cols;
    t.uv = uv;
    t.visible = visible;
    t.outlier = outlier;
}
