//! The parameters of the simulation: route, camera, lighting, noise and the satellite.
//!
//! Every field says its unit, its default and its range. Defaults the seed (001) gives are the
//! joint schedules, the 2 × 1 NMC, the one-hour fly-by and 100 frames; everything else (sizes of
//! the links, NMC size, focal length, image size, noise, point count, fade width) is our
//! choice and is listed in `docs/method/sim.md`.

use crate::Error;
use serde::{Deserialize, Serialize};

/// The largest frames × points accepted (about 4.3 GB of trajectory matrix).
pub const MAX_PAIRS: usize = 250_000_000;

/// The inspection route of the camera in the Hill frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Route {
    /// A 2 × 1 natural-motion circumnavigation (seed 001, "NMC").
    #[default]
    Nmc,
    /// A straight line parallel to in-track (seed 001, "fly-by").
    Flyby,
}

impl Route {
    /// The lowercase name (`nmc`, `flyby`), as in the params file.
    pub fn name(self) -> &'static str {
        match self {
            Route::Nmc => "nmc",
            Route::Flyby => "flyby",
        }
    }
}

/// What the observations say about the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CameraKnowledge {
    /// The observations carry every frame's pose and intrinsics (the inspector's navigation).
    #[default]
    Known,
    /// The observations carry the tracks only (no poses, no intrinsics), as a video without
    /// navigation data: the camera-less path (segment by subspaces, factor) runs on them. The
    /// truth keeps everything.
    Unknown,
}

/// How a point is imaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// The pinhole camera of [`Params::focal_px`].
    #[default]
    Perspective,
    /// Weak perspective (scaled orthographic) about [`Params::look_at`]: a camera-frame point
    /// `(x, y, z)` goes to `(cx + f x / z₀, cy + f y / z₀)` with `z₀` the depth of `look_at` in
    /// that frame, so every rigid part's tracks lie exactly in a 4-dimensional subspace. The
    /// visibility (faces, occlusion, image bounds) is that of the pinhole camera.
    Affine,
}

/// How `pose_noise_deg` and `pose_noise_units` enter the cameras (the `pose-noise` sweep's
/// kind axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PoseErrorKind {
    /// Independent errors in every frame.
    #[default]
    Random,
    /// A random walk from zero at the first frame whose standard deviation reaches
    /// `pose_noise_*` at the last frame (added to `pose_drift_*`, which is always a walk).
    Drift,
}

/// A rectangular box of a component, given in the component frame. At the home pose (every
/// joint at angle 0) every component frame coincides with the world frame w, so the box is
/// also where the component sits in w at home.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Center of the box, model units, in the component frame.
    pub center: [f64; 3],
    /// Half side lengths along x, y, z, model units (each > 0).
    pub half_extents: [f64; 3],
}

/// One component (link) of the satellite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComponentSpec {
    /// Name used in the truth and in reports (`main_body`, `panel_1`, `arm_link_1`, ...).
    pub name: String,
    /// Its shape: one box with six faces.
    pub shape: BoxSpec,
    /// Relative areal density of feature points (unitless, > 0; the main body and panels 1,
    /// the arm links 3 by default so that the thin links carry enough points).
    pub density: f64,
}

/// One joint between two components: a rotation about a fixed axis line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Name (`joint_1` ... `joint_8`).
    pub name: String,
    /// Index of the parent component (must come before the child).
    pub parent: usize,
    /// Index of the child component (each non-root component is the child of exactly one joint).
    pub child: usize,
    /// Axis direction in the parent component frame (normalized on use; nonzero).
    pub axis: [f64; 3],
    /// A point on the axis in the parent component frame, model units.
    pub location: [f64; 3],
    /// Angle at the first frame, radians.
    pub start_rad: f64,
    /// Angle at the last frame, radians; the angle goes linearly in the frame index. A joint
    /// with `start_rad == end_rad` is fixed: its two components form one effective part.
    pub end_rad: f64,
}

impl JointSpec {
    /// Whether the joint moves over the route.
    pub fn moving(&self) -> bool {
        self.start_rad != self.end_rad
    }
}

/// The articulated satellite: components (the first is the root, the main body, fixed in w)
/// and the joints of its kinematic tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Satellite {
    /// The components; index 0 is the main body.
    pub components: Vec<ComponentSpec>,
    /// The joints; exactly one per non-root component.
    pub joints: Vec<JointSpec>,
}

fn comp(name: &str, center: [f64; 3], half_extents: [f64; 3], density: f64) -> ComponentSpec {
    ComponentSpec {
        name: name.into(),
        shape: BoxSpec {
            center,
            half_extents,
        },
        density,
    }
}

fn joint(
    name: &str,
    parent: usize,
    child: usize,
    axis: [f64; 3],
    location: [f64; 3],
    range: f64,
) -> JointSpec {
    JointSpec {
        name: name.into(),
        parent,
        child,
        axis,
        location,
        start_rad: -range,
        end_rad: range,
    }
}

impl Satellite {
    /// The nominal satellite of seed 001: a 2 × 3 × 3 main body, two 0.1 × 3.4 × 2.5 panels on
    /// joints 1, 2 (axes along the booms, outward, so the panels turn in opposite senses in w),
    /// and a six-link arm on top of the body on joints 3-8 (3: yaw about z at the body top,
    /// 4: fixed, 5: elbow about x, 6: wrist about y, 7, 8: fixed). About 2 × 10 × 9.8 units.
    /// Joints 1, 2 go from −1.26 to 1.26 rad, joints 3, 5, 6 from −0.94 to 0.94 rad.
    pub fn nominal() -> Self {
        let arm = 3.0;
        let components = vec![
            comp("main_body", [0.0, 0.0, 0.0], [1.0, 1.5, 1.5], 1.0),
            comp("panel_1", [0.0, 3.3, 0.0], [0.05, 1.7, 1.25], 1.0),
            comp("panel_2", [0.0, -3.3, 0.0], [0.05, 1.7, 1.25], 1.0),
            comp("arm_link_1", [0.0, 0.0, 2.0], [0.4, 0.4, 0.5], arm),
            comp("arm_link_2", [0.0, 0.0, 3.4], [0.3, 0.3, 0.9], arm),
            comp("arm_link_3", [0.0, 0.0, 5.2], [0.25, 0.25, 0.9], arm),
            comp("arm_link_4", [0.0, 0.0, 6.75], [0.25, 0.25, 0.65], arm),
            comp("arm_link_5", [0.0, 0.0, 7.65], [0.2, 0.2, 0.25], arm),
            comp("arm_link_6", [0.0, 0.0, 8.1], [0.35, 0.35, 0.2], arm),
        ];
        let joints = vec![
            joint("joint_1", 0, 1, [0.0, 1.0, 0.0], [0.0, 1.5, 0.0], 1.26),
            joint("joint_2", 0, 2, [0.0, -1.0, 0.0], [0.0, -1.5, 0.0], 1.26),
            joint("joint_3", 0, 3, [0.0, 0.0, 1.0], [0.0, 0.0, 1.5], 0.94),
            joint("joint_4", 3, 4, [1.0, 0.0, 0.0], [0.0, 0.0, 2.5], 0.0),
            joint("joint_5", 4, 5, [1.0, 0.0, 0.0], [0.0, 0.0, 4.3], 0.94),
            joint("joint_6", 5, 6, [0.0, 1.0, 0.0], [0.0, 0.0, 6.1], 0.94),
            joint("joint_7", 6, 7, [0.0, 0.0, 1.0], [0.0, 0.0, 7.4], 0.0),
            joint("joint_8", 7, 8, [1.0, 0.0, 0.0], [0.0, 0.0, 7.9], 0.0),
        ];
        Self { components, joints }
    }
}

impl Default for Satellite {
    fn default() -> Self {
        Self::nominal()
    }
}

/// Parameters of the sim stage. Param names used by the CLI contract: `route`, `theta_deg`,
/// `completion`, `frames`, `points`, `noise_px`, `outlier_fraction`, `seed`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Inspection route, `nmc` or `flyby`. Default `nmc`.
    pub route: Route,
    /// Illumination offset θ, degrees, in [−180, 180]. Default 0: for the NMC the inspector
    /// stays (nearly) between the primary and the Sun; for the fly-by the Sun is behind the
    /// camera at closest approach. θ turns the Sun about +z of w relative to the route.
    pub theta_deg: f64,
    /// Fraction of the NMC ellipse covered by the frames, in (0, 1]. Default 1. Ignored by the
    /// fly-by.
    pub completion: f64,
    /// Number of images F, ≥ 1. Default 100 (seed 001).
    pub frames: usize,
    /// Number of feature points P spread over the faces, ≥ 1, with frames × points ≤
    /// [`MAX_PAIRS`]. Default 2 000.
    pub points: usize,
    /// Standard deviation of the Gaussian pixel noise added to each coordinate, pixels, ≥ 0.
    /// Default 0.5.
    pub noise_px: f64,
    /// Fraction of visible sightings replaced by a uniformly random pixel in the image (gross
    /// outliers), in [0, 1]. Default 0.
    pub outlier_fraction: f64,
    /// Seed of every random draw (points, thresholds, noise, outliers, pose errors, tracker
    /// defects). Default 1.
    pub seed: u64,
    /// Share of the tracks (of the points seen at least once) that slide onto the image-nearest
    /// other visible feature at a random frame and follow it, their offset kept, until that
    /// feature is lost (docs/method/sim.md, "Tracker defects"), in [0, 1]. Default 0.
    pub slide_fraction: f64,
    /// Share of the tracks given a random-walk pixel drift of step [`Params::drift_px`], in
    /// [0, 1]. Default 0.
    pub drift_fraction: f64,
    /// Standard deviation of each per-frame step of the drift, pixels per coordinate, ≥ 0.
    /// Default 0.
    pub drift_px: f64,
    /// Whether a feature lost for at least one frame is found again under a new track id (a
    /// new column of the observations for every visibility run after the first). Default
    /// false.
    pub redetect: bool,
    /// Per-frame random attitude error of the cameras written into the observations: each
    /// component of the rotation vector `δθ` (in w) is independent N(0, σ²), σ in degrees,
    /// ≥ 0. The truth keeps the true poses. Default 0 (exact poses).
    pub pose_noise_deg: f64,
    /// Per-frame random position error of the observations' cameras: each coordinate of the
    /// camera center independent N(0, σ²), σ in model units, ≥ 0. Default 0.
    pub pose_noise_units: f64,
    /// Whether `pose_noise_*` are per-frame errors (`random`, default) or the reach of a
    /// random walk (`drift`, as `pose_drift_*`).
    pub pose_error_kind: PoseErrorKind,
    /// Slow attitude drift: a random walk of the rotation vector from zero at the first frame,
    /// with independent steps, whose standard deviation per axis reaches `pose_drift_deg` at
    /// the last frame (≥ 0). Default 0.
    pub pose_drift_deg: f64,
    /// Slow position drift: the same random walk of the camera center, reaching
    /// `pose_drift_units` per axis at the last frame (≥ 0). Default 0.
    pub pose_drift_units: f64,
    /// NMC radial semi-axis a, model units (> 0): x = −a cos(nt+ψ), y = 2a sin(nt+ψ), so the
    /// range goes from a to 2a. Default 25 (the ~10-unit satellite spans 300-700 px).
    pub nmc_semi_minor: f64,
    /// NMC phase ψ at the first frame, degrees. Default 0 (the inspector starts at x = −a,
    /// below the primary on the Earth side).
    pub nmc_phase_deg: f64,
    /// Amplitude of the optional NMC cross-track term z = c sin(nt + ψ + ψz), model units, ≥ 0.
    /// Default 0 (planar NMC).
    pub cross_track: f64,
    /// Phase ψz of the cross-track term relative to the in-plane phase, degrees. Default 90.
    pub cross_track_phase_deg: f64,
    /// Closest-approach range of the fly-by (the line is x = −range, z = 0), model units, > 0.
    /// Default 30.
    pub flyby_range: f64,
    /// Half length of the fly-by segment along in-track, model units, > 0. Default 60 (the
    /// line of sight turns by ±63°).
    pub flyby_half_length: f64,
    /// Duration of the fly-by, seconds, > 0. Default 3 600 (seed 001: one hour).
    pub flyby_duration_s: f64,
    /// The point of the primary the camera looks at, model units in w. Default (0, 0, 3.4),
    /// the middle of the nominal satellite's height.
    pub look_at: [f64; 3],
    /// Focal length fx = fy, pixels, > 0. Default 1 800.
    pub focal_px: f64,
    /// Image width, pixels, ≥ 1 (principal point at the center). Default 1 024.
    pub image_width: u32,
    /// Image height, pixels, ≥ 1. Default 1 024.
    pub image_height: u32,
    /// Incidence angle (camera or Sun ray against the face normal) at which the visibility
    /// level is one half, degrees, in (0, 90]. Default 80.
    pub fade_center_deg: f64,
    /// Width σ of the error-function fade, degrees, > 0. Default 4 (the level is 0.98 at 72°
    /// and 0.02 at 88°).
    pub fade_width_deg: f64,
    /// The satellite: components, joints and joint schedules. Default [`Satellite::nominal`].
    pub satellite: Satellite,
    /// Whether the observations carry the cameras, `known` or `unknown`. Default `known`.
    pub camera: CameraKnowledge,
    /// `perspective` (the pinhole camera) or `affine` (weak perspective). Default
    /// `perspective`.
    pub projection: Projection,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            route: Route::Nmc,
            theta_deg: 0.0,
            completion: 1.0,
            frames: 100,
            points: 2000,
            noise_px: 0.5,
            outlier_fraction: 0.0,
            seed: 1,
            slide_fraction: 0.0,
            drift_fraction: 0.0,
            drift_px: 0.0,
            redetect: false,
            pose_noise_deg: 0.0,
            pose_noise_units: 0.0,
            pose_error_kind: PoseErrorKind::Random,
            pose_drift_deg: 0.0,
            pose_drift_units: 0.0,
            nmc_semi_minor: 25.0,
            nmc_phase_deg: 0.0,
            cross_track: 0.0,
            cross_track_phase_deg: 90.0,
            flyby_range: 30.0,
            flyby_half_length: 60.0,
            flyby_duration_s: 3600.0,
            look_at: [0.0, 0.0, 3.4],
            focal_px: 1800.0,
            image_width: 1024,
            image_height: 1024,
            fade_center_deg: 80.0,
            fade_width_deg: 4.0,
            satellite: Satellite::nominal(),
            camera: CameraKnowledge::Known,
            projection: Projection::Perspective,
        }
    }
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> Error {
    Error::InvalidParam {
        field: field.into(),
        problem: problem.into(),
    }
}

fn finite_in(field: &str, x: f64, lo: f64, hi: f64, what: &str) -> Result<(), Error> {
    if x.is_finite() && x >= lo && x <= hi {
        Ok(())
    } else {
        Err(bad(field, format!("must be {what}, is {x}")))
    }
}

fn positive(field: &str, x: f64) -> Result<(), Error> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("must be a positive finite number, is {x}"),
        ))
    }
}

impl Params {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.theta_deg.is_finite() && self.theta_deg.abs() <= 180.0) {
            return Err(bad(
                "theta_deg",
                format!("must be in [-180, 180] degrees, is {}", self.theta_deg),
            ));
        }
        if !(self.completion.is_finite() && self.completion > 0.0 && self.completion <= 1.0) {
            return Err(bad(
                "completion",
                format!("must be in (0, 1], is {}", self.completion),
            ));
        }
        if self.frames == 0 {
            return Err(bad("frames", "must be at least 1, is 0"));
        }
        if self.points == 0 {
            return Err(bad("points", "must be at least 1, is 0"));
        }
        if self
            .frames
            .checked_mul(self.points)
            .is_none_or(|pairs| pairs > MAX_PAIRS)
        {
            return Err(bad(
                "points",
                format!(
                    "frames × points = {} × {} exceeds {MAX_PAIRS} (17 bytes of track each)",
                    self.frames, self.points
                ),
            ));
        }
        finite_in("noise_px", self.noise_px, 0.0, f64::MAX, "≥ 0 pixels")?;
        finite_in(
            "pose_noise_deg",
            self.pose_noise_deg,
            0.0,
            180.0,
            "in [0, 180] degrees",
        )?;
        finite_in(
            "pose_drift_deg",
            self.pose_drift_deg,
            0.0,
            180.0,
            "in [0, 180] degrees",
        )?;
        finite_in(
            "pose_noise_units",
            self.pose_noise_units,
            0.0,
            f64::MAX,
            "≥ 0 units",
        )?;
        finite_in(
            "pose_drift_units",
            self.pose_drift_units,
            0.0,
            f64::MAX,
            "≥ 0 units",
        )?;
        finite_in(
            "outlier_fraction",
            self.outlier_fraction,
            0.0,
            1.0,
            "in [0, 1]",
        )?;
        finite_in("slide_fraction", self.slide_fraction, 0.0, 1.0, "in [0, 1]")?;
        finite_in("drift_fraction", self.drift_fraction, 0.0, 1.0, "in [0, 1]")?;
        finite_in("drift_px", self.drift_px, 0.0, f64::MAX, "≥ 0 pixels")?;
        positive("nmc_semi_minor", self.nmc_semi_minor)?;
        finite_in(
            "nmc_phase_deg",
            self.nmc_phase_deg,
            -1e6,
            1e6,
            "a finite angle",
        )?;
        finite_in("cross_track", self.cross_track, 0.0, f64::MAX, "≥ 0 units")?;
        finite_in(
            "cross_track_phase_deg",
            self.cross_track_phase_deg,
            -1e6,
            1e6,
            "a finite angle",
        )?;
        positive("flyby_range", self.flyby_range)?;
        positive("flyby_half_length", self.flyby_half_length)?;
        positive("flyby_duration_s", self.flyby_duration_s)?;
        for (i, x) in self.look_at.iter().enumerate() {
            finite_in(&format!("look_at[{i}]"), *x, f64::MIN, f64::MAX, "finite")?;
        }
        if !(self.focal_px.is_finite() && self.focal_px > 0.0) {
            return Err(bad(
                "focal_px",
                format!(
                    "must be a positive focal length in pixels, is {}",
                    self.focal_px
                ),
            ));
        }
        if self.image_width == 0 {
            return Err(bad("image_width", "must be at least 1 pixel, is 0"));
        }
        if self.image_height == 0 {
            return Err(bad("image_height", "must be at least 1 pixel, is 0"));
        }
        if !(self.fade_center_deg.is_finite()
            && self.fade_center_deg > 0.0
            && self.fade_center_deg <= 90.0)
        {
            return Err(bad(
                "fade_center_deg",
                format!("must be in (0, 90] degrees, is {}", self.fade_center_deg),
            ));
        }
        positive("fade_width_deg", self.fade_width_deg)?;
        self.validate_satellite()
    }

    fn validate_satellite(&self) -> Result<(), Error> {
        let sat = &self.satellite;
        let n = sat.components.len();
        if n == 0 {
            return Err(bad(
                "satellite.components",
                "must hold at least the main body",
            ));
        }
        for (i, c) in sat.components.iter().enumerate() {
            for k in 0..3 {
                finite_in(
                    &format!("satellite.components[{i}].shape.center[{k}]"),
                    c.shape.center[k],
                    f64::MIN,
                    f64::MAX,
                    "finite",
                )?;
                positive(
                    &format!("satellite.components[{i}].shape.half_extents[{k}]"),
                    c.shape.half_extents[k],
                )?;
            }
            positive(&format!("satellite.components[{i}].density"), c.density)?;
        }
        if sat.joints.len() + 1 != n {
            return Err(bad(
                "satellite.joints",
                format!(
                    "must hold one joint per non-root component ({}), holds {}",
                    n - 1,
                    sat.joints.len()
                ),
            ));
        }
        let mut has_parent = vec![false; n];
        for (j, jt) in sat.joints.iter().enumerate() {
            let f = |s: &str| format!("satellite.joints[{j}].{s}");
            if jt.child == 0 || jt.child >= n {
                return Err(bad(
                    f("child"),
                    format!("must name a non-root component in 1..{n}, is {}", jt.child),
                ));
            }
            if jt.parent >= jt.child {
                return Err(bad(
                    f("parent"),
                    format!(
                        "must name a component listed before the child {}, is {}",
                        jt.child, jt.parent
                    ),
                ));
            }
            if has_parent[jt.child] {
                return Err(bad(
                    f("child"),
                    format!("component {} already has a joint", jt.child),
                ));
            }
            has_parent[jt.child] = true;
            let norm2: f64 = jt.axis.iter().map(|a| a * a).sum();
            if !(norm2.is_finite() && norm2 > 1e-24) {
                return Err(bad(f("axis"), "must be a finite nonzero vector"));
            }
            for k in 0..3 {
                finite_in(
                    &f(&format!("location[{k}]")),
                    jt.location[k],
                    f64::MIN,
                    f64::MAX,
                    "finite",
                )?;
            }
            finite_in(&f("start_rad"), jt.start_rad, -1e3, 1e3, "a finite angle")?;
            finite_in(&f("end_rad"), jt.end_rad, -1e3, 1e3, "a finite angle")?;
        }
        Ok(())
    }

    /// The Sun offset θ in radians.
    pub fn theta_rad(&self) -> f64 {
        self.theta_deg.to_radians()
    }
}
