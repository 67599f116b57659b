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

/// What a joint does to its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointType {
    /// A rotation about the axis line (the seed's only type); values in radians.
    #[default]
    Revolute,
    /// A translation along the axis direction; values in model units (the line's location
    /// is not used). Only the generator's `prismatic_probability` makes them by default.
    Prismatic,
}

impl JointType {
    fn is_revolute(&self) -> bool {
        *self == JointType::Revolute
    }
}

/// How a joint's value goes from `start_rad` to `end_rad` over the pass. Each profile is a
/// function u(s) of the pass fraction s = f / (F − 1) in [0, 1] with values in [0, 1]; the
/// joint value is `start + (end − start) · u(s)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Profile {
    /// u = s: constant rate from the first frame to the last (the seed's schedules).
    #[default]
    Linear,
    /// u = ½ (1 − cos(2π · cycles · s + phase_rad)): back and forth between the limits
    /// `start_rad` and `end_rad` (which are then the limits, not the first and last values
    /// unless the phase is 0).
    Sinusoid {
        /// Periods over the pass, in (0, 50]; ≥ 1 visits both limits whatever the phase.
        cycles: f64,
        /// Phase, radians (finite).
        phase_rad: f64,
    },
    /// Stop and go: the pass is cut into `segments` equal pieces; in each the joint moves at
    /// a constant rate for the first `duty` fraction and is held still for the rest, so u
    /// climbs from 0 to 1 in `segments` steps.
    StopAndGo {
        /// Number of move-then-hold pieces, in [1, 100].
        segments: u32,
        /// Moving fraction of each piece, in (0, 1].
        duty: f64,
    },
    /// Moves at a constant rate only for s in [from, to], held at `start` before and at `end`
    /// after.
    Window {
        /// Pass fraction at which the motion starts, in [0, 1).
        from: f64,
        /// Pass fraction at which it stops, in (from, 1].
        to: f64,
    },
}

impl Profile {
    fn is_linear(&self) -> bool {
        *self == Profile::Linear
    }

    /// u(s) in [0, 1] for the pass fraction s in [0, 1] (clamped).
    pub fn fraction(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        match *self {
            Profile::Linear => s,
            Profile::Sinusoid { cycles, phase_rad } => {
                0.5 * (1.0 - (2.0 * std::f64::consts::PI * cycles * s + phase_rad).cos())
            }
            Profile::StopAndGo { segments, duty } => {
                let n = f64::from(segments.max(1));
                let x = s * n;
                let k = x.floor().min(n - 1.0);
                let moved = ((x - k) / duty).min(1.0);
                ((k + moved) / n).clamp(0.0, 1.0)
            }
            Profile::Window { from, to } => {
                if to > from {
                    ((s - from) / (to - from)).clamp(0.0, 1.0)
                } else {
                    f64::from(u8::from(s >= from))
                }
            }
        }
    }

    /// The profile's name (`linear`, `sinusoid`, `stop_and_go`, `window`).
    pub fn name(&self) -> &'static str {
        match self {
            Profile::Linear => "linear",
            Profile::Sinusoid { .. } => "sinusoid",
            Profile::StopAndGo { .. } => "stop_and_go",
            Profile::Window { .. } => "window",
        }
    }
}

/// One joint between two components: a rotation about a fixed axis line (or, for a
/// prismatic joint, a translation along its direction).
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
    /// Value at the first frame: radians (model units for a prismatic joint).
    pub start_rad: f64,
    /// Value at the last frame: radians (model units for a prismatic joint); the value goes
    /// from `start_rad` to `end_rad` as `profile` says. A joint with `start_rad == end_rad` is
    /// fixed: its two components form one effective part.
    pub end_rad: f64,
    /// Revolute (default) or prismatic. Omitted from the TOML when revolute.
    #[serde(default, skip_serializing_if = "JointType::is_revolute")]
    pub kind: JointType,
    /// How the value goes from start to end over the pass. Default `linear` in the frame
    /// index (omitted from the TOML when linear).
    #[serde(default, skip_serializing_if = "Profile::is_linear")]
    pub profile: Profile,
}

impl JointSpec {
    /// Whether the joint moves over the route.
    pub fn moving(&self) -> bool {
        self.start_rad != self.end_rad
    }

    /// The joint value at pass fraction s in [0, 1].
    pub fn value_at(&self, s: f64) -> f64 {
        self.start_rad + (self.end_rad - self.start_rad) * self.profile.fraction(s)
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
        kind: JointType::Revolute,
        profile: Profile::Linear,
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
///
/// Deserializing accepts `satellite = "random"` (a satellite drawn by
/// [`crate::generator::random_satellite`] from `satellite_seed`) and `satellite = "nominal"`
/// beside an explicit table; the params then hold the drawn satellite, so they serialize
/// (and key the cache) as the explicit satellite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawParams")]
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
    /// In a params file also `"nominal"` or `"random"` (drawn from `satellite_seed`).
    pub satellite: Satellite,
    /// Seed of the random satellite (`satellite = "random"`), any u64; read only when the
    /// satellite is drawn. Default 1.
    pub satellite_seed: u64,
    /// Probability that a random satellite's arm joint is prismatic instead of revolute, in
    /// [0, 1]; read only when the satellite is drawn. Default 0 (docs/method/sim.md: the
    /// stages after sim model revolute joints and the thresholds are angles).
    pub prismatic_probability: f64,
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
            satellite_seed: 1,
            prismatic_probability: 0.0,
            camera: CameraKnowledge::Known,
            projection: Projection::Perspective,
        }
    }
}

/// How a params file names the satellite: a table, or `"nominal"` / `"random"`.
#[derive(Debug, Clone, PartialEq)]
enum SatelliteChoice {
    /// An explicit table (or `"nominal"`).
    Explicit(Satellite),
    /// `"random"`: drawn from `satellite_seed`.
    Random,
}

impl<'de> Deserialize<'de> for SatelliteChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = SatelliteChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"random\", \"nominal\" or a table of components and joints")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                match v {
                    "random" => Ok(SatelliteChoice::Random),
                    "nominal" => Ok(SatelliteChoice::Explicit(Satellite::nominal())),
                    other => Err(E::custom(format!(
                        "satellite `{other}`: expected \"random\", \"nominal\" or a table"
                    ))),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<Self::Value, A::Error> {
                Satellite::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(SatelliteChoice::Explicit)
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The params as a file gives them (the satellite possibly still to draw).
#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawParams {
    route: Route,
    theta_deg: f64,
    completion: f64,
    frames: usize,
    points: usize,
    noise_px: f64,
    outlier_fraction: f64,
    seed: u64,
    slide_fraction: f64,
    drift_fraction: f64,
    drift_px: f64,
    redetect: bool,
    pose_noise_deg: f64,
    pose_noise_units: f64,
    pose_error_kind: PoseErrorKind,
    pose_drift_deg: f64,
    pose_drift_units: f64,
    nmc_semi_minor: f64,
    nmc_phase_deg: f64,
    cross_track: f64,
    cross_track_phase_deg: f64,
    flyby_range: f64,
    flyby_half_length: f64,
    flyby_duration_s: f64,
    look_at: [f64; 3],
    focal_px: f64,
    image_width: u32,
    image_height: u32,
    fade_center_deg: f64,
    fade_width_deg: f64,
    satellite: SatelliteChoice,
    satellite_seed: u64,
    prismatic_probability: f64,
    camera: CameraKnowledge,
    projection: Projection,
}

impl Default for RawParams {
    fn default() -> Self {
        let d = Params::default();
        Self {
            satellite: SatelliteChoice::Explicit(d.satellite),
            route: d.route,
            theta_deg: d.theta_deg,
            completion: d.completion,
            frames: d.frames,
            points: d.points,
            noise_px: d.noise_px,
            outlier_fraction: d.outlier_fraction,
            seed: d.seed,
            slide_fraction: d.slide_fraction,
            drift_fraction: d.drift_fraction,
            drift_px: d.drift_px,
            redetect: d.redetect,
            pose_noise_deg: d.pose_noise_deg,
            pose_noise_units: d.pose_noise_units,
            pose_error_kind: d.pose_error_kind,
            pose_drift_deg: d.pose_drift_deg,
            pose_drift_units: d.pose_drift_units,
            nmc_semi_minor: d.nmc_semi_minor,
            nmc_phase_deg: d.nmc_phase_deg,
            cross_track: d.cross_track,
            cross_track_phase_deg: d.cross_track_phase_deg,
            flyby_range: d.flyby_range,
            flyby_half_length: d.flyby_half_length,
            flyby_duration_s: d.flyby_duration_s,
            look_at: d.look_at,
            focal_px: d.focal_px,
            image_width: d.image_width,
            image_height: d.image_height,
            fade_center_deg: d.fade_center_deg,
            fade_width_deg: d.fade_width_deg,
            satellite_seed: d.satellite_seed,
            prismatic_probability: d.prismatic_probability,
            camera: d.camera,
            projection: d.projection,
        }
    }
}

impl TryFrom<RawParams> for Params {
    type Error = Error;

    fn try_from(raw: RawParams) -> Result<Self, Error> {
        let mut params = Params {
            satellite: Satellite::nominal(),
            route: raw.route,
            theta_deg: raw.theta_deg,
            completion: raw.completion,
            frames: raw.frames,
            points: raw.points,
            noise_px: raw.noise_px,
            outlier_fraction: raw.outlier_fraction,
            seed: raw.seed,
            slide_fraction: raw.slide_fraction,
            drift_fraction: raw.drift_fraction,
            drift_px: raw.drift_px,
            redetect: raw.redetect,
            pose_noise_deg: raw.pose_noise_deg,
            pose_noise_units: raw.pose_noise_units,
            pose_error_kind: raw.pose_error_kind,
            pose_drift_deg: raw.pose_drift_deg,
            pose_drift_units: raw.pose_drift_units,
            nmc_semi_minor: raw.nmc_semi_minor,
            nmc_phase_deg: raw.nmc_phase_deg,
            cross_track: raw.cross_track,
            cross_track_phase_deg: raw.cross_track_phase_deg,
            flyby_range: raw.flyby_range,
            flyby_half_length: raw.flyby_half_length,
            flyby_duration_s: raw.flyby_duration_s,
            look_at: raw.look_at,
            focal_px: raw.focal_px,
            image_width: raw.image_width,
            image_height: raw.image_height,
            fade_center_deg: raw.fade_center_deg,
            fade_width_deg: raw.fade_width_deg,
            satellite_seed: raw.satellite_seed,
            prismatic_probability: raw.prismatic_probability,
            camera: raw.camera,
            projection: raw.projection,
        };
        params.satellite = match raw.satellite {
            SatelliteChoice::Explicit(sat) => sat,
            SatelliteChoice::Random => crate::generator::random_satellite(&params)?,
        };
        Ok(params)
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
        finite_in(
            "prismatic_probability",
            self.prismatic_probability,
            0.0,
            1.0,
            "in [0, 1]",
        )?;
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
            match jt.profile {
                Profile::Linear => {}
                Profile::Sinusoid { cycles, phase_rad } => {
                    finite_in(&f("profile.cycles"), cycles, 1e-9, 50.0, "in (0, 50]")?;
                    finite_in(
                        &f("profile.phase_rad"),
                        phase_rad,
                        -1e3,
                        1e3,
                        "a finite angle",
                    )?;
                }
                Profile::StopAndGo { segments, duty } => {
                    if !(1..=100).contains(&segments) {
                        return Err(bad(
                            f("profile.segments"),
                            format!("must be in [1, 100], is {segments}"),
                        ));
                    }
                    finite_in(&f("profile.duty"), duty, 1e-9, 1.0, "in (0, 1]")?;
                }
                Profile::Window { from, to } => {
                    finite_in(&f("profile.from"), from, 0.0, 1.0, "in [0, 1)")?;
                    if !(to.is_finite() && to > from && to <= 1.0) {
                        return Err(bad(
                            f("profile.to"),
                            format!("must be in (from = {from}, 1], is {to}"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The Sun offset θ in radians.
    pub fn theta_rad(&self) -> f64 {
        self.theta_deg.to_radians()
    }
}
