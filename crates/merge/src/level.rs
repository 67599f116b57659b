//! The per-side test's level derived from the data (stage version 13).
//!
//! The per-side test compares, for each side S of a trial, `c(U on S) / c(S on S)`: the median
//! squared per-point reprojection RMS of the union's fit on S's points over that of S's own
//! fit. When S truly moves with the other side, the ratio is not 1: S's own fit spends 6
//! motion unknowns per frame on S's points alone, the union shares them with the other side
//! (or has none, fixed in the world), so S's residuals grow by the leverage they lose. With
//! `n_p` sightings per point and `n_f` points per frame (S's averages), a sighting's expected
//! squared residual is `2σ² (1 − h)` with leverage `h = 3 / (2 n_p) + 3 / n_f` (a point's 3
//! unknowns over its `2 n_p` residuals, a pose's 6 over the frame's `2 n_f`; no pose term for
//! a body fixed in the world). So under "one rigid body" the ratio is about
//!
//! ```text
//! ρ_S = (1 − 3/(2 n_p) − [3 / (n_f + n_f')])  /  (1 − 3/(2 n_p) − [3 / n_f])
//! ```
//!
//! (`n_f'` the other side's points per frame; a bracket is 0 for a body fixed in the world).
//! The median over S's `N` points of per-point mean squares with `k = 2 n_p (1 − h)` degrees
//! of freedom each scatters about its centre with a relative standard deviation of about
//! `1.2533 √(2 / k) / √N` (the median's asymptotic variance `π/2` times the mean's). The side
//! passes when its ratio is below
//!
//! ```text
//! γ_S = ρ_S (1 + z_α · 1.2533 √(2 / k) / √N),
//! ```
//!
//! `z_α` the upper α quantile of the standard normal (α = [`crate::Params::merge_alpha`]).
//! Both levels use only the tracks' counts, so the test has no noise-dependent constant: a
//! part that moves differently adds a fixed number of pixels² to the union's residuals, and
//! where the seed's γc = 2 let that pass once σ² was comparable to it (the fly-by at
//! σ = 1 px lost two parts this way), the derived level stays a few per cent above 1 at any σ.
//! The ratio of two medians of the same points is less variable than one median, so the
//! level is conservative (it errs towards merging).

/// `√(π/2)`: a median's standard deviation over the mean's, for a large normal sample.
pub const MEDIAN_SPREAD: f64 = 1.253_314_137_315_500_3;

/// The counts of one side of a trial that its level needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideCounts {
    /// Points in the side's median (its own inliers with a finite RMS).
    pub points: usize,
    /// Their sightings.
    pub sightings: usize,
    /// Frames the side's body has a pose for.
    pub frames: usize,
    /// Whether the side's own body is fixed in the world (no motion unknowns).
    pub fixed: bool,
}

impl SideCounts {
    /// Mean sightings per point.
    fn per_point(&self) -> f64 {
        self.sightings as f64 / self.points.max(1) as f64
    }

    /// Mean points per frame.
    fn per_frame(&self) -> f64 {
        self.sightings as f64 / self.frames.max(1) as f64
    }
}

/// A side's level and the ratio expected when it moves with the other side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    /// ρ_S, the ratio expected under "one rigid body" (1 for a given level).
    pub expected: f64,
    /// γ_S: the side passes when its ratio is below it.
    pub level: f64,
}

impl Level {
    /// A level given by the user (or the seed's γc): nothing expected beyond 1.
    pub fn given(level: f64) -> Self {
        Self {
            expected: 1.0,
            level,
        }
    }
}

/// The derived level γ_S of side `side` in a union with `other` (module docs); the union is
/// fixed in the world when either side is. `+∞` when the side's own fit has no residual
/// degrees of freedom left to compare with (its own cost is then no evidence of anything).
pub fn derived_level(side: &SideCounts, other: &SideCounts, alpha: f64) -> Level {
    let Some(own) = own_fit(side) else {
        return Level {
            expected: 1.0,
            level: f64::INFINITY,
        };
    };
    let union_pose_lev = if side.fixed || other.fixed {
        0.0
    } else {
        3.0 / (side.per_frame() + other.per_frame())
    };
    let rho = (1.0 - own.point_lev - union_pose_lev) / own.free;
    Level {
        expected: rho,
        level: rho * own.widening(alpha),
    }
}

/// What a side's own rigid fit leaves of its residuals, shared by [`derived_level`] and
/// [`fit_level`].
struct OwnFit {
    /// The point unknowns' share of a sighting's residual, `3 / (2 n_p)`.
    point_lev: f64,
    /// `1 − h`: the share of a sighting's squared residual the own fit leaves.
    free: f64,
    /// The relative standard deviation of the median of the side's per-point mean squares.
    spread: f64,
}

impl OwnFit {
    /// The factor `1 + z_α × spread` of a one-sided level at significance `alpha`.
    fn widening(&self, alpha: f64) -> f64 {
        1.0 + asfm_types::stats::normal_quantile_upper(alpha) * self.spread
    }
}

/// The side's own-fit shares; `None` when it has no point, no sighting or no residual freedom.
fn own_fit(side: &SideCounts) -> Option<OwnFit> {
    if side.points == 0 || side.sightings == 0 {
        return None;
    }
    let point_lev = 1.5 / side.per_point();
    let pose_lev = if side.fixed {
        0.0
    } else {
        3.0 / side.per_frame()
    };
    let free = 1.0 - point_lev - pose_lev;
    if free <= 0.0 {
        return None;
    }
    let dof = 2.0 * side.per_point() * free;
    Some(OwnFit {
        point_lev,
        free,
        spread: MEDIAN_SPREAD * (2.0 / dof).sqrt() / (side.points as f64).sqrt(),
    })
}

/// The highest own cost (median over a side's points of the mean squared reprojection error
/// per sighting, pixels²) of a rigid body fitted at noise σ per coordinate: a sighting's two
/// coordinates give `2σ²` less the share the side's own fit takes (`1 − h`, the leverage of
/// [`derived_level`]), with the same spread of a median as there at significance `alpha`.
/// +∞ when the side has no residual freedom.
pub fn fit_level(side: &SideCounts, noise_px: f64, alpha: f64) -> f64 {
    own_fit(side).map_or(f64::INFINITY, |own| {
        2.0 * noise_px * noise_px * own.free * own.widening(alpha)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(points: usize, per_point: usize, frames: usize, fixed: bool) -> SideCounts {
        SideCounts {
            points,
            sightings: points * per_point,
            frames,
            fixed,
        }
    }

    #[test]
    fn level_is_a_few_per_cent_above_the_leverage_ratio() {
        // 128 arm points seen 47 times each over 100 frames, joined to the fixed main body:
        // ρ = (1 − 1.5/47) / (1 − 1.5/47 − 3/60.2) = 1.054; the spread adds about 5 %.
        let arm = side(128, 47, 100, false);
        let main = side(170, 80, 100, true);
        let g = derived_level(&arm, &main, 1e-3).level;
        assert!((1.09..1.13).contains(&g), "{g}");
        // The fixed side loses no leverage: only the spread remains.
        let g_main = derived_level(&main, &arm, 1e-3).level;
        assert!((1.0..1.05).contains(&g_main), "{g_main}");
    }

    #[test]
    fn fewer_points_and_sightings_give_a_wider_level() {
        let other = side(200, 50, 100, false);
        let big = derived_level(&side(200, 50, 100, false), &other, 1e-3).level;
        let small = derived_level(&side(10, 8, 20, false), &other, 1e-3).level;
        assert!(small > big, "{small} vs {big}");
        let stricter = derived_level(&side(10, 8, 20, false), &other, 1e-6).level;
        assert!(stricter > small);
    }

    #[test]
    fn a_fit_at_the_noise_costs_about_two_sigma_squared() {
        // 128 points over 47 frames each: 2σ² (1 − h) ≈ 0.44 at σ = 0.5, a few per cent wider.
        let arm = side(128, 47, 100, false);
        let g = fit_level(&arm, 0.5, 1e-3);
        assert!((0.44..0.5).contains(&g), "{g}");
        assert!(fit_level(&arm, 1.0, 1e-3) > 3.9 * g);
        assert!(fit_level(&side(3, 2, 2, false), 0.5, 1e-3).is_infinite());
    }

    #[test]
    fn a_side_without_residual_freedom_has_no_level() {
        // 3 sightings per frame cannot even determine the pose.
        let g = derived_level(&side(3, 2, 2, false), &side(200, 50, 100, false), 1e-3);
        assert!(g.level.is_infinite());
    }
}
