//! The merge loop: nominate pairs from the adjacency matrices, fit their unions, merge the
//! ones that stay rigid, repeat until nothing merges.

use crate::adjacency::{MATRIX_NAMES, adjacency, point_spacing};
use crate::fitter::{Effort, Fitter};
use crate::level::{Level, SideCounts, derived_level};
use crate::{Error, MergeCost, Params};
use asfm_types::{
    MergeDecision, MergeTrial, Merged, PointIdx, Progress, PxLevel, RigidBodies, RigidBody,
    Segmentation, TrialBasis,
};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

/// One current component: a union of input segments with its rigid body.
#[derive(Debug, Clone)]
struct Component {
    /// Input segments, increasing.
    segments: Vec<usize>,
    /// Its points, increasing.
    points: Vec<PointIdx>,
    /// Its body (from the rigid stage for a single segment, from a trial for a union).
    body: RigidBody,
    /// Normalized cost of `body`.
    cost: f64,
    /// Whether it holds the main body (fitted with `fixed_in_world`).
    fixed: bool,
}

/// The result of one union fit.
struct TrialResult {
    a: usize,
    b: usize,
    matrix: usize,
    /// The union's body; `Err` when its fit failed. A union that passed at a start has no
    /// body until it is accepted ([`TrialResult::start`]).
    body: Result<RigidBody, String>,
    /// The side (0: `a`, 1: `b`) whose motion the union passed at without a fit.
    start: Option<usize>,
    /// The state the costs were measured on.
    basis: TrialBasis,
    cost_union: f64,
    threshold: f64,
    /// The order of acceptance, lowest first: the larger of the two sides' ratios over the
    /// ratio expected for one rigid body (the estimated excess, not its significance: a small
    /// side's wide level must not put its pair first).
    rank: f64,
}

/// A pair rejected by a fitted union at a ratio of at least `refit_below`, both sides fitted
/// at the noise level ([`fitted_at_noise`]): far from the level, so not a question of chance
/// or of the trial's start.
struct ClearRejection {
    /// Input segments of one side, increasing.
    a: Vec<usize>,
    /// Input segments of the other side, increasing.
    b: Vec<usize>,
    /// The deciding side's ratio.
    ratio: f64,
    /// Its level.
    level: f64,
}

impl ClearRejection {
    /// Whether one of `x`, `y` contains side `a` and the other side `b`: then the union of
    /// `x` and `y` holds this rejected union, and cannot be rigid.
    fn contained_in(&self, x: &Component, y: &Component) -> bool {
        let sub =
            |s: &[usize], c: &Component| s.iter().all(|i| c.segments.binary_search(i).is_ok());
        (sub(&self.a, x) && sub(&self.b, y)) || (sub(&self.a, y) && sub(&self.b, x))
    }
}

/// Whether a component's own body explains its points as a rigid body at the measured noise
/// does: its cost below [`crate::level::fit_level`]. A trial started from such bodies that
/// fails far above its level fails for the motion, not for a poor start (a side that holds
/// outliers or two parts, or that stopped in a wrong minimum, costs more).
fn fitted_at_noise(c: &Component, fitter: &dyn Fitter, params: &Params) -> bool {
    let (Some(noise), Some(counts)) = (fitter.noise_px(), side_counts(c, fitter)) else {
        return false;
    };
    c.cost <= crate::level::fit_level(&counts, noise, params.merge_alpha)
}

/// Whether the per-side test runs at its derived level (`merge_cost = per_side`,
/// `gamma_c = "auto"`, the defaults): the starts, the refit band and the inherited rejections
/// need it.
fn uses_derived_level(params: &Params) -> bool {
    params.gamma_c == PxLevel::Auto && params.merge_cost == MergeCost::PerSide
}

/// The log entry of a pair of round `round`, components `a` and `b` nominated by matrix `m`.
fn trial_entry(
    round: usize,
    (a, b, m): (usize, usize, usize),
    comps: &[Component],
    cost_union: f64,
    threshold: f64,
    decision: MergeDecision,
    basis: TrialBasis,
) -> MergeTrial {
    let (ca, cb) = (&comps[a], &comps[b]);
    MergeTrial {
        round: round as u32,
        a,
        b,
        segments_a: ca.segments.clone(),
        segments_b: cb.segments.clone(),
        nominated_by: MATRIX_NAMES[m].to_string(),
        cost_a: ca.cost,
        cost_b: cb.cost,
        cost_union,
        threshold,
        decision,
        basis,
    }
}

fn union_sorted(a: &[usize], b: &[usize]) -> Vec<usize> {
    let mut v: Vec<usize> = a.iter().chain(b).copied().collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Seed 001's γc (200 %), the level of the `normalized` and `all_points` costs under `auto`.
const SEED_GAMMA_C: f64 = 2.0;

/// The counts of a component's own fit that its derived level needs: the points of its
/// median (those its body holds with a finite RMS), their sightings and the body's frames;
/// `None` when the fitter does not know the tracks.
fn side_counts(c: &Component, fitter: &dyn Fitter) -> Option<SideCounts> {
    let (mut points, mut sightings) = (0, 0);
    for &p in &c.points {
        if let Ok(i) = c.body.points.binary_search(&p)
            && c.body.point_rms_px[i].is_finite()
        {
            points += 1;
            sightings += fitter.sighting_count(p)?;
        }
    }
    Some(SideCounts {
        points,
        sightings,
        frames: c.body.frames.len(),
        fixed: c.fixed,
    })
}

/// The test of one union: `(cost_union, threshold, rank)` as logged (the deciding side's
/// ratio and level under `per_side`, the union's cost and γc × the sides' mean otherwise) and
/// the acceptance order; NaN when the fit failed.
fn judge(
    body: &Result<RigidBody, String>,
    ca: &Component,
    cb: &Component,
    params: &Params,
    fitter: &dyn Fitter,
) -> (f64, f64, f64) {
    match body {
        Err(_) => (f64::NAN, f64::NAN, f64::NAN),
        Ok(u) => judge_costs(
            &|c: &Component| fitter.side_cost(u, &c.points),
            None,
            u,
            ca,
            cb,
            params,
            fitter,
        ),
    }
}

/// [`judge`] of a union state given by how it explains each side (`cost_on(side)`, the
/// median per-point cost, pixels²) and its body (for the costs other than `per_side`).
/// `at_start` is the side whose ratio is 1 by construction (the start's own motion): it
/// decides nothing about the excess, so the rank is the other side's alone.
fn judge_costs(
    cost_on: &dyn Fn(&Component) -> f64,
    at_start: Option<&Component>,
    u: &RigidBody,
    ca: &Component,
    cb: &Component,
    params: &Params,
    fitter: &dyn Fitter,
) -> (f64, f64, f64) {
    match params.merge_cost {
        MergeCost::PerSide => {
            let side = |c: &Component, other: &Component| {
                let ratio = cost_on(c) / c.cost.max(f64::MIN_POSITIVE);
                let counts = (side_counts(c, fitter), side_counts(other, fitter));
                let level = match (params.gamma_c, counts) {
                    (PxLevel::Px(g), _) => Level::given(g),
                    (PxLevel::Auto, (Some(cs), Some(os))) => {
                        derived_level(&cs, &os, params.merge_alpha)
                    }
                    _ => Level::given(SEED_GAMMA_C),
                };
                (ratio, level)
            };
            // The side that fails most clearly decides (ratio over its level).
            let (sa, sb) = (side(ca, cb), side(cb, ca));
            let excess = |c: &Component, (ratio, level): (f64, Level)| {
                if at_start.is_some_and(|st| std::ptr::eq(st, c)) {
                    0.0
                } else {
                    ratio / level.expected
                }
            };
            let rank = excess(ca, sa).max(excess(cb, sb));
            let (ratio, level) = if sa.0 / sa.1.level >= sb.0 / sb.1.level {
                sa
            } else {
                sb
            };
            (ratio, level.level, rank)
        }
        _ => {
            let cost = fitter.normalized_cost(u);
            let threshold = params.gamma_c.or(SEED_GAMMA_C) * 0.5 * (ca.cost + cb.cost);
            (cost, threshold, cost / threshold)
        }
    }
}

/// The union judged at a start: `start`'s motion with every point of both sides
/// triangulated under it ([`Fitter::transfer_costs`]). A rigid motion under which both sides
/// pass exists when this passes; the fitted union can only lower the total cost from there.
fn judge_at_start(
    start: &Component,
    ca: &Component,
    cb: &Component,
    params: &Params,
    fitter: &dyn Fitter,
) -> (f64, f64, f64) {
    let cost_on = |c: &Component| {
        if std::ptr::eq(c, start) {
            c.cost
        } else {
            crate::fitter::median_cost(fitter.transfer_costs(&start.body, &c.points))
        }
    };
    judge_costs(&cost_on, Some(start), &start.body, ca, cb, params, fitter)
}

impl TrialResult {
    /// Whether the union passed its test (at a start, or with a fitted body).
    fn passes(&self) -> bool {
        (self.body.is_ok() || self.start.is_some())
            && self.cost_union.is_finite()
            && self.cost_union < self.threshold
    }
}

/// Whether a judged union state passes.
fn passes((ratio, level, _): (f64, f64, f64)) -> bool {
    ratio.is_finite() && ratio < level
}

/// Tries the union of components `a` and `b` (nominated by matrix `m`), cheapest evidence
/// first (docs/method/merge.md, "Deciding a pair"):
/// 1. **at a start**: each side's fitted motion with the other side's points triangulated
///    under it. When one passes, a rigid motion that explains both sides exists, and the
///    pair passes without a fit (a union with the main body only at the main body's
///    motion, since the union stays fixed in w);
/// 2. **probe**: the first round of the union's rigid fit from the two sides' motions;
///    it decides when it passes (a failed probe decides nothing: from a poor start it can
///    fail by 40× its level where the whole trial passes);
/// 3. **trial**: the remaining rounds from the probe's state;
/// 4. **refit**: a union that still fails its derived level with a ratio below
///    `refit_below` is fitted again from each side's motion alone, the better kept (a
///    start from the worse-fitted side can stop in a wrong minimum).
fn try_union(
    a: usize,
    b: usize,
    m: usize,
    comps: &[Component],
    params: &Params,
    fitter: &dyn Fitter,
) -> TrialResult {
    let (ca, cb) = (&comps[a], &comps[b]);
    let fixed = ca.fixed || cb.fixed;
    let derived = uses_derived_level(params);
    let result = |body, decision: (f64, f64, f64), start, basis| TrialResult {
        a,
        b,
        matrix: m,
        body,
        start,
        basis,
        cost_union: decision.0,
        threshold: decision.1,
        rank: decision.2,
    };
    if derived && params.warm_start {
        let mut best: Option<(usize, (f64, f64, f64))> = None;
        for (side, c) in [ca, cb].into_iter().enumerate() {
            if fixed && !c.fixed {
                continue;
            }
            let d = judge_at_start(c, ca, cb, params, fitter);
            if passes(d) && best.is_none_or(|(_, bd)| d.2 < bd.2) {
                best = Some((side, d));
            }
        }
        if let Some((side, d)) = best {
            return result(Err("not fitted".into()), d, Some(side), TrialBasis::Start);
        }
    }
    let pts = union_sorted(&ca.points, &cb.points);
    let both = [&ca.body, &cb.body];
    let starts: &[&RigidBody] = if params.warm_start { &both } else { &[] };
    let fit = |starts: &[&RigidBody], effort| {
        fitter.fit_from(a, &pts, fixed, starts, effort, &asfm_types::NoProgress)
    };
    let mut body = fit(starts, Effort::Probe);
    let mut decision = judge(&body, ca, cb, params, fitter);
    let mut basis = TrialBasis::Probe;
    if passes(decision) {
        return result(body, decision, None, basis);
    }
    if let Ok(probe) = &body {
        let rest = fit(&[probe], Effort::Rest);
        if rest.is_ok() {
            decision = judge(&rest, ca, cb, params, fitter);
            body = rest;
            basis = TrialBasis::Trial;
        }
    }
    if derived && !passes(decision) && decision.0 < params.refit_below && body.is_ok() {
        for start in both {
            let refit = fit(&[start], Effort::Trial);
            if refit.is_err() {
                continue;
            }
            let judged = judge(&refit, ca, cb, params, fitter);
            if judged.0 / judged.1 < decision.0 / decision.1 {
                decision = judged;
                body = refit;
                basis = TrialBasis::Refit;
            }
        }
    }
    result(body, decision, None, basis)
}

/// The cost of a component's own body in the merge test.
fn own_cost(fitter: &dyn Fitter, params: &Params, body: &RigidBody, points: &[PointIdx]) -> f64 {
    match params.merge_cost {
        MergeCost::PerSide => fitter.side_cost(body, points),
        _ => fitter.normalized_cost(body),
    }
}

/// Checks the input and builds one component per segment that has a rigid body.
fn initial_components(
    points: usize,
    segmentation: &Segmentation,
    rigid: &RigidBodies,
    fitter: &dyn Fitter,
    params: &Params,
) -> Result<Vec<Component>, Error> {
    if segmentation.labels.len() != points {
        return Err(Error::BadInput(format!(
            "the segmentation labels {} points but the observations hold {points}",
            segmentation.labels.len()
        )));
    }
    let mut by_segment: BTreeMap<usize, &RigidBody> = BTreeMap::new();
    for (i, body) in rigid.bodies.iter().enumerate() {
        if body.segment >= segmentation.segments {
            return Err(Error::BadInput(format!(
                "rigid body {i} names segment {} but the segmentation has {}",
                body.segment, segmentation.segments
            )));
        }
        if by_segment.insert(body.segment, body).is_some() {
            return Err(Error::BadInput(format!(
                "segment {} has two rigid bodies",
                body.segment
            )));
        }
        if body.frames.len() != body.w_from_body.len()
            || body.points.len() != body.shape_in_body.len()
            || body.points.len() != body.inlier.len()
        {
            return Err(Error::BadInput(format!(
                "rigid body of segment {} needs one pose per frame and one shape point and inlier flag per point",
                body.segment
            )));
        }
    }
    let mut members: Vec<Vec<PointIdx>> = vec![Vec::new(); segmentation.segments];
    for (p, l) in segmentation.labels.iter().enumerate() {
        if let Some(s) = l {
            if *s >= segmentation.segments {
                return Err(Error::BadInput(format!(
                    "point {p} has label {s} but there are {} segments",
                    segmentation.segments
                )));
            }
            members[*s].push(p);
        }
    }
    let nonempty: Vec<bool> = members.iter().map(|m| !m.is_empty()).collect();
    Ok(by_segment
        .into_iter()
        .filter(|(s, _)| nonempty[*s])
        .map(|(s, body)| {
            let points = std::mem::take(&mut members[s]);
            Component {
                segments: vec![s],
                cost: own_cost(fitter, params, body, &points),
                points,
                body: body.clone(),
                fixed: segmentation.main_body == Some(s),
            }
        })
        .collect())
}

/// Runs the merge on a segmentation and its rigid bodies with any [`Fitter`]; [`crate::run`]
/// calls it with the asfm-rigid optimizer. Segments without a rigid body (listed in
/// `rigid.failures`) take part in nothing: their points are unlabeled in the output.
pub fn merge_with(
    points: usize,
    segmentation: &Segmentation,
    rigid: &RigidBodies,
    params: &Params,
    fitter: &dyn Fitter,
    progress: &dyn Progress,
) -> Result<Merged, Error> {
    params.validate()?;
    let mut comps = initial_components(points, segmentation, rigid, fitter, params)?;
    let n_input = comps.len();
    let mut log: Vec<MergeTrial> = Vec::new();
    // Pairs already tried and not merged, keyed by the segments of both sides: a pair is tried
    // again only when one side has changed.
    let mut tried: BTreeSet<(Vec<usize>, Vec<usize>)> = BTreeSet::new();
    // Pairs rejected clearly (ratio at least `refit_below`, so no refit was tried): a subset of
    // a rigid body is rigid, so a pair whose sides contain such a pair's sides is not rigid
    // either and is not fitted (stage version 16, docs/method/merge.md "Rejections are
    // inherited").
    let mut clear_rejections: Vec<ClearRejection> = Vec::new();
    let initial_bodies: Vec<&RigidBody> = comps.iter().map(|c| &c.body).collect();
    let max_gap = point_spacing(&initial_bodies)
        .map_or(f64::INFINITY, |spacing| params.max_gap_spacings * spacing);
    let derived = uses_derived_level(params);
    let mut rounds_run = 0;
    for round in 0..params.max_rounds {
        rounds_run = round + 1;
        let bodies: Vec<&RigidBody> = comps.iter().map(|c| &c.body).collect();
        let adj = adjacency(&bodies, params.min_common_frames, params.distance_frames);
        // Nominations: for each component the nearest `nearest_per_matrix` in every matrix;
        // an unordered pair keeps the first matrix that named it.
        let mut nominated: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        for a in 0..comps.len() {
            for m in 0..MATRIX_NAMES.len() {
                for b in adj.nearest(a, m, params.nearest_per_matrix) {
                    // Only touching components can be one part: two panels turned by one
                    // drive move as one rigid body, yet they are two links.
                    if adj.get(a, b).is_none_or(|pair| pair.min_distance > max_gap) {
                        continue;
                    }
                    let key = (a.min(b), a.max(b));
                    nominated
                        .entry(key)
                        .and_modify(|old| *old = (*old).min(m))
                        .or_insert(m);
                }
            }
        }
        let mut todo: Vec<(usize, usize, usize)> = Vec::new();
        for ((a, b), m) in nominated {
            let (ca, cb) = (&comps[a], &comps[b]);
            if tried.contains(&(ca.segments.clone(), cb.segments.clone())) {
                continue;
            }
            match clear_rejections.iter().find(|r| r.contained_in(ca, cb)) {
                None => todo.push((a, b, m)),
                Some(r) => {
                    tried.insert((ca.segments.clone(), cb.segments.clone()));
                    log.push(trial_entry(
                        round,
                        (a, b, m),
                        &comps,
                        r.ratio,
                        r.level,
                        MergeDecision::Rejected,
                        TrialBasis::Inherited,
                    ));
                }
            }
        }
        if todo.is_empty() {
            break;
        }
        progress.start(&format!("merge: round {round}"), todo.len() as u64);
        let mut results: Vec<TrialResult> = todo
            .par_iter()
            .map(|&(a, b, m)| {
                let r = try_union(a, b, m, &comps, params, fitter);
                progress.advance(1);
                r
            })
            .collect();
        // Accept in order of the cost ratio; a component merges at most once per round.
        let mut passed: Vec<usize> = (0..results.len())
            .filter(|&i| results[i].passes())
            .collect();
        passed.sort_by(|&i, &j| results[i].rank.total_cmp(&results[j].rank).then(i.cmp(&j)));
        let mut busy = vec![false; comps.len()];
        let mut accepted = vec![false; results.len()];
        for &i in &passed {
            let r = &results[i];
            if !busy[r.a] && !busy[r.b] {
                busy[r.a] = true;
                busy[r.b] = true;
                accepted[i] = true;
            }
        }
        // An accepted union gets a trial's body, as converged as one the whole trial fitted:
        // from its passing side's motion when it passed at a start, the rest of the trial
        // from its probe when the probe decided (a failed fit of a start fails the merge; a
        // probe's body stays when its rest fails).
        let unfinished: Vec<usize> = (0..results.len())
            .filter(|&i| {
                accepted[i] && matches!(results[i].basis, TrialBasis::Start | TrialBasis::Probe)
            })
            .collect();
        let bodies: Vec<Result<RigidBody, String>> = unfinished
            .par_iter()
            .map(|&i| {
                let r = &results[i];
                let (ca, cb) = (&comps[r.a], &comps[r.b]);
                let (start, effort) = match (&r.body, r.start) {
                    (Ok(probe), _) => (probe, Effort::Rest),
                    (Err(_), Some(0)) => (&ca.body, Effort::Trial),
                    (Err(_), _) => (&cb.body, Effort::Trial),
                };
                fitter.fit_from(
                    r.a,
                    &union_sorted(&ca.points, &cb.points),
                    ca.fixed || cb.fixed,
                    &[start],
                    effort,
                    &asfm_types::NoProgress,
                )
            })
            .collect();
        for (&i, body) in unfinished.iter().zip(bodies) {
            let r = &mut results[i];
            match body {
                Ok(body) => r.body = Ok(body),
                Err(e) if r.body.is_err() => {
                    accepted[i] = false;
                    busy[r.a] = false;
                    busy[r.b] = false;
                    r.start = None;
                    r.body = Err(e);
                }
                Err(_) => {}
            }
        }
        progress.finish();
        let passed_set: BTreeSet<usize> = passed.iter().copied().collect();
        for (i, r) in results.iter().enumerate() {
            let decision = if (r.body.is_err() && r.start.is_none()) || !r.cost_union.is_finite() {
                MergeDecision::Failed
            } else if accepted[i] {
                MergeDecision::Merged
            } else if passed_set.contains(&i) {
                MergeDecision::Superseded
            } else {
                MergeDecision::Rejected
            };
            let (ca, cb) = (&comps[r.a], &comps[r.b]);
            if matches!(decision, MergeDecision::Failed | MergeDecision::Rejected) {
                tried.insert((ca.segments.clone(), cb.segments.clone()));
            }
            if decision == MergeDecision::Rejected
                && derived
                && r.body.is_ok()
                && r.cost_union >= params.refit_below
                && fitted_at_noise(ca, fitter, params)
                && fitted_at_noise(cb, fitter, params)
            {
                clear_rejections.push(ClearRejection {
                    a: ca.segments.clone(),
                    b: cb.segments.clone(),
                    ratio: r.cost_union,
                    level: r.threshold,
                });
            }
            log.push(trial_entry(
                round,
                (r.a, r.b, r.matrix),
                &comps,
                r.cost_union,
                r.threshold,
                decision,
                r.basis,
            ));
        }
        if !accepted.iter().any(|x| *x) {
            break;
        }
        // The new component list: untouched components and the unions, ordered by their
        // smallest input segment.
        let mut next: Vec<Component> = comps
            .iter()
            .enumerate()
            .filter(|(i, _)| !busy[*i])
            .map(|(_, c)| c.clone())
            .collect();
        for (r, _) in results.into_iter().zip(&accepted).filter(|(_, acc)| **acc) {
            let (ca, cb) = (&comps[r.a], &comps[r.b]);
            let Ok(body) = r.body else { continue };
            let pts = union_sorted(&ca.points, &cb.points);
            next.push(Component {
                segments: union_sorted(&ca.segments, &cb.segments),
                cost: own_cost(fitter, params, &body, &pts),
                points: pts,
                body,
                fixed: ca.fixed || cb.fixed,
            });
        }
        next.sort_by(|x, y| x.segments[0].cmp(&y.segments[0]));
        comps = next;
    }

    let (reassigned, refitted) = reassign_points(&mut comps, params, fitter, progress);

    // Final refit of the unions with the full parameter set; a failed refit keeps the trial
    // body, which already passed the merge test.
    if params.refit_merged {
        let multi: Vec<usize> = (0..comps.len())
            .filter(|&i| comps[i].segments.len() > 1 && !refitted[i])
            .collect();
        progress.start("merge: refit unions", multi.len() as u64);
        let refits: Vec<Option<RigidBody>> = multi
            .par_iter()
            .map(|&i| {
                let c = &comps[i];
                let start = [&c.body];
                let out = fitter
                    .fit_from(
                        i,
                        &c.points,
                        c.fixed,
                        if params.warm_start { &start[..] } else { &[] },
                        Effort::Final,
                        &asfm_types::NoProgress,
                    )
                    .ok();
                progress.advance(1);
                out
            })
            .collect();
        progress.finish();
        for (&i, body) in multi.iter().zip(refits) {
            if let Some(body) = body {
                comps[i].cost = own_cost(fitter, params, &body, &comps[i].points);
                comps[i].body = body;
            }
        }
    }

    let mut labels = vec![None; points];
    let mut bodies = Vec::with_capacity(comps.len());
    let mut main_body = None;
    for (ci, c) in comps.iter().enumerate() {
        for &p in &c.points {
            labels[p] = Some(ci);
        }
        if c.fixed {
            main_body = Some(ci);
        }
        let mut body = c.body.clone();
        body.segment = ci;
        bodies.push(body);
    }
    let merges = log
        .iter()
        .filter(|t| t.decision == MergeDecision::Merged)
        .count();
    Ok(Merged {
        segmentation: Segmentation {
            labels,
            segments: comps.len(),
            main_body,
            method: format!(
                "{} + merge(γc = {}): {n_input} segments -> {} components, {merges} merges in {rounds_run} rounds",
                segmentation.method,
                params.gamma_c,
                comps.len()
            ),
        },
        bodies: RigidBodies {
            bodies,
            failures: Vec::new(),
        },
        log,
        reassigned,
    })
}

/// The median of finite values (+∞ when there is none); sorts `v`.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::INFINITY;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The fewest points a component keeps when single points move out of it.
const MIN_COMPONENT_POINTS: usize = 4;

/// A component is dissolved when other components explain at least this share of the points
/// it explains itself at the noise level.
const DISSOLVE_EXPLAINED_SHARE: f64 = 0.9;

/// Moves poorly explained points to the component whose motion explains them clearly better
/// ([`crate::reassign`]) and refits the changed components with the full parameters, for up
/// to `reassign_rounds` rounds. Returns the moves and which components were refitted. A round
/// whose refits do not all succeed is undone and ends the reassignment.
fn reassign_points(
    comps: &mut Vec<Component>,
    params: &Params,
    fitter: &dyn Fitter,
    progress: &dyn Progress,
) -> (Vec<asfm_types::Reassignment>, Vec<bool>) {
    let mut moves_done = Vec::new();
    let mut refitted = vec![false; comps.len()];
    for round in 0..params.reassign_rounds {
        let candidates: Vec<(usize, PointIdx)> = comps
            .iter()
            .enumerate()
            .flat_map(|(ci, c)| c.points.iter().map(move |&p| (ci, p)))
            .collect();
        progress.start(
            &format!("merge: reassign points, round {round}"),
            candidates.len() as u64,
        );
        // Every point's score under its own component; the motion test takes those seen at
        // least `reassign_min_sightings` times, the neighbour test below any.
        let own_any: Vec<Option<crate::reassign::PointScore>> = candidates
            .par_iter()
            .map(|&(ci, p)| fitter.score_point(&comps[ci].body, p))
            .collect();
        let own: Vec<Option<crate::reassign::PointScore>> = own_any
            .iter()
            .map(|s| s.filter(|s| s.sightings >= params.reassign_min_sightings))
            .collect();
        // The noise level: the median residual scale over every component's own points. A
        // component's own median would hide a segment that mixes two parts evenly.
        let mut scales: Vec<f64> = own.iter().flatten().map(|s| s.rms_px).collect();
        let noise_px = median(&mut scales);
        let inflation: Vec<f64> = comps
            .iter()
            .map(|c| motion_dof_inflation(&c.body))
            .collect();
        // A moving component other components explain almost entirely (at the noise level,
        // and about as well as its own) is dissolved into them first: the smallest such one
        // per round, so two halves of one part do not swap their points.
        let dissolved =
            redundant_component(comps, &candidates, &own, noise_px, params, fitter, round);
        if let Some((ci, dissolve_moves)) = dissolved {
            progress.finish();
            let moves = dissolve_moves;
            let mut new_points: Vec<Vec<PointIdx>> =
                comps.iter().map(|c| c.points.clone()).collect();
            for m in &moves {
                new_points[m.to].push(m.point);
            }
            new_points[ci].clear();
            let changed: Vec<usize> = (0..comps.len())
                .filter(|&i| i != ci && moves.iter().any(|m| m.to == i))
                .collect();
            if !refit_changed(
                comps,
                &mut refitted,
                &changed,
                new_points,
                params,
                fitter,
                progress,
            ) {
                break;
            }
            comps.remove(ci);
            refitted.remove(ci);
            moves_done.extend(moves);
            continue;
        }
        // Per point: the move its motion calls for, or else the other components that explain
        // it as well as its own (the motion cannot tell them apart).
        enum Verdict {
            Move(asfm_types::Reassignment),
            Equal(Vec<(usize, crate::reassign::PointScore)>),
            Confident,
            Unexplained,
        }
        let verdicts: Vec<Verdict> = candidates
            .par_iter()
            .zip(own_any.par_iter().zip(&own))
            .map(|(&(ci, p), (own_any, own))| {
                progress.advance(1);
                let Some(own_any) = *own_any else {
                    return Verdict::Unexplained;
                };
                let others: Vec<(usize, crate::reassign::PointScore)> = (0..comps.len())
                    .filter(|&cj| cj != ci)
                    .filter_map(|cj| fitter.score_point(&comps[cj].body, p).map(|s| (cj, s)))
                    .collect();
                if let Some(own) = own {
                    let to = crate::reassign::best_move(
                        own.rms_px * inflation[ci],
                        own.sightings,
                        noise_px,
                        &others,
                        params.merge_alpha,
                        params.reassign_min_coverage,
                    );
                    if let Some((to, s)) = to.and_then(|to| others.iter().find(|(c, _)| *c == to)) {
                        return Verdict::Move(asfm_types::Reassignment {
                            round: round as u32,
                            point: p,
                            from: ci,
                            to: *to,
                            rms_from_px: own.rms_px,
                            rms_to_px: s.rms_px,
                        });
                    }
                }
                let own_scaled = crate::reassign::PointScore {
                    rms_px: own_any.rms_px * inflation[ci],
                    ..own_any
                };
                if !crate::reassign::explained(
                    own_scaled.rms_px,
                    own_scaled.sightings,
                    noise_px,
                    params.merge_alpha,
                ) {
                    return Verdict::Unexplained;
                }
                let equal = crate::reassign::equally_explained(
                    &own_scaled,
                    noise_px,
                    &others,
                    params.merge_alpha,
                    params.reassign_min_coverage,
                );
                if equal.is_empty() {
                    Verdict::Confident
                } else {
                    Verdict::Equal(
                        others
                            .into_iter()
                            .filter(|(c, _)| equal.contains(c))
                            .collect(),
                    )
                }
            })
            .collect();
        progress.finish();
        // Where the motion cannot decide, the neighbours help: among the components that
        // explain the point as well as its own, it goes to the one of least
        // `SSR / (2σ²) + d² / (2h²)`, the motion's negative log-likelihood plus a Gaussian
        // prior on the distance d from where that component's motion puts the point to its
        // nearest confidently assigned point (one no other component explains), with σ the
        // noise level and h the point spacing (the median distance from a confident point to
        // its nearest confident neighbour in the same component).
        let mut confident: Vec<Vec<asfm_types::geom::P3>> = vec![Vec::new(); comps.len()];
        for ((&(ci, _), v), s) in candidates.iter().zip(&verdicts).zip(&own_any) {
            if let (Verdict::Confident, Some(s)) = (v, s) {
                confident[ci].push(s.position);
            }
        }
        let spacing = crate::reassign::point_spacing(&confident);
        let proposals: Vec<Option<asfm_types::Reassignment>> = candidates
            .par_iter()
            .zip(verdicts.into_par_iter().zip(own_any.par_iter()))
            .map(|(&(ci, p), (verdict, own_any))| match verdict {
                Verdict::Move(m) => Some(m),
                Verdict::Equal(equal) => {
                    let own_any = (*own_any)?;
                    let spacing = spacing?;
                    let dof = (2 * own_any.sightings).saturating_sub(3) as f64;
                    let cost = |c: usize, s: &crate::reassign::PointScore| {
                        let d = crate::reassign::nearest_distance(&s.position, &confident[c]);
                        // The prior's spread: the spacing and the position's own uncertainty.
                        let spread2 =
                            spacing * spacing + s.position_var_per_px2 * noise_px * noise_px;
                        dof * s.rms_px.powi(2) / (2.0 * noise_px * noise_px)
                            + d * d / (2.0 * spread2)
                            + 1.5 * spread2.ln()
                    };
                    let own_cost = cost(ci, &own_any);
                    let (to, s, c) = equal
                        .iter()
                        .map(|(c, s)| (*c, *s, cost(*c, s)))
                        .min_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)))?;
                    (c < own_cost).then_some(asfm_types::Reassignment {
                        round: round as u32,
                        point: p,
                        from: ci,
                        to,
                        rms_from_px: own_any.rms_px,
                        rms_to_px: s.rms_px,
                    })
                }
                Verdict::Confident | Verdict::Unexplained => None,
            })
            .collect();
        let mut sizes: Vec<usize> = comps.iter().map(|c| c.points.len()).collect();
        let mut moves = Vec::new();
        for m in proposals.into_iter().flatten() {
            if sizes[m.from] > MIN_COMPONENT_POINTS {
                sizes[m.from] -= 1;
                sizes[m.to] += 1;
                moves.push(m);
            }
        }
        if moves.is_empty() {
            break;
        }
        let mut new_points: Vec<Vec<PointIdx>> = comps.iter().map(|c| c.points.clone()).collect();
        for m in &moves {
            new_points[m.from].retain(|&p| p != m.point);
            new_points[m.to].push(m.point);
        }
        let changed: Vec<usize> = (0..comps.len())
            .filter(|&i| {
                new_points[i].len() != comps[i].points.len()
                    || moves.iter().any(|m| m.from == i || m.to == i)
            })
            .collect();
        if !refit_changed(
            comps,
            &mut refitted,
            &changed,
            new_points,
            params,
            fitter,
            progress,
        ) {
            break;
        }
        moves_done.extend(moves);
    }
    (moves_done, refitted)
}

/// Refits the `changed` components on their `new_points` (sorted here) with the full
/// parameters from their current motion and installs the results; when any refit fails
/// nothing changes and it returns false.
fn refit_changed(
    comps: &mut [Component],
    refitted: &mut [bool],
    changed: &[usize],
    mut new_points: Vec<Vec<PointIdx>>,
    params: &Params,
    fitter: &dyn Fitter,
    progress: &dyn Progress,
) -> bool {
    for pts in new_points.iter_mut() {
        pts.sort_unstable();
    }
    progress.start("merge: refit after reassignment", changed.len() as u64);
    let refits: Vec<Option<RigidBody>> = changed
        .par_iter()
        .map(|&i| {
            let c = &comps[i];
            let start = [&c.body];
            let out = fitter
                .fit_from(
                    i,
                    &new_points[i],
                    c.fixed,
                    &start,
                    Effort::Final,
                    &asfm_types::NoProgress,
                )
                .ok();
            progress.advance(1);
            out
        })
        .collect();
    progress.finish();
    let Some(refits) = refits.into_iter().collect::<Option<Vec<RigidBody>>>() else {
        return false;
    };
    for (&i, body) in changed.iter().zip(refits) {
        comps[i].points = std::mem::take(&mut new_points[i]);
        comps[i].cost = own_cost(fitter, params, &body, &comps[i].points);
        comps[i].body = body;
        refitted[i] = true;
    }
    true
}

/// [`motion_dof_inflation`] of a component's body; 1 for the main body, which is fixed in the
/// world and fits no motion (stage version 13; before, its residuals were inflated as if it
/// had fitted one).
fn component_inflation(c: &Component) -> f64 {
    if c.fixed {
        1.0
    } else {
        motion_dof_inflation(&c.body)
    }
}

/// How much a moving body's own residuals are deflated by fitting its motion: its 2 S pixel
/// residuals of S sightings spend 6 per frame on the motion, so their RMS is about
/// `sqrt((2S − 6F) / 2S)` of the noise. A small component (a few points at a joint) fits
/// its own points well below the noise, and compared with that, other components that
/// explain the points at the noise level would look worse than they are. 1 without the count
/// (an artifact from before `residual_count`), +∞ when the motion has as many parameters as
/// residuals.
fn motion_dof_inflation(body: &RigidBody) -> f64 {
    let steps = body.frames.len().saturating_sub(1);
    let Some(pixel_residuals) = body
        .residual_count
        .checked_sub(6 * steps)
        .filter(|_| body.residual_count > 0)
    else {
        return 1.0;
    };
    let motion = 6 * body.frames.len();
    if pixel_residuals <= motion {
        return f64::INFINITY;
    }
    (pixel_residuals as f64 / (pixel_residuals - motion) as f64).sqrt()
}

/// The smallest moving component that other components explain as well as it explains
/// itself, with the moves that dissolve it; `None` when there is none. Two conditions:
/// - of the points its own motion scores at the noise level (`outlier_factor` × `noise_px`),
///   at least [`DISSOLVE_EXPLAINED_SHARE`] have another component that covers them and
///   scores them at the noise level too (a track no motion explains says nothing about where
///   it belongs);
/// - the median over its points of `q = (best other score / own score)²` (the own score
///   corrected by [`motion_dof_inflation`], so `q ≈ 1` when the point truly moves with the
///   other component) is below the level [`dissolve_level`] at significance
///   [`Params::merge_alpha`]. A part that moves differently adds a fixed excess to the other
///   components' scores, so a ratio level set once (1.25 in rms until stage version 13) let
///   the fixed main body swallow the slowly turning arm base once σ was 2 px.
///
/// Every point goes to its best other component, a moving one before the fixed main body when
/// the moving one scores it at the noise level and within the per-point level
/// [`crate::reassign::point_level`]; a point no other component covers is left unlabeled.
fn redundant_component(
    comps: &[Component],
    candidates: &[(usize, PointIdx)],
    own: &[Option<crate::reassign::PointScore>],
    noise_px: f64,
    params: &Params,
    fitter: &dyn Fitter,
    round: usize,
) -> Option<(usize, Vec<asfm_types::Reassignment>)> {
    let mut order: Vec<usize> = (0..comps.len())
        .filter(|&i| !comps[i].fixed && comps.len() > 1)
        .collect();
    order.sort_by_key(|&i| (comps[i].points.len(), i));
    let at_noise =
        |s: &crate::reassign::PointScore| s.rms_px <= params.reassign_outlier_factor * noise_px;
    for ci in order {
        let members: Vec<(PointIdx, Option<crate::reassign::PointScore>)> = candidates
            .iter()
            .zip(own)
            .filter(|((c, _), _)| *c == ci)
            .map(|((_, p), s)| (*p, *s))
            .collect();
        if members.is_empty() {
            continue;
        }
        let own_inflation = component_inflation(&comps[ci]);
        // Per point: the move, whether another component explains it at the noise level,
        // whether its own does, and q.
        let options: Vec<Option<(asfm_types::Reassignment, bool, bool, f64)>> = members
            .par_iter()
            .map(|&(p, own_score)| {
                let scores: Vec<(usize, crate::reassign::PointScore)> = (0..comps.len())
                    .filter(|&cj| cj != ci)
                    .filter_map(|cj| fitter.score_point(&comps[cj].body, p).map(|s| (cj, s)))
                    .filter(|(_, s)| s.coverage >= params.reassign_min_coverage)
                    .collect();
                let own_rms = own_score.map_or(f64::INFINITY, |s| s.rms_px) * own_inflation;
                let lowest = |moving_only: bool| {
                    scores
                        .iter()
                        .filter(|(cj, _)| !(moving_only && comps[*cj].fixed))
                        .min_by(|x, y| x.1.rms_px.total_cmp(&y.1.rms_px).then(x.0.cmp(&y.0)))
                        .copied()
                };
                // The fixed main body's zero motion explains a point that barely moves (near
                // its part's hinge) as well as that point's own part does; the point comes
                // from a moving component, so a moving component that explains it keeps it.
                let (to, best) = match (lowest(false)?, lowest(true)) {
                    (best, Some(moving))
                        if comps[best.0].fixed
                            && at_noise(&moving.1)
                            && (moving.1.rms_px / own_rms).powi(2)
                                <= crate::reassign::point_level(
                                    moving.1.sightings,
                                    params.merge_alpha,
                                ) =>
                    {
                        moving
                    }
                    (best, _) => best,
                };
                Some((
                    asfm_types::Reassignment {
                        round: round as u32,
                        point: p,
                        from: ci,
                        to,
                        rms_from_px: own_rms,
                        rms_to_px: best.rms_px,
                    },
                    at_noise(&best),
                    own_rms <= params.reassign_outlier_factor * noise_px,
                    (best.rms_px / own_rms).powi(2),
                ))
            })
            .collect();
        // Of the points its own motion explains at the noise level (a track it does not
        // explain says nothing about where it belongs), the others must explain nearly all.
        let own_explained = members
            .iter()
            .zip(&options)
            .filter(|((_, own), option)| match option {
                Some(o) => o.2,
                None => own.is_some_and(|s| {
                    s.rms_px * own_inflation <= params.reassign_outlier_factor * noise_px
                }),
            })
            .count();
        if own_explained == 0 {
            // Its own motion explains none of its points (a body of a few points whose fit
            // has no freedom left, or tracks no motion explains): it is no part. Each point
            // another component explains at the noise level goes there, the rest are left
            // unlabeled.
            return Some((
                ci,
                options
                    .into_iter()
                    .flatten()
                    .filter(|o| o.1)
                    .map(|o| o.0)
                    .collect(),
            ));
        }
        let explained = options.iter().flatten().filter(|o| o.1 && o.2).count();
        if (explained as f64) < DISSOLVE_EXPLAINED_SHARE * own_explained as f64 {
            continue;
        }
        // Points without another component's score count as not explained (q = ∞).
        let mut q: Vec<f64> = options
            .iter()
            .map(|o| o.as_ref().map_or(f64::INFINITY, |o| o.3))
            .collect();
        let mut sightings: Vec<f64> = members
            .iter()
            .filter_map(|(_, s)| s.map(|s| s.sightings as f64))
            .collect();
        let typical = if sightings.is_empty() {
            0.0
        } else {
            median(&mut sightings)
        };
        if median(&mut q) <= dissolve_level(members.len(), typical, params.merge_alpha) {
            // The few points no other component takes are left unlabeled.
            return Some((ci, options.into_iter().flatten().map(|o| o.0).collect()));
        }
    }
    None
}

/// The level of the dissolving test's median `q` over a component's `points` points seen
/// `sightings` times each (typically): each `q` is a ratio of two residual scales with
/// `k = 2 n − 3` degrees of freedom each, so `ln q` has a variance of about `4 / k`, and the
/// median of `N` of them a standard deviation of about `1.2533 √(4 / k) / √N`; the level is
/// `exp(z_α` times that`)`. +∞ without the counts (nothing to test with).
fn dissolve_level(points: usize, sightings: f64, alpha: f64) -> f64 {
    let dof = 2.0 * sightings - 3.0;
    if points == 0 || dof <= 0.0 {
        return f64::INFINITY;
    }
    let spread = crate::level::MEDIAN_SPREAD * (4.0 / dof).sqrt() / (points as f64).sqrt();
    (asfm_types::stats::normal_quantile_upper(alpha) * spread).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(frames: usize, sightings: usize) -> RigidBody {
        RigidBody {
            segment: 0,
            frames: (0..frames).collect(),
            w_from_body: Vec::new(),
            points: Vec::new(),
            shape_in_body: Vec::new(),
            inlier: Vec::new(),
            point_rms_px: Vec::new(),
            cost: 0.0,
            reprojection_rms_px: 0.0,
            smoothness_weight: 0.0,
            iterations: 0,
            rejected_sightings: Vec::new(),
            residual_count: if sightings == 0 {
                0
            } else {
                2 * sightings + 6 * (frames - 1)
            },
        }
    }

    #[test]
    fn motion_dof_inflation_undoes_the_motion_fit() {
        // 8 points in 46 frames: 368 sightings, 736 pixel residuals, 276 motion parameters.
        let expected = (736.0f64 / (736.0 - 276.0)).sqrt();
        assert!((motion_dof_inflation(&body(46, 368)) - expected).abs() < 1e-12);
        // A large body is hardly deflated.
        assert!(motion_dof_inflation(&body(100, 40_000)) < 1.004);
        // As many motion parameters as residuals: nothing the body explains counts.
        assert_eq!(motion_dof_inflation(&body(10, 30)), f64::INFINITY);
        // No count recorded: no correction.
        assert_eq!(motion_dof_inflation(&body(10, 0)), 1.0);
    }
}
