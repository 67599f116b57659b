//! Orbit, Sun and the inspection routes in the Hill frame w.
//!
//! - Mean motion of a geostationary orbit: n = 2π / 86 164 s ([`MEAN_MOTION`]).
//! - The Sun lies in the orbit plane (equinox) and turns in w at −n about z:
//!   `sun_in_w(t) = (cos σ(t), sin σ(t), 0)`.
//! - NMC: `x = −a cos(nt+ψ)`, `y = 2a sin(nt+ψ)`, `z = c sin(nt+ψ+ψz)`, a Clohessy-Wiltshire
//!   solution with zero drift. The inspector's polar angle in the x-y plane is
//!   `β = atan2(2 sin φ, −cos φ)` with φ = nt + ψ; the Sun angle is `σ = π − φ + θ`, so at
//!   θ = 0 they agree whenever φ is a multiple of π/2 and differ by at most
//!   `asin(1/3) ≈ 19.47°` in between ([`NMC_SUN_ANGLE_BOUND_RAD`]).
//! - Fly-by: `x = −R`, `y = −L + 2L t/T`, `z = 0` over `t ∈ [0, T]`; the Sun angle is
//!   `σ = π + θ − n (t − T/2)`, so at θ = 0 the Sun is behind the camera at closest approach.
//! - Camera: +z toward [`crate::Params::look_at`], +x along the velocity projected orthogonal
//!   to z, y = z × x.

use crate::{Error, Params, Route};
use asfm_types::geom::{Iso3, P3, Rot3, V3};
use nalgebra::{Matrix3, Rotation3, Translation3};
use std::f64::consts::PI;

/// Length of a sidereal day, seconds.
pub const SIDEREAL_DAY_S: f64 = 86_164.0;

/// Mean motion n of a geostationary orbit, rad/s.
pub const MEAN_MOTION: f64 = 2.0 * PI / SIDEREAL_DAY_S;

/// The largest Sun-primary-inspector angle of the 2 × 1 NMC at θ = 0: `asin(1/3)` rad
/// (19.47°), reached at tan φ = ±1/√2 (see the module docs).
pub const NMC_SUN_ANGLE_BOUND_RAD: f64 = 0.339_836_909_454_121_9;

/// Where the camera is at one time: position and velocity in w, and the Sun.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteSample {
    /// Time from the start of the route, seconds.
    pub time_s: f64,
    /// Camera center in w.
    pub position_in_w: P3,
    /// Camera velocity in w, units per second.
    pub velocity_in_w: V3,
    /// Unit vector from the primary toward the Sun, in w.
    pub sun_in_w: V3,
}

/// The time of frame `f` of `frames`: the NMC samples `[0, completion · 2π/n)` evenly (so a
/// complete NMC does not repeat its first pose), the fly-by samples `[0, T]` with both ends.
pub fn frame_time(params: &Params, f: usize) -> f64 {
    let frames = params.frames.max(1);
    match params.route {
        Route::Nmc => params.completion * SIDEREAL_DAY_S * f as f64 / frames as f64,
        Route::Flyby => {
            if frames == 1 {
                0.5 * params.flyby_duration_s
            } else {
                params.flyby_duration_s * f as f64 / (frames - 1) as f64
            }
        }
    }
}

/// The NMC position and velocity at time t (Clohessy-Wiltshire, zero drift).
pub fn nmc_state(params: &Params, t: f64) -> (P3, V3) {
    let n = MEAN_MOTION;
    let a = params.nmc_semi_minor;
    let c = params.cross_track;
    let phi = n * t + params.nmc_phase_deg.to_radians();
    let phz = phi + params.cross_track_phase_deg.to_radians();
    let p = P3::new(-a * phi.cos(), 2.0 * a * phi.sin(), c * phz.sin());
    let v = V3::new(
        a * n * phi.sin(),
        2.0 * a * n * phi.cos(),
        c * n * phz.cos(),
    );
    (p, v)
}

/// The route sample at time t.
pub fn sample(params: &Params, t: f64) -> RouteSample {
    let n = MEAN_MOTION;
    let theta = params.theta_rad();
    let (position_in_w, velocity_in_w, sigma) = match params.route {
        Route::Nmc => {
            let (p, v) = nmc_state(params, t);
            let phi = n * t + params.nmc_phase_deg.to_radians();
            (p, v, PI - phi + theta)
        }
        Route::Flyby => {
            let dur = params.flyby_duration_s;
            let l = params.flyby_half_length;
            let p = P3::new(-params.flyby_range, -l + 2.0 * l * t / dur, 0.0);
            let v = V3::new(0.0, 2.0 * l / dur, 0.0);
            (p, v, PI + theta - n * (t - 0.5 * dur))
        }
    };
    RouteSample {
        time_s: t,
        position_in_w,
        velocity_in_w,
        sun_in_w: V3::new(sigma.cos(), sigma.sin(), 0.0),
    }
}

/// The camera pose `w_from_cam` at a route sample: +z toward `look_at`, +x along the
/// velocity projected orthogonal to z (w's +z when the velocity is along the line of sight),
/// y = z × x. Fails when the camera sits on the look-at point.
pub fn camera_pose(frame: usize, s: &RouteSample, look_at: &P3) -> Result<Iso3, Error> {
    let to_target = look_at - s.position_in_w;
    let dist = to_target.norm();
    if !dist.is_finite() || dist <= 1e-9 {
        return Err(Error::DegenerateCamera {
            frame,
            problem: "the camera sits on the look-at point".into(),
        });
    }
    let z = to_target / dist;
    let mut x = s.velocity_in_w - z * z.dot(&s.velocity_in_w);
    if x.norm() < 1e-9 * s.velocity_in_w.norm().max(1e-300) || x.norm() == 0.0 {
        // Moving along the line of sight (or standing still): use w's z, then w's x.
        x = V3::z() - z * z.z;
        if x.norm() < 1e-9 {
            x = V3::x() - z * z.x;
        }
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(Iso3::from_parts(
        Translation3::from(s.position_in_w.coords),
        Rot3::from_rotation_matrix(&rot),
    ))
}
