//! Workspace coverage (seed 001 eqs. 27-29).
//!
//! The space around the satellite is an m × m × m grid of cell centres. Every part is swept
//! through the ranges of the joints on its path from the root (its ancestors' joints and its
//! own; nothing else moves it), each range in Y equal steps. For every pair of neighbouring
//! configurations (they differ by one step of one joint) the convex hull of the part's points
//! in both is taken (parry3d-f64's quickhull) and the grid points inside it are covered. The
//! hull is turned into its face planes once and points are tested as `n·p ≤ d` inside the
//! hull's bounding box only (CRATES.md: several times faster than parry's point query).
//!
//! Our reading of the seed where it is brief: "each joint moved through its range at Y
//! increments" is taken as the full product of the ancestors' steps (the reachable set, not
//! one lock-step sweep); "the current increment and the previous" as every pair of neighbours
//! in that product, so a deep part leaves no gaps between the steps of an outer joint. The
//! grid is fixed by the **truth's** swept volume (padded), so that every run on the same scene
//! is scored on the same grid; recovered coverage outside it is not counted (a note says how
//! much of the recovered sweep fell outside). Truth and model are swept per effective part
//! alike, so a non-convex part's hull overstates its volume on both sides equally.

use asfm_types::geom::{Iso3, P3, Rot3, V3};
use asfm_types::{ArticulatedModel, GroundTruth, JointKind};
use nalgebra::{Translation3, Unit};
use parry3d_f64::math::Vector3 as PVec;
use parry3d_f64::transformation::try_convex_hull;
use rayon::prelude::*;

/// An m × m × m grid of cell centres over the box `[lo, hi]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Lower corner.
    pub lo: P3,
    /// Upper corner.
    pub hi: P3,
    /// Cells per axis.
    pub m: usize,
}

impl Grid {
    /// Number of grid points M = m³.
    pub fn len(&self) -> usize {
        self.m * self.m * self.m
    }

    /// Whether the grid has no point.
    pub fn is_empty(&self) -> bool {
        self.m == 0
    }

    /// Cell size per axis.
    pub fn step(&self) -> V3 {
        (self.hi - self.lo) / self.m.max(1) as f64
    }

    /// The grid point of flat index `i = (ix m + iy) m + iz` (a cell centre).
    pub fn point(&self, i: usize) -> P3 {
        let m = self.m;
        let (ix, iy, iz) = (i / (m * m), (i / m) % m, i % m);
        let h = self.step();
        P3::new(
            self.lo.x + (ix as f64 + 0.5) * h.x,
            self.lo.y + (iy as f64 + 0.5) * h.y,
            self.lo.z + (iz as f64 + 0.5) * h.z,
        )
    }

    /// The index range (inclusive) of cell centres in `[a, b]` along axis `k`.
    fn range(&self, k: usize, a: f64, b: f64) -> Option<(usize, usize)> {
        let h = self.step()[k];
        if h <= 0.0 || self.m == 0 {
            return None;
        }
        let first = ((a - self.lo[k]) / h - 0.5).ceil().max(0.0);
        let last = ((b - self.lo[k]) / h - 0.5)
            .floor()
            .min(self.m as f64 - 1.0);
        (first <= last).then_some((first as usize, last as usize))
    }
}

/// A convex hull as the intersection of its face half-spaces `n·p ≤ d`, with its bounding box.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    planes: Vec<(V3, f64)>,
    /// Bounding box lower corner.
    pub lo: P3,
    /// Bounding box upper corner.
    pub hi: P3,
    /// The hull's vertices.
    pub vertices: Vec<P3>,
}

impl Hull {
    /// The convex hull of `points`; `None` for fewer than 4 points or a flat set (it has no
    /// volume and covers nothing).
    pub fn new(points: &[P3]) -> Option<Hull> {
        if points.len() < 4
            || points
                .iter()
                .any(|p| !p.coords.iter().all(|x| x.is_finite()))
        {
            return None;
        }
        let pts: Vec<PVec> = points.iter().map(|p| PVec::new(p.x, p.y, p.z)).collect();
        let (verts, tris) = try_convex_hull(&pts).ok()?;
        let vertices: Vec<P3> = verts.iter().map(|v| P3::new(v.x, v.y, v.z)).collect();
        if vertices.len() < 4 {
            return None;
        }
        let centroid =
            P3::from(vertices.iter().map(|v| v.coords).sum::<V3>() / vertices.len() as f64);
        let (mut lo, mut hi) = (vertices[0], vertices[0]);
        for v in &vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        let scale = (hi - lo).norm().max(1e-12);
        let mut planes: Vec<(V3, f64)> = Vec::with_capacity(tris.len());
        for t in &tris {
            let [a, b, c] = t.map(|i| vertices.get(i as usize).copied());
            let (Some(a), Some(b), Some(c)) = (a, b, c) else {
                continue;
            };
            let n = (b - a).cross(&(c - a));
            let len = n.norm();
            if len <= 1e-12 * scale * scale {
                continue;
            }
            let mut n = n / len;
            let mut d = n.dot(&a.coords);
            if n.dot(&centroid.coords) > d {
                n = -n;
                d = -d;
            }
            if !planes
                .iter()
                .any(|(m, e)| m.dot(&n) > 1.0 - 1e-10 && (e - d).abs() < 1e-9 * scale)
            {
                planes.push((n, d));
            }
        }
        // A flat set: every plane has its opposite, the centroid lies on all of them.
        let thickness = planes
            .iter()
            .map(|(n, d)| d - n.dot(&centroid.coords))
            .fold(f64::INFINITY, f64::min);
        if planes.len() < 4 || thickness <= 1e-9 * scale {
            return None;
        }
        let eps = 1e-9 * scale;
        let planes = planes.into_iter().map(|(n, d)| (n, d + eps)).collect();
        Some(Hull {
            planes,
            lo,
            hi,
            vertices,
        })
    }

    /// Whether `p` lies inside or on the hull.
    #[inline]
    pub fn contains(&self, p: &P3) -> bool {
        self.planes.iter().all(|(n, d)| n.dot(&p.coords) <= *d)
    }

    /// Marks every grid point inside the hull in `covered` (length `grid.len()`). Per grid
    /// column (x, y) the planes cut z to one interval `[z_lo, z_hi]`, so each column costs one
    /// pass over the planes instead of one per grid point.
    pub fn cover(&self, grid: &Grid, covered: &mut [bool]) {
        let (Some(rx), Some(ry), Some(rz)) = (
            grid.range(0, self.lo.x, self.hi.x),
            grid.range(1, self.lo.y, self.hi.y),
            grid.range(2, self.lo.z, self.hi.z),
        ) else {
            return;
        };
        let m = grid.m;
        let h = grid.step();
        for ix in rx.0..=rx.1 {
            let x = grid.lo.x + (ix as f64 + 0.5) * h.x;
            'column: for iy in ry.0..=ry.1 {
                let y = grid.lo.y + (iy as f64 + 0.5) * h.y;
                let (mut z_lo, mut z_hi) = (f64::NEG_INFINITY, f64::INFINITY);
                for (n, d) in &self.planes {
                    let r = d - n.x * x - n.y * y;
                    if n.z > 1e-12 {
                        z_hi = z_hi.min(r / n.z);
                    } else if n.z < -1e-12 {
                        z_lo = z_lo.max(r / n.z);
                    } else if r < 0.0 {
                        continue 'column;
                    }
                }
                let Some((k0, k1)) = grid.range(2, z_lo, z_hi) else {
                    continue;
                };
                let base = (ix * m + iy) * m;
                for iz in k0.max(rz.0)..=k1.min(rz.1) {
                    covered[base + iz] = true;
                }
            }
        }
    }
}

/// The motion a joint allows a part relative to its parent, about (or along) a fixed axis in
/// the parent frame. The swept value `δ` is relative to the reference configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SweptJoint {
    /// Revolute (δ an angle, radians) or prismatic (δ a length).
    pub kind: JointKind,
    /// Unit axis in the parent frame.
    pub axis_in_parent: V3,
    /// A point on the axis in the parent frame.
    pub location_in_parent: P3,
    /// Lowest δ of the sweep.
    pub lo: f64,
    /// Highest δ of the sweep.
    pub hi: f64,
}

impl SweptJoint {
    /// `parent_from_parent'`: the joint's motion by δ in the parent frame.
    pub fn motion(&self, delta: f64) -> Iso3 {
        let axis = Unit::new_normalize(self.axis_in_parent);
        match self.kind {
            JointKind::Revolute => {
                let loc = self.location_in_parent.coords;
                Translation3::from(loc)
                    * Rot3::from_axis_angle(&axis, delta)
                    * Translation3::from(-loc)
            }
            JointKind::Prismatic => Iso3::from_parts(
                Translation3::from(axis.into_inner() * delta),
                Rot3::identity(),
            ),
            JointKind::Rigid => Iso3::identity(),
        }
    }
}

/// One part of a mechanism to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweptPart {
    /// The part's hull vertices (or points) in its own frame.
    pub vertices_in_part: Vec<P3>,
    /// Parent part; `None` for the root and for parts fixed in w.
    pub parent: Option<usize>,
    /// The joint to the parent (`None`: rigidly attached, or fixed in w without a parent).
    pub joint: Option<SweptJoint>,
    /// `parent_from_part` in the reference configuration (δ = 0), or `w_from_part` when the
    /// part has no parent.
    pub reference: Iso3,
}

/// A tree of parts and joints to sweep: built from the truth or from a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Mechanism {
    /// The parts.
    pub parts: Vec<SweptPart>,
}

/// The rotation angle between two rotations, radians.
fn rot_gap(a: &Rot3, b: &Rot3) -> f64 {
    a.angle_to(b)
}

/// The hull vertices of a point set in its own frame (all points when no hull exists).
fn hull_vertices(points: &[P3]) -> Vec<P3> {
    Hull::new(points).map_or_else(|| points.to_vec(), |h| h.vertices)
}

/// Builds one joint's sweep from per-frame data: `rel(f)` is the observed `parent_from_child`,
/// `phi(f)` the joint value, `frames` the usable frames (the first is the reference). The sign
/// of δ is chosen so that rotating by +δ about the axis reproduces the observed motion.
fn swept_from_series(
    kind: JointKind,
    axis: V3,
    location: P3,
    frames: &[usize],
    rel: &dyn Fn(usize) -> Iso3,
    phi: &dyn Fn(usize) -> f64,
) -> Option<(SweptJoint, Iso3)> {
    let f0 = *frames.first()?;
    let axis = axis.try_normalize(1e-300)?;
    let phi0 = phi(f0);
    let ref_pose = rel(f0);
    let mut joint = SweptJoint {
        kind,
        axis_in_parent: axis,
        location_in_parent: location,
        lo: 0.0,
        hi: 0.0,
    };
    let far = frames
        .iter()
        .copied()
        .max_by(|&a, &b| (phi(a) - phi0).abs().total_cmp(&(phi(b) - phi0).abs()))?;
    let d = phi(far) - phi0;
    let actual = rel(far);
    let gap = |s: f64| {
        let pred = joint.motion(s * d) * ref_pose;
        rot_gap(&pred.rotation, &actual.rotation)
            + (pred.translation.vector - actual.translation.vector).norm()
    };
    let sign = if gap(-1.0) < gap(1.0) { -1.0 } else { 1.0 };
    let (lo, hi) = frames
        .iter()
        .map(|&f| sign * (phi(f) - phi0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    joint.lo = lo;
    joint.hi = hi;
    Some((joint, ref_pose))
}

impl Mechanism {
    /// The truth's effective parts and moving joints. `None` when the truth has no 3D.
    pub fn from_truth(truth: &GroundTruth) -> Option<Mechanism> {
        let shape = truth.points_in_part.as_ref()?;
        let poses = truth.w_from_part.as_ref()?;
        let first = poses.first()?;
        let frames: Vec<usize> = (0..poses.len()).collect();
        let mut members = vec![Vec::new(); truth.parts.len()];
        for (p, &t) in truth.point_part.iter().enumerate() {
            if let (Some(m), Some(x)) = (members.get_mut(t), shape.get(p)) {
                m.push(*x);
            }
        }
        let parts = truth
            .parts
            .iter()
            .enumerate()
            .map(|(t, part)| {
                let vertices_in_part = hull_vertices(&members[t]);
                let Some(parent) = part.parent.filter(|&q| q < truth.parts.len()) else {
                    return SweptPart {
                        vertices_in_part,
                        parent: None,
                        joint: None,
                        reference: first[t],
                    };
                };
                let rel = |f: usize| poses[f][parent].inverse() * poses[f][t];
                let swept = part.joint.and_then(|j| truth.joints.get(j)).and_then(|j| {
                    swept_from_series(
                        j.kind,
                        j.axis_in_parent,
                        j.location_in_parent,
                        &frames,
                        &rel,
                        &|f| j.angles.get(f).copied().unwrap_or(0.0),
                    )
                });
                match swept {
                    Some((joint, reference)) => SweptPart {
                        vertices_in_part,
                        parent: Some(parent),
                        joint: Some(joint),
                        reference,
                    },
                    None => SweptPart {
                        vertices_in_part,
                        parent: Some(parent),
                        joint: None,
                        reference: rel(0),
                    },
                }
            })
            .collect();
        Some(Mechanism { parts })
    }

    /// A recovered model's parts and joints; each joint swept over its observed angles.
    pub fn from_model(model: &ArticulatedModel) -> Option<Mechanism> {
        let poses = &model.w_from_part;
        let first = poses.first()?;
        let n = model.parts.len();
        let parts = model
            .parts
            .iter()
            .enumerate()
            .map(|(pi, part)| {
                let vertices_in_part = hull_vertices(&part.shape_in_part);
                let Some(parent) = part.parent.filter(|&q| q < n && q != pi) else {
                    return SweptPart {
                        vertices_in_part,
                        parent: None,
                        joint: None,
                        reference: first[pi],
                    };
                };
                let rel = |f: usize| poses[f][parent].inverse() * poses[f][pi];
                let joint = part
                    .joint
                    .and_then(|j| model.joints.get(j))
                    .filter(|j| j.child == pi)
                    .or_else(|| model.joints.iter().find(|j| j.child == pi));
                let swept = joint.and_then(|j| {
                    let mut frames: Vec<usize> = (0..poses.len())
                        .filter(|&f| j.observed.get(f).copied().unwrap_or(false))
                        .filter(|&f| j.angles.get(f).is_some_and(|a| a.is_finite()))
                        .collect();
                    if frames.is_empty() {
                        frames = (0..poses.len().min(j.angles.len())).collect();
                    }
                    swept_from_series(
                        j.kind,
                        j.axis_in_parent,
                        j.location_in_parent,
                        &frames,
                        &rel,
                        &|f| j.angles[f],
                    )
                });
                match swept {
                    Some((joint, reference)) => SweptPart {
                        vertices_in_part,
                        parent: Some(parent),
                        joint: Some(joint),
                        reference,
                    },
                    None => SweptPart {
                        vertices_in_part,
                        parent: Some(parent),
                        joint: None,
                        reference: rel(0),
                    },
                }
            })
            .collect();
        Some(Mechanism { parts })
    }

    /// The path from the top of `part`'s tree down to `part` (top first); `None` on a cycle.
    fn path(&self, part: usize) -> Option<Vec<usize>> {
        let mut path = vec![part];
        let mut cur = part;
        while let Some(p) = self.parts[cur].parent {
            if path.len() > self.parts.len() || p >= self.parts.len() {
                return None;
            }
            path.push(p);
            cur = p;
        }
        path.reverse();
        Some(path)
    }

    /// `w_from_part` of `part` when every joint on its path is at `delta_of(q)` (q the joint's
    /// child part; δ relative to the reference configuration). `None` on a cycle.
    pub fn pose_with(&self, part: usize, delta_of: &dyn Fn(usize) -> f64) -> Option<Iso3> {
        let mut pose = Iso3::identity();
        for q in self.path(part)? {
            let sp = &self.parts[q];
            match (&sp.joint, sp.parent) {
                (_, None) => pose = sp.reference,
                (Some(j), Some(_)) => pose = pose * j.motion(delta_of(q)) * sp.reference,
                (None, Some(_)) => pose *= sp.reference,
            }
        }
        Some(pose)
    }

    /// The part's vertices in w in every configuration of its path's joints: returns the
    /// number of swept joints d and the (Y+1)^d vertex sets, in mixed-radix order (the first
    /// swept joint is the most significant digit).
    fn configurations(&self, part: usize, steps: usize) -> Option<(usize, Vec<Vec<P3>>)> {
        let path = self.path(part)?;
        let swept: Vec<usize> = path
            .iter()
            .copied()
            .filter(|&q| self.parts[q].joint.is_some())
            .collect();
        let d = swept.len();
        let steps = steps_at_depth(steps, d);
        let base = steps + 1;
        let count = base.checked_pow(d as u32)?;
        let mut out = Vec::with_capacity(count);
        for ci in 0..count {
            let mut pose = Iso3::identity();
            let mut digit_rest = ci;
            let mut digits = vec![0usize; d];
            for k in (0..d).rev() {
                digits[k] = digit_rest % base;
                digit_rest /= base;
            }
            let mut k = 0;
            for &q in &path {
                let sp = &self.parts[q];
                match (&sp.joint, sp.parent) {
                    (_, None) => pose = sp.reference,
                    (Some(j), Some(_)) => {
                        let t = if steps == 0 {
                            0.0
                        } else {
                            digits[k] as f64 / steps as f64
                        };
                        pose = pose * j.motion(j.lo + (j.hi - j.lo) * t) * sp.reference;
                        k += 1;
                    }
                    (None, Some(_)) => pose *= sp.reference,
                }
            }
            out.push(
                self.parts[part]
                    .vertices_in_part
                    .iter()
                    .map(|v| pose * v)
                    .collect(),
            );
        }
        Some((d, out))
    }

    /// The bounding box of every part in every configuration.
    pub fn swept_bounds(&self, steps: usize) -> Option<(P3, P3)> {
        let mut lo = P3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for part in 0..self.parts.len() {
            let (_, configs) = self.configurations(part, steps)?;
            for v in configs.iter().flatten() {
                lo = lo.inf(v);
                hi = hi.sup(v);
            }
        }
        lo.coords.iter().all(|x| x.is_finite()).then_some((lo, hi))
    }

    /// The grid points covered by the sweep (eq. 27's B), with the number of hulls that could
    /// not be built (flat or too few points). Parallel over (part, neighbour pair); the result
    /// is a logical OR, so it does not depend on the thread count.
    pub fn coverage(&self, grid: &Grid, steps: usize) -> Option<(Vec<bool>, usize)> {
        // The hull tasks: (part, config a, config b); a == b for a part with no swept joint.
        let configs: Vec<(usize, Vec<Vec<P3>>)> = (0..self.parts.len())
            .into_par_iter()
            .map(|p| self.configurations(p, steps))
            .collect::<Option<Vec<_>>>()?;
        let mut tasks: Vec<(usize, usize, usize)> = Vec::new();
        for (p, (d, sets)) in configs.iter().enumerate() {
            if *d == 0 || steps == 0 {
                tasks.push((p, 0, 0));
                continue;
            }
            let base = steps_at_depth(steps, *d) + 1;
            for ci in 0..sets.len() {
                let mut stride = 1;
                for _ in 0..*d {
                    if (ci / stride) % base >= 1 {
                        tasks.push((p, ci, ci - stride));
                    }
                    stride *= base;
                }
            }
        }
        let n = grid.len();
        let (covered, failed) = tasks
            .par_iter()
            .fold(
                || (vec![false; n], 0usize),
                |(mut acc, mut failed), &(p, a, b)| {
                    let sets = &configs[p].1;
                    let mut pts = sets[a].clone();
                    if a != b {
                        pts.extend_from_slice(&sets[b]);
                    }
                    match Hull::new(&pts) {
                        Some(h) => h.cover(grid, &mut acc),
                        None => failed += 1,
                    }
                    (acc, failed)
                },
            )
            .reduce(
                || (vec![false; n], 0usize),
                |(mut a, fa), (b, fb)| {
                    for (x, y) in a.iter_mut().zip(b) {
                        *x |= y;
                    }
                    (a, fa + fb)
                },
            );
        Some((covered, failed))
    }
}

/// Parts up to this many swept joints deep are swept at the full `steps` per joint; deeper
/// ones at fewer (see [`steps_at_depth`]).
pub const FULL_DEPTH: u32 = 3;

/// The steps per joint for a part `depth` swept joints deep: the largest `s ≤ steps` with
/// `(s + 1)^depth ≤ (steps + 1)^FULL_DEPTH` (at least 1), so a part's configuration count
/// stays within what a part [`FULL_DEPTH`] deep has. The full product grows as
/// `(steps + 1)^depth`: a five-link arm at 10 steps is 161 051 configurations and 805 255 hulls
/// (four minutes per mechanism); at 3 steps, 1 024 and 3 840. Truth and model are swept alike,
/// so the two stay comparable; a coarser step's hulls of neighbouring configurations
/// overstate the swept volume a little (docs/method/metrics.md).
pub fn steps_at_depth(steps: usize, depth: usize) -> usize {
    if depth as u32 <= FULL_DEPTH {
        return steps;
    }
    let budget = ((steps + 1) as f64).powi(FULL_DEPTH as i32);
    let mut s = steps;
    while s > 1 && ((s + 1) as f64).powi(depth as i32) > budget {
        s -= 1;
    }
    s
}

/// Pwc, Pwoc and Pgc (eqs. 27-29) of two coverage vectors of equal length:
/// `Pwc = Σ Bc⊙Bt / Σ Bt`, `Pwoc = Σ Bc⊙|Bt − 1| / Σ Bt` (extra coverage relative to the
/// true workspace; it can exceed 1), `Pgc = Σ (1 − |Bc − Bt|) / M`. `None` when the truth
/// covers nothing.
pub fn scores(calc: &[bool], truth: &[bool]) -> Option<(f64, f64, f64)> {
    let m = calc.len().min(truth.len());
    let t = truth.iter().take(m).filter(|x| **x).count();
    if t == 0 || m == 0 {
        return None;
    }
    let both = (0..m).filter(|&i| calc[i] && truth[i]).count();
    let only_calc = (0..m).filter(|&i| calc[i] && !truth[i]).count();
    let agree = (0..m).filter(|&i| calc[i] == truth[i]).count();
    Some((
        both as f64 / t as f64,
        only_calc as f64 / t as f64,
        agree as f64 / m as f64,
    ))
}

/// The outcome of the workspace comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    /// The grid (fixed by the truth's sweep).
    pub grid: Grid,
    /// Grid points covered by the true workspace.
    pub truth: Vec<bool>,
    /// Grid points covered by the recovered workspace.
    pub calc: Vec<bool>,
    /// Fraction of the true workspace the model covers (eq. 27).
    pub pwc: f64,
    /// Extra coverage of the model relative to the true workspace (eq. 28).
    pub pwoc: f64,
    /// Fraction of grid points where the two agree (eq. 29).
    pub pgc: f64,
    /// Hulls that could not be built (flat or too few points), truth and model.
    pub failed_hulls: usize,
    /// Fraction of the model's swept vertices that fall outside the grid.
    pub calc_outside_fraction: f64,
}

/// Sweeps truth and model on one grid of `m`³ points around the truth's swept volume, padded
/// by `padding` × its largest extent on every side, each joint in `steps` steps.
pub fn workspace(
    truth: &GroundTruth,
    model: &ArticulatedModel,
    m: usize,
    steps: usize,
    padding: f64,
) -> Result<Workspace, String> {
    let mt = Mechanism::from_truth(truth).ok_or("the truth has no 3D shape or poses")?;
    let mc = Mechanism::from_model(model).ok_or("the model has no frames")?;
    let (lo, hi) = mt
        .swept_bounds(steps)
        .ok_or("the truth's sweep is empty or its tree has a cycle")?;
    let pad = padding * (hi - lo).max();
    let pad = V3::repeat(pad.max(1e-6));
    let grid = Grid {
        lo: lo - pad,
        hi: hi + pad,
        m,
    };
    let (bt, ft) = mt
        .coverage(&grid, steps)
        .ok_or("the truth's tree has a cycle or too many configurations")?;
    let (bc, fc) = mc
        .coverage(&grid, steps)
        .ok_or("the model's tree has a cycle or too many configurations")?;
    let (pwc, pwoc, pgc) = scores(&bc, &bt).ok_or("the true workspace covers no grid point")?;
    let mut total = 0usize;
    let mut outside = 0usize;
    for p in 0..mc.parts.len() {
        if let Some((_, sets)) = mc.configurations(p, steps) {
            for v in sets.iter().flatten() {
                total += 1;
                if (0..3).any(|k| v[k] < grid.lo[k] || v[k] > grid.hi[k]) {
                    outside += 1;
                }
            }
        }
    }
    Ok(Workspace {
        grid,
        truth: bt,
        calc: bc,
        pwc,
        pwoc,
        pgc,
        failed_hulls: ft + fc,
        calc_outside_fraction: if total > 0 {
            outside as f64 / total as f64
        } else {
            0.0
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(lo: f64, hi: f64) -> Vec<P3> {
        let mut v = Vec::new();
        for &x in &[lo, hi] {
            for &y in &[lo, hi] {
                for &z in &[lo, hi] {
                    v.push(P3::new(x, y, z));
                }
            }
        }
        // A few interior and face points that must not change the hull.
        v.push(P3::new(0.5 * (lo + hi), 0.5 * (lo + hi), 0.5 * (lo + hi)));
        v.push(P3::new(lo, 0.5 * (lo + hi), 0.5 * (lo + hi)));
        v
    }

    #[test]
    fn cube_hull_covers_the_hand_counted_grid_points() {
        // Grid [0,1]³ with m = 10: centres at 0.05, 0.15, ..., 0.95. The cube [0.2, 0.8]³
        // holds the centres 0.25 ... 0.75: 6 per axis, 216 in all.
        let grid = Grid {
            lo: P3::origin(),
            hi: P3::new(1.0, 1.0, 1.0),
            m: 10,
        };
        let hull = Hull::new(&cube(0.2, 0.8)).expect("hull");
        assert_eq!(hull.vertices.len(), 8);
        let mut covered = vec![false; grid.len()];
        hull.cover(&grid, &mut covered);
        assert_eq!(covered.iter().filter(|x| **x).count(), 216);
        assert!(covered[(4 * 10 + 4) * 10 + 4]);
        assert!(!covered[(10 + 4) * 10 + 4], "ix = 1 (x = 0.15) is outside");
    }

    #[test]
    fn deep_parts_are_swept_within_the_budget_of_a_part_three_joints_deep() {
        for d in 0..=3 {
            assert_eq!(steps_at_depth(10, d), 10);
        }
        // 6^4 = 1 296 ≤ 11^3 = 1 331 < 7^4; 4^5 = 1 024 ≤ 1 331 < 5^5.
        assert_eq!(steps_at_depth(10, 4), 5);
        assert_eq!(steps_at_depth(10, 5), 3);
        for d in 4..12 {
            let s = steps_at_depth(10, d);
            assert!(s >= 1);
            assert!(
                s == 1 || ((s + 1) as f64).powi(d as i32) <= 1331.0,
                "depth {d}: {s}"
            );
        }
        assert_eq!(steps_at_depth(0, 6), 0);
    }

    #[test]
    fn flat_point_sets_give_no_hull() {
        let flat: Vec<P3> = (0..10)
            .map(|i| P3::new(i as f64, (i * i % 7) as f64, 0.0))
            .collect();
        assert!(Hull::new(&flat).is_none());
        assert!(Hull::new(&flat[..3]).is_none());
    }

    #[test]
    fn scores_follow_eqs_27_to_29_on_a_hand_case() {
        // truth covers {0,1,2,3}, calc covers {2,3,4}, M = 8:
        // Pwc = 2/4, Pwoc = 1/4, Pgc = (8 − |{0,1,4}|)/8 = 5/8.
        let t = [true, true, true, true, false, false, false, false];
        let c = [false, false, true, true, true, false, false, false];
        let (pwc, pwoc, pgc) = scores(&c, &t).unwrap();
        assert_eq!((pwc, pwoc, pgc), (0.5, 0.25, 0.625));
        assert!(scores(&c, &[false; 8]).is_none());
    }

    #[test]
    fn a_joint_sweep_covers_the_box_swept_between_two_steps() {
        // A root-fixed tiny root and a bar [1,2]×[-0.1,0.1]×[-0.1,0.1] on a joint about +z at
        // the origin, swept by 0..90°, with one step (Y = 1): the hull of the bar at 0° and at
        // 90° spans 0.9 ≤ x + y ≤ 2.1 between the bars: it covers (0.95, 0.95, 0), not the
        // inner corner (0.35, 0.35, 0) nor anything at negative x.
        let bar: Vec<P3> = cube(0.0, 1.0)
            .into_iter()
            .map(|p| P3::new(1.0 + p.x, -0.1 + 0.2 * p.y, -0.1 + 0.2 * p.z))
            .collect();
        let mech = Mechanism {
            parts: vec![
                SweptPart {
                    vertices_in_part: vec![],
                    parent: None,
                    joint: None,
                    reference: Iso3::identity(),
                },
                SweptPart {
                    vertices_in_part: bar,
                    parent: Some(0),
                    joint: Some(SweptJoint {
                        kind: JointKind::Revolute,
                        axis_in_parent: V3::z(),
                        location_in_parent: P3::origin(),
                        lo: 0.0,
                        hi: std::f64::consts::FRAC_PI_2,
                    }),
                    reference: Iso3::identity(),
                },
            ],
        };
        let grid = Grid {
            lo: P3::new(-2.0, -2.0, -0.5),
            hi: P3::new(2.0, 2.0, 0.5),
            m: 40,
        };
        let (cov, failed) = mech.coverage(&grid, 1).unwrap();
        assert_eq!(failed, 1, "the empty root has no hull");
        let idx = |p: P3| {
            let h = grid.step();
            let i = |k: usize| ((p[k] - grid.lo[k]) / h[k]) as usize;
            (i(0) * 40 + i(1)) * 40 + i(2)
        };
        assert!(cov[idx(P3::new(0.95, 0.95, 0.01))]);
        assert!(cov[idx(P3::new(1.95, 0.05, 0.01))]);
        assert!(!cov[idx(P3::new(-1.05, 0.05, 0.01))]);
        assert!(
            !cov[idx(P3::new(0.35, 0.35, 0.01))],
            "inside the corner, outside the hull"
        );
    }
}
