//! The neighbour check: does a point that passed the stationarity tests move with the fixed
//! points or with the moving points around it?
//!
//! A point on a part that turns about an axis can trace, over the short stretch in which it
//! is seen, image positions that a fixed point elsewhere on its rays would also give: no test
//! on its own track can tell them apart (on the default NMC, arm points that travel 5-8 px
//! pass every per-track test with a static location 0.1 units off). Its neighbours can: two
//! nearby points of one rigid part keep an almost constant image offset, while a fixed point
//! and a moving one drift apart by the motion. So every candidate takes its k nearest image
//! neighbours (mean image distance over at least m common frames), keeps those whose offset
//! `x_p − x_q` changes by less than τ RMS over the common frames (they move rigidly with it),
//! and becomes moving when most of those are moving; the passes repeat until nothing changes.
//! Only neighbours sharing at least `neighbour_min_common_frames` (default 20) frames count:
//! over a few common frames a fixed point and a moving one barely drift apart, and with 5 the
//! check turned 2-6 % of the fly-by's main body moving (seeds 2-5).
//! Such a patch is often a whole stretch of a part (all its points mimic fixed points
//! together), which the repetition takes in from the edge where it touches the rest of its
//! part. Measured gains and what is left: docs/method/rayspace.md.

use asfm_types::TrajectoryMatrix;

/// The tracks by point: every point's pixels over its visible span `[first, last]` (frame
/// order; `None` where unseen), so that a pair only walks the frames both spans cover.
struct Columns {
    first: Vec<usize>,
    pixels: Vec<Vec<Option<[f64; 2]>>>,
    /// The pixel bounding box `[u_min, v_min, u_max, v_max]` of every track.
    boxes: Vec<[f64; 4]>,
}

impl Columns {
    fn new(tracks: &TrajectoryMatrix) -> Self {
        let (mut first, mut pixels) = (Vec::new(), Vec::new());
        for p in 0..tracks.points() {
            let seen: Vec<Option<[f64; 2]>> =
                (0..tracks.frames()).map(|f| tracks.get(f, p)).collect();
            let start = seen.iter().position(Option::is_some).unwrap_or(seen.len());
            let end = seen
                .iter()
                .rposition(Option::is_some)
                .map_or(start, |e| e + 1);
            first.push(start);
            pixels.push(seen[start..end].to_vec());
        }
        let boxes = pixels
            .iter()
            .map(|column| {
                column.iter().flatten().fold(
                    [
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ],
                    |b, uv| {
                        [
                            b[0].min(uv[0]),
                            b[1].min(uv[1]),
                            b[2].max(uv[0]),
                            b[3].max(uv[1]),
                        ]
                    },
                )
            })
            .collect();
        Self {
            first,
            pixels,
            boxes,
        }
    }

    /// The mean image distance between points p and q over their common frames and the RMS
    /// change of their image offset (pixels) and the number of common frames, `None` with
    /// fewer than `min_common` common frames.
    /// Gives up (`None`) as soon as the mean distance is sure to exceed `bound`.
    fn offset_stats(
        &self,
        p: usize,
        q: usize,
        min_common: usize,
        bound: f64,
    ) -> Option<(f64, f64, usize)> {
        let start = self.first[p].max(self.first[q]);
        let end = (self.first[p] + self.pixels[p].len()).min(self.first[q] + self.pixels[q].len());
        let min_common = min_common.max(2);
        if end < start + min_common {
            return None;
        }
        // Both points stay in their boxes: the distance of the boxes bounds every frame's.
        let (bp, bq) = (&self.boxes[p], &self.boxes[q]);
        let gap_u = (bp[0] - bq[2]).max(bq[0] - bp[2]).max(0.0);
        let gap_v = (bp[1] - bq[3]).max(bq[1] - bp[3]).max(0.0);
        if gap_u * gap_u + gap_v * gap_v > bound * bound {
            return None;
        }
        let (cp, cq) = (&self.pixels[p], &self.pixels[q]);
        let (mut n, mut sum, mut sum_sq, mut distance) = (0usize, [0.0, 0.0], 0.0, 0.0);
        // The mean over at most `end − start` frames is at least distance / (end − start).
        let give_up = bound * (end - start) as f64;
        for f in start..end {
            if let (Some(a), Some(b)) = (cp[f - self.first[p]], cq[f - self.first[q]]) {
                let o = [a[0] - b[0], a[1] - b[1]];
                let o_sq = o[0] * o[0] + o[1] * o[1];
                n += 1;
                sum = [sum[0] + o[0], sum[1] + o[1]];
                sum_sq += o_sq;
                distance += o_sq.sqrt();
                if distance > give_up {
                    return None;
                }
            }
        }
        if n < min_common {
            return None;
        }
        let count = n;
        let n = n as f64;
        let mean = [sum[0] / n, sum[1] / n];
        let variance = (sum_sq / n - mean[0] * mean[0] - mean[1] * mean[1]).max(0.0);
        Some((distance / n, variance.sqrt(), count))
    }
}

/// Per frame, a uniform grid over the image positions of the points seen in it (CSR layout:
/// the points of cell c of frame f are `members[f][start[f][c] .. start[f][c + 1]]`), so that
/// the points within a radius of a pixel are found without walking every point.
struct FrameGrids {
    /// Per frame: the grid's lower corner, cell size and cells per axis.
    layout: Vec<GridLayout>,
    start: Vec<Vec<u32>>,
    /// The points of every cell with their pixels (kept here, so that a query reads memory in
    /// order).
    members: Vec<Vec<(u32, [f64; 2])>>,
}

#[derive(Clone, Copy)]
struct GridLayout {
    origin: [f64; 2],
    cell: f64,
    cells: [usize; 2],
}

impl GridLayout {
    /// The cell of a pixel, clamped to the grid.
    fn cell_of(&self, uv: [f64; 2]) -> [usize; 2] {
        let at = |k: usize| {
            let c = ((uv[k] - self.origin[k]) / self.cell).floor();
            if c.is_finite() && c > 0.0 {
                (c as usize).min(self.cells[k] - 1)
            } else {
                0
            }
        };
        [at(0), at(1)]
    }
}

/// The neighbour search first tries this many × k points nearest to p in one frame.
const SEEDS_PER_NEIGHBOUR: usize = 4;

/// Aim of the grid: about this many points per cell on average.
const POINTS_PER_CELL: f64 = 4.0;
/// At most this many cells per axis.
const MAX_CELLS_PER_AXIS: usize = 256;

impl FrameGrids {
    fn new(tracks: &TrajectoryMatrix) -> Self {
        let (mut layout, mut start, mut members) = (Vec::new(), Vec::new(), Vec::new());
        for f in 0..tracks.frames() {
            let seen: Vec<(u32, [f64; 2])> = (0..tracks.points())
                .filter_map(|p| tracks.get(f, p).map(|uv| (p as u32, uv)))
                .collect();
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for (_, uv) in &seen {
                for k in 0..2 {
                    lo[k] = lo[k].min(uv[k]);
                    hi[k] = hi[k].max(uv[k]);
                }
            }
            let grid = if seen.is_empty() {
                GridLayout {
                    origin: [0.0; 2],
                    cell: 1.0,
                    cells: [1, 1],
                }
            } else {
                let extent = [(hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9)];
                let cell = (extent[0] * extent[1] * POINTS_PER_CELL / seen.len() as f64)
                    .sqrt()
                    .max(extent[0].max(extent[1]) / MAX_CELLS_PER_AXIS as f64);
                let cells = [
                    ((extent[0] / cell).floor() as usize + 1).min(MAX_CELLS_PER_AXIS),
                    ((extent[1] / cell).floor() as usize + 1).min(MAX_CELLS_PER_AXIS),
                ];
                GridLayout {
                    origin: lo,
                    cell,
                    cells,
                }
            };
            let index = |uv: [f64; 2]| {
                let c = grid.cell_of(uv);
                c[1] * grid.cells[0] + c[0]
            };
            let mut count = vec![0u32; grid.cells[0] * grid.cells[1] + 1];
            for (_, uv) in &seen {
                count[index(*uv) + 1] += 1;
            }
            for c in 1..count.len() {
                count[c] += count[c - 1];
            }
            let mut fill = count.clone();
            let mut list = vec![(0u32, [0.0; 2]); seen.len()];
            for &(p, uv) in &seen {
                let c = index(uv);
                list[fill[c] as usize] = (p, uv);
                fill[c] += 1;
            }
            layout.push(grid);
            start.push(count);
            members.push(list);
        }
        Self {
            layout,
            start,
            members,
        }
    }

    /// Calls `visit(q, uv_q)` for every point q seen in frame `f` in a cell that meets the
    /// square of half-side `radius` about `uv` (a superset of the points within `radius`).
    fn near(&self, f: usize, uv: [f64; 2], radius: f64, mut visit: impl FnMut(usize, [f64; 2])) {
        let grid = &self.layout[f];
        let lo = grid.cell_of([uv[0] - radius, uv[1] - radius]);
        let hi = grid.cell_of([uv[0] + radius, uv[1] + radius]);
        for cy in lo[1]..=hi[1] {
            let row = cy * grid.cells[0];
            let (a, b) = (
                self.start[f][row + lo[0]] as usize,
                self.start[f][row + hi[0] + 1] as usize,
            );
            for &(q, uv_q) in &self.members[f][a..b] {
                visit(q as usize, uv_q);
            }
        }
    }

    /// How many cells a query of `radius` in frame f covers.
    fn cells_within(&self, f: usize, radius: f64) -> f64 {
        let side = (2.0 * radius / self.layout[f].cell).ceil() + 1.0;
        side * side
    }
}

/// A candidate turns moving only with at least this many co-moving moving neighbours: one
/// alone (a slowly moving point next to a hinge) flipped 0.6 % of the NMC's main body.
const MIN_MOVING_NEIGHBOURS: usize = 2;

/// The `k` points of `among` nearest to `p` (by mean image distance over at least
/// `min_common` common frames), the RMS change of their offset to `p` (pixels) and their
/// number of common frames.
fn nearest(
    columns: &Columns,
    grids: &FrameGrids,
    p: usize,
    among: &[bool],
    k: usize,
    min_common: usize,
) -> Vec<(usize, f64, usize)> {
    // The k best so far by (distance, index), kept sorted; a pair that is sure to be farther
    // than the k-th is dropped early, which changes nothing in the result.
    // Seeds: the points near p in the middle frame of its span (from that frame's grid), which
    // make the bound B (the k-th best mean distance) tight early. Every point whose mean
    // distance over the common frames is at most B is within B of p in at least one common
    // frame (a mean is at least its smallest term), so the union over p's frames of the grid
    // cells within B holds all the k nearest; when that union would cost more cells than
    // there are points, every point is tried instead. Either way the result is the exact k
    // nearest by (distance, index).
    let points = columns.first.len();
    let column = &columns.pixels[p];
    let first = columns.first[p];
    // No point shares more frames with p than p is seen in.
    if column.iter().flatten().count() < min_common.max(2) {
        return Vec::new();
    }
    let mut best: Vec<(f64, usize, (f64, usize))> = Vec::with_capacity(k + 1);
    let mut tried = vec![false; points];
    let mut attempt = |q: usize, best: &mut Vec<(f64, usize, (f64, usize))>| {
        if q == p || tried[q] || !among.get(q).copied().unwrap_or(false) {
            return;
        }
        tried[q] = true;
        let bound = if best.len() == k {
            best[k - 1].0
        } else {
            f64::INFINITY
        };
        let Some((distance, change, common)) = columns.offset_stats(p, q, min_common, bound) else {
            return;
        };
        let at = best.partition_point(|b| (b.0, b.1) < (distance, q));
        if at < k {
            best.insert(at, (distance, q, (change, common)));
            best.truncate(k);
        }
    };
    let middle = column.len() / 2;
    let seen_at_middle = (0..column.len())
        .map(|i| {
            // middle, middle + 1, middle − 1, middle + 2, …
            let step = i.div_ceil(2);
            if i % 2 == 1 {
                middle + step
            } else {
                middle.wrapping_sub(step)
            }
        })
        .filter(|&i| i < column.len())
        .find_map(|i| column[i].map(|uv| (first + i, uv)));
    if let Some((f, uv)) = seen_at_middle {
        let mut radius = grids.layout[f].cell;
        let mut seeds: Vec<(f64, usize)> = Vec::new();
        for _ in 0..8 {
            seeds.clear();
            grids.near(f, uv, radius, |q, b| {
                seeds.push(((uv[0] - b[0]).powi(2) + (uv[1] - b[1]).powi(2), q));
            });
            if seeds.len() > SEEDS_PER_NEIGHBOUR * k {
                break;
            }
            radius *= 2.0;
        }
        seeds.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        for &(_, q) in seeds.iter().take(SEEDS_PER_NEIGHBOUR * k + 1) {
            attempt(q, &mut best);
        }
    }
    let bound = if best.len() == k {
        best[k - 1].0
    } else {
        f64::INFINITY
    };
    let cost: f64 = if bound.is_finite() {
        column
            .iter()
            .enumerate()
            .filter(|(_, uv)| uv.is_some())
            .map(|(i, _)| grids.cells_within(first + i, bound))
            .sum()
    } else {
        f64::INFINITY
    };
    if cost < points as f64 {
        let mut near: Vec<usize> = Vec::new();
        let mut listed = vec![false; points];
        // Squared, with a margin against rounding (a superset is harmless).
        let reach_sq = bound * bound * (1.0 + 1e-9);
        for (i, uv) in column.iter().enumerate() {
            let Some(uv) = *uv else { continue };
            let f = first + i;
            grids.near(f, uv, bound, |q, b| {
                if !listed[q] && (uv[0] - b[0]).powi(2) + (uv[1] - b[1]).powi(2) <= reach_sq {
                    listed[q] = true;
                    near.push(q);
                }
            });
        }
        for q in near {
            attempt(q, &mut best);
        }
    } else {
        for q in 0..points {
            attempt(q, &mut best);
        }
    }
    best.into_iter()
        .map(|(_, q, (change, common))| (q, change, common))
        .collect()
}

/// When a neighbour moves rigidly with a point in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Comoving {
    /// The RMS change of their image offset `x_p − x_q` over the common frames is below this,
    /// pixels (stage versions 2-3: 3σ).
    RmsBelowPx(f64),
    /// Their offset is constant up to the noise: with n common frames and σ the pixel noise
    /// per coordinate, `Σ_f ‖o_f − ō‖² / (2σ²) < χ²_{1−α}(2(n − 1))` (the offset of two
    /// points with independent noise has variance 2σ² per coordinate; its mean takes 2 of
    /// the 2n degrees of freedom), z the one-sided normal quantile of α.
    Chi2 {
        /// σ, pixels.
        noise_px: f64,
        /// z of the quantile.
        z: f64,
    },
}

impl Comoving {
    /// Whether an RMS offset change `rms_px` over `common` frames counts as co-moving.
    pub fn holds(&self, rms_px: f64, common: usize) -> bool {
        match *self {
            Comoving::RmsBelowPx(tau) => rms_px < tau,
            Comoving::Chi2 { noise_px, z } => {
                let dof = 2.0 * (common.max(2) - 1) as f64;
                common as f64 * rms_px * rms_px / (2.0 * noise_px * noise_px)
                    < crate::chi2_quantile(dof, z)
            }
        }
    }
}

/// The co-moving neighbours of every point flagged in `stationary` (empty lists for the
/// others): of its `k` nearest image neighbours among the points flagged in `among`, those
/// that move rigidly with it by `comoving`.
pub fn comoving_neighbours(
    tracks: &TrajectoryMatrix,
    stationary: &[bool],
    among: &[bool],
    k: usize,
    min_common: usize,
    comoving: Comoving,
) -> Vec<Vec<usize>> {
    use rayon::prelude::*;
    let columns = Columns::new(tracks);
    let grids = FrameGrids::new(tracks);
    (0..stationary.len())
        .into_par_iter()
        .map(|p| {
            if !stationary[p] {
                return Vec::new();
            }
            nearest(&columns, &grids, p, among, k, min_common)
                .into_iter()
                .filter(|&(_, change, common)| comoving.holds(change, common))
                .map(|(q, _, _)| q)
                .collect()
        })
        .collect()
}

/// Which of the points flagged in `stationary` move with moving points: label propagation
/// over the "moves rigidly with" relation given by `neighbours` (from
/// [`comoving_neighbours`]). A candidate most of whose co-moving neighbours (and at least two)
/// are flagged moving becomes moving, and the passes repeat until nothing changes, so a patch
/// of a part that mimics a fixed point as a whole is taken in from its edges, where it touches
/// the rest of its part. Returns the final flag per point (true = moves).
pub fn moves_with_neighbours(stationary: &[bool], neighbours: &[Vec<usize>]) -> Vec<bool> {
    let mut fixed = stationary.to_vec();
    for _pass in 0..stationary.len() {
        let flips: Vec<usize> = (0..fixed.len())
            .filter(|&p| fixed[p])
            .filter(|&p| {
                let moving = neighbours[p].iter().filter(|&&q| !fixed[q]).count();
                2 * moving > neighbours[p].len() && moving >= MIN_MOVING_NEIGHBOURS
            })
            .collect();
        if flips.is_empty() {
            break;
        }
        for p in flips {
            fixed[p] = false;
        }
    }
    stationary
        .iter()
        .zip(&fixed)
        .map(|(&was, &is)| was && !is)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pair tried, no pruning: the definition the search must reproduce.
    fn nearest_by_brute_force(
        columns: &Columns,
        p: usize,
        k: usize,
        min_common: usize,
    ) -> Vec<(usize, f64, usize)> {
        let mut all: Vec<(f64, usize, (f64, usize))> = (0..columns.first.len())
            .filter(|&q| q != p)
            .filter_map(|q| {
                let (d, change, common) = columns.offset_stats(p, q, min_common, f64::INFINITY)?;
                Some((d, q, (change, common)))
            })
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        all.truncate(k);
        all.into_iter().map(|(_, q, (c, n))| (q, c, n)).collect()
    }

    #[test]
    fn the_chi2_comoving_test_asks_more_of_long_common_stretches() {
        let test = Comoving::Chi2 {
            noise_px: 0.5,
            z: 3.09,
        };
        // Two fixed points with independent noise: an RMS offset change of about 2σ = 1 px.
        for n in [20, 50, 100] {
            assert!(test.holds(1.0, n), "{n} frames");
        }
        // 2.5σ is within the noise over 20 frames, not over 100; the fixed 3σ takes both.
        assert!(test.holds(1.25, 20) && !test.holds(1.25, 100));
        assert!(Comoving::RmsBelowPx(1.5).holds(1.25, 100));
    }

    #[test]
    fn the_grid_search_finds_exactly_the_k_nearest() {
        for (route, min_common) in [(asfm_sim::Route::Nmc, 10), (asfm_sim::Route::Flyby, 5)] {
            let sim = asfm_sim::Params {
                route,
                points: 500,
                frames: 50,
                ..asfm_sim::Params::default()
            };
            let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress)
                .expect("sim runs");
            let tracks = &scene.observations.tracks;
            let columns = Columns::new(tracks);
            let grids = FrameGrids::new(tracks);
            let everyone = vec![true; tracks.points()];
            let mut found = 0;
            for p in 0..tracks.points() {
                let fast = nearest(&columns, &grids, p, &everyone, 8, min_common);
                let slow = nearest_by_brute_force(&columns, p, 8, min_common);
                assert_eq!(fast, slow, "point {p}, {route:?}");
                found += fast.len();
            }
            eprintln!("{route:?}: {found} neighbours");
            assert!(
                found > 2 * tracks.points(),
                "{route:?}: only {found} neighbours"
            );
        }
    }
}
