//! The rigid-body optimizer that merge trials call, behind a trait.
//!
//! The merge decisions only need two things from a rigid-body optimizer: a body fitted to a
//! set of points, and that body's normalized cost. [`Fitter`] names them so the decision logic
//! can be tested with any optimizer; [`RigidFitter`] is the real one (asfm-rigid, seed 001
//! eq. 5), used by [`crate::run`].

use asfm_types::{PointIdx, Progress, RigidBody};

/// How much work a fit may spend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effort {
    /// A merge trial: the reduced-effort parameter set ([`crate::Params::trial_rigid`]).
    Trial,
    /// The final refit of a merged component ([`crate::Params::rigid`]).
    Final,
    /// The first round of a trial only ([`crate::Params::trial_rigid`] with one round).
    Probe,
    /// The rest of a trial after its probe (the trial's rounds less one).
    Rest,
}

/// A rigid-body optimizer over the stage's observations.
pub trait Fitter: Sync {
    /// Fits one rigid body to `points` (trajectory-matrix columns, increasing). `component`
    /// is recorded as the body's segment; `fixed_in_world` pins the body to w (the main body).
    fn fit(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String>;

    /// [`Fitter::fit`] started from already fitted bodies (the two sides of a union, or the
    /// trial's union before its final refit). The default ignores the starts.
    fn fit_from(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        starts: &[&RigidBody],
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        let _ = starts;
        self.fit(component, points, fixed_in_world, effort, progress)
    }

    /// The track noise σ (pixels per coordinate) the stages measured, when the fitter knows
    /// it; the level of a well-fitted body ([`crate::level::fit_level`]) needs it.
    fn noise_px(&self) -> Option<f64> {
        None
    }

    /// The cost the merge test compares: comparable between bodies of different sizes.
    fn normalized_cost(&self, body: &RigidBody) -> f64;

    /// How many sightings point `p` has in the tracks, when the fitter knows the tracks; the
    /// merge guard then counts rejected sightings rather than rejected points.
    fn sighting_count(&self, p: PointIdx) -> Option<usize> {
        let _ = p;
        None
    }

    /// Point `p`'s track triangulated as a point fixed in `body`, and its reprojection RMS
    /// (the reassignment after merging, [`crate::reassign`]); `None` when the fitter has no
    /// tracks and cameras (then nothing is reassigned) or the point cannot be triangulated.
    fn score_point(&self, body: &RigidBody, p: PointIdx) -> Option<crate::reassign::PointScore> {
        let _ = (body, p);
        None
    }

    /// Per point of the subset `points` that `body` holds, its squared reprojection RMS
    /// (pixels²), finite values only, in the order of `points`. Default: `point_rms_px`².
    fn point_costs(&self, body: &RigidBody, points: &[PointIdx]) -> Vec<(PointIdx, f64)> {
        points
            .iter()
            .filter_map(|&p| {
                let i = body.points.binary_search(&p).ok()?;
                let c = body.point_rms_px[i].powi(2);
                c.is_finite().then_some((p, c))
            })
            .collect()
    }

    /// [`Fitter::point_costs`] of points `body` may not hold: a point the body holds is
    /// scored as there; any other is triangulated as a point fixed in the body
    /// ([`Fitter::score_point`], its residual scale back to a mean square per sighting), so
    /// the body's motion is judged on another component's tracks. Finite values only, in the
    /// order of `points`.
    fn transfer_costs(&self, body: &RigidBody, points: &[PointIdx]) -> Vec<(PointIdx, f64)> {
        let (held, other): (Vec<PointIdx>, Vec<PointIdx>) = points
            .iter()
            .partition(|p| body.points.binary_search(p).is_ok());
        let mut out = self.point_costs(body, &held);
        out.extend(other.into_iter().filter_map(|p| {
            let s = self.score_point(body, p)?;
            let n = s.sightings as f64;
            let c = s.rms_px.powi(2) * (2.0 * n - 3.0) / n;
            c.is_finite().then_some((p, c))
        }));
        out
    }

    /// How well `body` explains the subset `points` of its points: the median of
    /// [`Fitter::point_costs`]; +∞ when there is none.
    fn side_cost(&self, body: &RigidBody, points: &[PointIdx]) -> f64 {
        median_cost(self.point_costs(body, points))
    }
}

/// The median of per-point costs (the mean of the middle two for an even count); +∞ when
/// there is none.
pub fn median_cost(costs: Vec<(PointIdx, f64)>) -> f64 {
    let mut v: Vec<f64> = costs.into_iter().map(|(_, c)| c).collect();
    asfm_types::stats::median(&mut v).unwrap_or(f64::INFINITY)
}

impl<F: Fitter + ?Sized> Fitter for &F {
    fn fit(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        (**self).fit(component, points, fixed_in_world, effort, progress)
    }

    fn fit_from(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        starts: &[&RigidBody],
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        (**self).fit_from(component, points, fixed_in_world, starts, effort, progress)
    }

    fn normalized_cost(&self, body: &RigidBody) -> f64 {
        (**self).normalized_cost(body)
    }

    fn noise_px(&self) -> Option<f64> {
        (**self).noise_px()
    }

    fn sighting_count(&self, p: PointIdx) -> Option<usize> {
        (**self).sighting_count(p)
    }

    fn score_point(&self, body: &RigidBody, p: PointIdx) -> Option<crate::reassign::PointScore> {
        (**self).score_point(body, p)
    }

    fn point_costs(&self, body: &RigidBody, points: &[PointIdx]) -> Vec<(PointIdx, f64)> {
        (**self).point_costs(body, points)
    }

    fn transfer_costs(&self, body: &RigidBody, points: &[PointIdx]) -> Vec<(PointIdx, f64)> {
        (**self).transfer_costs(body, points)
    }

    fn side_cost(&self, body: &RigidBody, points: &[PointIdx]) -> f64 {
        (**self).side_cost(body, points)
    }
}

/// The asfm-rigid optimizer (seed 001 eq. 5) as a [`Fitter`]: trials with the reduced-effort
/// parameters, final refits with the full ones; the normalized cost is
/// `asfm_rigid::normalized_cost` (total cost per scalar residual, pixels²).
#[cfg(feature = "rigid")]
pub struct RigidFitter<'a> {
    /// Tracks and cameras.
    pub observations: &'a asfm_types::Observations,
    /// Ray-space estimates (the optimizer's translation init).
    pub rayspace: &'a asfm_types::RaySpace,
    /// Parameters of the final refits.
    pub full: &'a asfm_rigid::Params,
    /// Parameters of the merge trials.
    pub trial: &'a asfm_rigid::Params,
    /// Parameters of a probe: the trial's, one round.
    pub probe: asfm_rigid::Params,
    /// Parameters of the rest of a trial: the trial's rounds less one.
    pub rest: asfm_rigid::Params,
    /// Which cost the merge test compares.
    pub cost: crate::MergeCost,
}

/// The mean over a body's points (inliers and outliers alike) of the squared per-point
/// reprojection RMS, pixels²; points without a sighting are skipped, +∞ when none is left.
pub fn all_points_cost(body: &RigidBody) -> f64 {
    let finite: Vec<f64> = body
        .point_rms_px
        .iter()
        .filter(|r| r.is_finite())
        .map(|r| r * r)
        .collect();
    if finite.is_empty() {
        f64::INFINITY
    } else {
        finite.iter().sum::<f64>() / finite.len() as f64
    }
}

#[cfg(feature = "rigid")]
impl Fitter for RigidFitter<'_> {
    fn noise_px(&self) -> Option<f64> {
        Some(self.rayspace.noise_px).filter(|s| s.is_finite() && *s > 0.0)
    }

    fn sighting_count(&self, p: PointIdx) -> Option<usize> {
        (p < self.observations.points()).then(|| self.observations.tracks.track_len(p))
    }

    fn score_point(&self, body: &RigidBody, p: PointIdx) -> Option<crate::reassign::PointScore> {
        let cameras = self.observations.cameras.as_deref()?;
        (p < self.observations.points())
            .then(|| crate::reassign::score_point(self.observations, cameras, body, p))
            .flatten()
    }

    fn fit(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        self.fit_from(component, points, fixed_in_world, &[], effort, progress)
    }

    fn fit_from(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        starts: &[&RigidBody],
        effort: Effort,
        progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        let params = match effort {
            Effort::Trial => self.trial,
            Effort::Final => self.full,
            Effort::Probe => &self.probe,
            Effort::Rest => &self.rest,
        };
        asfm_rigid::fit_body_from(
            self.observations,
            self.rayspace,
            component,
            points,
            fixed_in_world,
            starts,
            params,
            progress,
        )
        .map_err(|e| e.to_string())
    }

    fn normalized_cost(&self, body: &RigidBody) -> f64 {
        match self.cost {
            crate::MergeCost::AllPoints | crate::MergeCost::PerSide => all_points_cost(body),
            crate::MergeCost::Normalized => asfm_rigid::normalized_cost(body),
        }
    }

    /// Per point, the mean squared reprojection error under `body` over **every** sighting
    /// in the body's frames, the ones its fit rejected included: a union that explains a side
    /// by rejecting that side's sightings must pay for them (stage version 13; before, a
    /// separate rule capped the rejected fraction at 10 %). A point the fit dropped is
    /// triangulated afresh under the body's motion ([`crate::reassign::score_point`]), since
    /// its stored position is stale. Sightings behind the camera count as missing; nothing
    /// without cameras.
    fn point_costs(&self, body: &RigidBody, points: &[PointIdx]) -> Vec<(PointIdx, f64)> {
        let Some(cameras) = self.observations.cameras.as_deref() else {
            return Vec::new();
        };
        points
            .iter()
            .filter_map(|&p| {
                let k = body.points.binary_search(&p).ok()?;
                if !body.inlier[k] {
                    // The fit dropped the point and kept a stale position: triangulate it
                    // under the body's motion instead (its scale back to a mean square).
                    let s = crate::reassign::score_point(self.observations, cameras, body, p)?;
                    let n = s.sightings as f64;
                    return Some((p, s.rms_px.powi(2) * (2.0 * n - 3.0) / n));
                }
                let x = body.shape_in_body[k];
                let (mut s, mut n) = (0.0, 0usize);
                for (f, uv) in self.observations.tracks.track(p) {
                    let (Some(pose), Some(cam)) = (body.pose_at(f), cameras.get(f)) else {
                        continue;
                    };
                    if let Some(q) = cam.project(&(pose * x)) {
                        s += (q[0] - uv[0]).powi(2) + (q[1] - uv[1]).powi(2);
                        n += 1;
                    }
                }
                (n > 0).then(|| (p, s / n as f64))
            })
            .collect()
    }
}
