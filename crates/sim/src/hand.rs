//! The articulated hand of seed 000 (Zhou & Huang), seen by a weak-perspective camera.
//!
//! The hand is a palm plus 15 phalanges (16 rigid parts) with 21 joint degrees of freedom and
//! 6 global ones (seed 000 section 3, Fig. 1):
//! - each of the four fingers (index, middle, ring, little) has an MCP joint with two DOF
//!   (abduction about the palm normal, then flexion about the lateral axis) and PIP and DIP
//!   joints with one DOF each (flexion);
//! - the thumb has a TM joint and an MCP joint with two DOF each and an IP joint with one.
//!
//! **Frames** (units: centimetres). Every part frame has its origin at the joint that links
//! it to its parent and its x axis along the bone; y is lateral (toward the thumb), z dorsal
//! (out of the back of the hand). A 2-DOF joint's rotation is
//! `parent_from_child = base · Rz(abduction) · Ry(flexion)`, a 1-DOF joint's
//! `base · Ry(flexion)`; `base` is the identity for the fingers and a fixed turn for the thumb.
//! Positive flexion turns the bone toward the palm (−z).
//!
//! **Camera**: weak perspective, `u = s_f x_cam + cx`, `v = s_f y_cam + cy` with
//! `s_f = focal / z_f` of the palm origin, so the scale changes a little over the sequence.
//!
//! **Our choices** (seed 000 gives none of them): bone lengths of an adult hand; feature points
//! at random on a cylinder around each phalanx (on the two arched faces and the rims of the
//! palm slab), resampled until they are clearly non-coplanar; joint curves are half-cosine blends
//! between two random poses inside anatomical ranges (smooth, start and end at rest); the
//! global pose turns by up to ±35° about three axes; self-occlusion, when on, is back-face
//! culling of each point's surface normal (no occlusion by other parts).
//!
//! ```
//! use asfm_sim::hand::{simulate, HandParams};
//! let out = simulate(&HandParams::default()).unwrap();
//! assert_eq!(out.truth.parts.len(), 16);
//! assert_eq!(out.truth.angles.len(), 21);
//! assert_eq!(out.observations.frames(), 38);
//! ```

use asfm_types::geom::{Iso3, P3, Rot3, V3};
use asfm_types::{ComponentTruth, GroundTruth, Observations, PartTruth, TrajectoryMatrix};
use nalgebra::Translation3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Parameters of the hand simulation.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandParams {
    /// Number of frames (default 38 as in seed 000; ≥ 3).
    pub frames: usize,
    /// Feature points per part (default 12; ≥ 4, seed 000 asks at least four non-coplanar).
    pub points_per_part: usize,
    /// Pixel noise σ added to u and v (default 0; ≥ 0).
    pub noise_px: f64,
    /// Focal length in pixels (default 3 000: the hand spans about 1 100 px; > 0).
    pub focal_px: f64,
    /// Distance of the palm from the camera at the start, cm (default 50; > 0).
    pub distance_cm: f64,
    /// Back-face self-occlusion of feature points (default false).
    pub self_occlusion: bool,
    /// Seed of points, joint curves and noise (default 0).
    pub seed: u64,
}

impl Default for HandParams {
    fn default() -> Self {
        Self {
            frames: 38,
            points_per_part: 12,
            noise_px: 0.0,
            focal_px: 3000.0,
            distance_cm: 50.0,
            self_occlusion: false,
            seed: 0,
        }
    }
}

/// Errors of the hand simulation.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    /// A parameter makes no sense.
    #[error("sim hand: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

impl HandParams {
    /// Checks every field; names the bad one.
    pub fn validate(&self) -> Result<(), HandError> {
        let bad = |field, problem: String| Err(HandError::InvalidParam { field, problem });
        if self.frames < 3 {
            return bad("frames", format!("must be at least 3, is {}", self.frames));
        }
        if self.points_per_part < 4 {
            return bad(
                "points_per_part",
                format!("must be at least 4, is {}", self.points_per_part),
            );
        }
        if !(self.noise_px >= 0.0 && self.noise_px.is_finite()) {
            return bad(
                "noise_px",
                format!("must be finite and ≥ 0, is {}", self.noise_px),
            );
        }
        if !(self.focal_px > 0.0 && self.focal_px.is_finite()) {
            return bad(
                "focal_px",
                format!("must be positive, is {}", self.focal_px),
            );
        }
        if !(self.distance_cm > 5.0 && self.distance_cm.is_finite()) {
            return bad(
                "distance_cm",
                format!("must be > 5, is {}", self.distance_cm),
            );
        }
        Ok(())
    }
}

/// The degrees of freedom of the joint that links a part to its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum JointDof {
    /// The root (palm): no joint.
    Root,
    /// Flexion only (PIP, DIP, thumb IP): `base · Ry(flexion)`.
    One,
    /// Abduction then flexion (MCP, thumb TM and MCP): `base · Rz(abduction) · Ry(flexion)`.
    Two,
}

/// Which anatomical angle a joint value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AngleKind {
    /// Rotation about the palm-normal (z) axis of the joint.
    Abduction,
    /// Rotation about the lateral (y) axis of the joint.
    Flexion,
}

/// One rigid part of the hand.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandPart {
    /// `palm`, `index_proximal`, `thumb_metacarpal`, ...
    pub name: String,
    /// The finger (`index`, `middle`, `ring`, `little`, `thumb`), or `palm`.
    pub finger: String,
    /// The joint name (`mcp`, `pip`, `dip`, `tm`, `ip`), empty for the palm.
    pub joint_name: String,
    /// Parent part, `None` for the palm.
    pub parent: Option<usize>,
    /// The joint (this part's origin) in the parent part's frame, cm.
    pub joint_in_parent: P3,
    /// The fixed rotation `base` of the joint in the parent frame.
    pub base: Rot3,
    /// Degrees of freedom of the joint.
    pub dof: JointDof,
    /// Length of the bone along x, cm.
    pub length_cm: f64,
}

/// One joint angle over the sequence.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandAngle {
    /// The child part of the joint.
    pub part: usize,
    /// Abduction or flexion.
    pub kind: AngleKind,
    /// Value per frame, radians.
    pub values: Vec<f64>,
}

/// Everything the hand simulation knows.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandTruth {
    /// The 16 parts, parents before children (palm first).
    pub parts: Vec<HandPart>,
    /// Part of every point (length P).
    pub point_part: Vec<usize>,
    /// Every point in its part's frame (the calibrated hand model), cm.
    pub points_in_part: Vec<P3>,
    /// Outward surface normal of every point in its part's frame.
    pub normals_in_part: Vec<V3>,
    /// The 21 joint angles, in part order (abduction before flexion).
    pub angles: Vec<HandAngle>,
    /// `cam_from_part` rotation of every part in every frame (`[frame][part]`).
    pub cam_from_part_rot: Vec<Vec<Rot3>>,
    /// Origin of every part in the camera frame (`[frame][part]`), cm.
    pub part_origin_in_cam: Vec<Vec<P3>>,
    /// Weak-perspective scale `s_f` in pixels per cm (length F).
    pub scale_px_per_cm: Vec<f64>,
}

impl HandTruth {
    /// The truth as the pipeline's [`GroundTruth`], for evaluate: one component per part, the
    /// camera frame as w (`w_from_part` = `cam_from_part`), every point's model coordinates
    /// and normal. The hand's joints are left out (`joints` empty): a 2-DOF joint is not one
    /// revolute axis, and the angles are scored by the hand experiment instead.
    pub fn ground_truth(&self) -> GroundTruth {
        let components = self
            .parts
            .iter()
            .enumerate()
            .map(|(k, p)| ComponentTruth {
                name: p.name.clone(),
                parent: p.parent,
                joint: None,
                part: k,
            })
            .collect();
        let parts = self
            .parts
            .iter()
            .enumerate()
            .map(|(k, p)| PartTruth {
                name: p.name.clone(),
                components: vec![k],
                parent: p.parent,
                joint: None,
            })
            .collect();
        let w_from_part = self
            .cam_from_part_rot
            .iter()
            .zip(&self.part_origin_in_cam)
            .map(|(rots, origins)| {
                rots.iter()
                    .zip(origins)
                    .map(|(r, o)| Iso3::from_parts(Translation3::from(o.coords), *r))
                    .collect()
            })
            .collect();
        GroundTruth {
            components,
            joints: Vec::new(),
            parts,
            root_part: 0,
            point_component: self.point_part.clone(),
            point_part: self.point_part.clone(),
            point_face: Vec::new(),
            point_normal_in_part: self.normals_in_part.clone(),
            points_in_part: Some(self.points_in_part.clone()),
            w_from_part: Some(w_from_part),
            outliers: Vec::new(),
            noise_px: None,
            w_from_cam: None,
            slides: vec![],
            drifting: vec![],
            redetected: vec![],
        }
    }
}

/// Output of [`simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct HandOutput {
    /// Affine tracks (no cameras): F × P pixels with a mask.
    pub observations: Observations,
    /// The truth.
    pub truth: HandTruth,
}

fn rz(a: f64) -> Rot3 {
    Rot3::from_axis_angle(&V3::z_axis(), a)
}
fn ry(a: f64) -> Rot3 {
    Rot3::from_axis_angle(&V3::y_axis(), a)
}

/// The joint rotation `base · Rz(abduction) · Ry(flexion)` of a part (abduction ignored for
/// a 1-DOF joint).
pub fn joint_rotation(part: &HandPart, abduction: f64, flexion: f64) -> Rot3 {
    match part.dof {
        JointDof::Root => Rot3::identity(),
        JointDof::One => part.base * ry(flexion),
        JointDof::Two => part.base * rz(abduction) * ry(flexion),
    }
}

/// The 16 parts of the nominal hand (palm first, then per finger proximal → distal).
pub fn hand_parts() -> Vec<HandPart> {
    let mut parts = vec![HandPart {
        name: "palm".into(),
        finger: "palm".into(),
        joint_name: String::new(),
        parent: None,
        joint_in_parent: P3::origin(),
        base: Rot3::identity(),
        dof: JointDof::Root,
        length_cm: 9.0,
    }];
    // (finger, MCP y on the palm's distal edge, three bone lengths)
    let fingers = [
        ("index", 2.7, [4.4, 2.6, 2.0]),
        ("middle", 0.9, [4.8, 3.0, 2.2]),
        ("ring", -0.9, [4.5, 2.9, 2.1]),
        ("little", -2.7, [3.6, 2.1, 1.9]),
    ];
    let names = ["proximal", "medial", "distal"];
    let joints = ["mcp", "pip", "dip"];
    for (finger, y, lengths) in fingers {
        for k in 0..3 {
            let parent = if k == 0 { 0 } else { parts.len() - 1 };
            let joint_in_parent = if k == 0 {
                P3::new(9.0, y, 0.0)
            } else {
                P3::new(lengths[k - 1], 0.0, 0.0)
            };
            parts.push(HandPart {
                name: format!("{finger}_{}", names[k]),
                finger: finger.into(),
                joint_name: joints[k].into(),
                parent: Some(parent),
                joint_in_parent,
                base: Rot3::identity(),
                dof: if k == 0 { JointDof::Two } else { JointDof::One },
                length_cm: lengths[k],
            });
        }
    }
    let thumb = [
        ("thumb_metacarpal", "tm", 4.5, JointDof::Two),
        ("thumb_proximal", "mcp", 3.2, JointDof::Two),
        ("thumb_distal", "ip", 2.8, JointDof::One),
    ];
    for (k, (name, joint, len, dof)) in thumb.into_iter().enumerate() {
        let (parent, joint_in_parent, base) = if k == 0 {
            (
                0,
                P3::new(1.5, 3.3, -0.4),
                rz(0.9) * Rot3::from_axis_angle(&V3::x_axis(), -0.6),
            )
        } else {
            (
                parts.len() - 1,
                P3::new(thumb[k - 1].2, 0.0, 0.0),
                Rot3::identity(),
            )
        };
        parts.push(HandPart {
            name: name.into(),
            finger: "thumb".into(),
            joint_name: joint.into(),
            parent: Some(parent),
            joint_in_parent,
            base,
            dof,
            length_cm: len,
        });
    }
    parts
}

/// Anatomical range (lo, hi) in degrees of an angle of a part.
fn angle_range_deg(part: &HandPart, kind: AngleKind) -> (f64, f64) {
    match (part.finger.as_str(), part.joint_name.as_str(), kind) {
        ("thumb", "tm", AngleKind::Abduction) => (-10.0, 25.0),
        ("thumb", "tm", AngleKind::Flexion) => (-5.0, 30.0),
        ("thumb", "mcp", AngleKind::Abduction) => (-5.0, 10.0),
        ("thumb", "mcp", AngleKind::Flexion) => (0.0, 50.0),
        ("thumb", _, _) => (0.0, 60.0),
        (_, "mcp", AngleKind::Abduction) => (-12.0, 12.0),
        (_, "mcp", AngleKind::Flexion) => (0.0, 70.0),
        (_, "pip", _) => (0.0, 90.0),
        _ => (0.0, 55.0),
    }
}

/// Feature points (and outward normals) of one part in its frame.
fn sample_part_points(part: &HandPart, n: usize, rng: &mut ChaCha8Rng) -> Vec<(P3, V3)> {
    loop {
        let pts: Vec<(P3, V3)> = (0..n)
            .map(|_| {
                if part.dof == JointDof::Root {
                    // the palm slab: x in [0.5, 8.5], y in [-3.8, 3.8]; its two faces arch
                    // across the hand (z = ±g(y), g = 1 + 0.5 (1 − (y / 3.8)²), the
                    // transverse metacarpal arch), so the points one face shows are not
                    // coplanar; and the rims at y = ±4
                    let x = rng.random_range(0.5..8.5);
                    let y = rng.random_range(-3.8..3.8);
                    if rng.random_range(0.0..1.0) < 0.8 {
                        let s: f64 = if rng.random_range(0.0..1.0) < 0.5 {
                            1.0
                        } else {
                            -1.0
                        };
                        let (a, b): (f64, f64) = (0.5, 3.8);
                        let g = 1.0 + a * (1.0 - (y / b).powi(2));
                        let dg = -2.0 * a * y / (b * b);
                        (P3::new(x, y, s * g), V3::new(0.0, -dg, s).normalize())
                    } else {
                        let s: f64 = if rng.random_range(0.0..1.0) < 0.5 {
                            1.0
                        } else {
                            -1.0
                        };
                        let z = rng.random_range(-1.0..1.0);
                        (P3::new(x, 4.0 * s, z), V3::new(0.0, s, 0.0))
                    }
                } else {
                    let r = 0.8;
                    let x = rng.random_range(0.1..0.9) * part.length_cm;
                    let a = rng.random_range(0.0..std::f64::consts::TAU);
                    let nrm = V3::new(0.0, a.cos(), a.sin());
                    (P3::new(x, r * a.cos(), r * a.sin()), nrm)
                }
            })
            .collect();
        // non-coplanar: smallest principal spread at least 0.25 cm
        let c = pts.iter().fold(V3::zeros(), |acc, (p, _)| acc + p.coords) / n as f64;
        let mut cov = nalgebra::Matrix3::zeros();
        for (p, _) in &pts {
            let d = p.coords - c;
            cov += d * d.transpose();
        }
        let ev = (cov / n as f64).symmetric_eigenvalues();
        if ev.min() > 0.25 * 0.25 {
            return pts;
        }
    }
}

/// Half-cosine blend from `a` to `b` through `t ∈ [0, 1]` with a bump toward `c` in between.
fn smooth_curve(a: f64, b: f64, c: f64, t: f64) -> f64 {
    let s = 0.5 - 0.5 * (std::f64::consts::PI * t).cos();
    let bump = (std::f64::consts::PI * t).sin();
    a + (b - a) * s + (c - 0.5 * (a + b)) * bump * bump
}

/// Simulates the hand sequence.
pub fn simulate(params: &HandParams) -> Result<HandOutput, HandError> {
    params.validate()?;
    let parts = hand_parts();
    let frames = params.frames;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);

    // points of the calibrated model
    let mut point_part = Vec::new();
    let mut points_in_part = Vec::new();
    let mut normals_in_part = Vec::new();
    for (k, part) in parts.iter().enumerate() {
        for (p, n) in sample_part_points(part, params.points_per_part, &mut rng) {
            point_part.push(k);
            points_in_part.push(p);
            normals_in_part.push(n);
        }
    }

    // joint curves
    let mut angles = Vec::new();
    for (k, part) in parts.iter().enumerate() {
        let kinds: &[AngleKind] = match part.dof {
            JointDof::Root => &[],
            JointDof::One => &[AngleKind::Flexion],
            JointDof::Two => &[AngleKind::Abduction, AngleKind::Flexion],
        };
        for &kind in kinds {
            let (lo, hi) = angle_range_deg(part, kind);
            let mut draw = || rng.random_range(lo..hi).to_radians();
            let (a, b, c) = (draw(), draw(), draw());
            let values = (0..frames)
                .map(|f| smooth_curve(a, b, c, f as f64 / (frames - 1) as f64))
                .collect();
            angles.push(HandAngle {
                part: k,
                kind,
                values,
            });
        }
    }
    // global pose: palm faces the camera (palm z toward −z_cam), turns up to ±35° on 3 axes
    let g: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
    let facing = Rot3::from_axis_angle(&V3::x_axis(), std::f64::consts::PI)
        * Rot3::from_axis_angle(&V3::z_axis(), -std::f64::consts::FRAC_PI_2);

    let mut cam_from_part_rot = Vec::with_capacity(frames);
    let mut part_origin_in_cam = Vec::with_capacity(frames);
    let mut scale = Vec::with_capacity(frames);
    let points = point_part.len();
    let mut tracks = TrajectoryMatrix::new(frames, points);
    for f in 0..frames {
        let t = f as f64 / (frames - 1) as f64;
        let amp = 35f64.to_radians();
        let glob = Rot3::from_euler_angles(
            amp * (g[0] * t + 0.3 * g[3] * (3.0 * t).sin()),
            amp * (g[1] * t - 0.5 * (1.0 - g[4]) * t * t),
            amp * (g[2] * t + 0.3 * (2.0 * t).sin()),
        );
        let cam_from_palm = glob * facing;
        let palm_in_cam = P3::new(
            -4.0 + 2.0 * g[5] * t,
            1.0 * (2.0 * t).sin(),
            params.distance_cm + 4.0 * t,
        );
        // forward kinematics
        let mut rots: Vec<Rot3> = Vec::with_capacity(parts.len());
        let mut origins: Vec<P3> = Vec::with_capacity(parts.len());
        for (k, part) in parts.iter().enumerate() {
            match part.parent {
                None => {
                    rots.push(cam_from_palm);
                    origins.push(palm_in_cam);
                }
                Some(p) => {
                    let value = |kind| {
                        angles
                            .iter()
                            .find(|a| a.part == k && a.kind == kind)
                            .map_or(0.0, |a| a.values[f])
                    };
                    let rel = joint_rotation(
                        part,
                        value(AngleKind::Abduction),
                        value(AngleKind::Flexion),
                    );
                    origins.push(origins[p] + rots[p] * part.joint_in_parent.coords);
                    rots.push(rots[p] * rel);
                }
            }
        }
        let s = params.focal_px / palm_in_cam.z;
        let mut noise_rng = ChaCha8Rng::seed_from_u64(params.seed);
        noise_rng.set_stream(f as u64 + 1);
        for p in 0..points {
            let k = point_part[p];
            let p_in_cam = origins[k] + rots[k] * points_in_part[p].coords;
            let n_in_cam = rots[k] * normals_in_part[p];
            let du: f64 = noise_rng.sample(StandardNormal);
            let dv: f64 = noise_rng.sample(StandardNormal);
            if params.self_occlusion && n_in_cam.z > 0.0 {
                continue;
            }
            tracks.set(
                f,
                p,
                [
                    s * p_in_cam.x + 512.0 + params.noise_px * du,
                    s * p_in_cam.y + 512.0 + params.noise_px * dv,
                ],
            );
        }
        cam_from_part_rot.push(rots);
        part_origin_in_cam.push(origins);
        scale.push(s);
    }
    let observations = Observations {
        times_s: (0..frames).map(|f| f as f64 / 30.0).collect(),
        cameras: None,
        tracks,
        point_ids: (0..points as u64).collect(),
        source: "sim:hand".into(),
    };
    Ok(HandOutput {
        observations,
        truth: HandTruth {
            parts,
            point_part,
            points_in_part,
            normals_in_part,
            angles,
            cam_from_part_rot,
            part_origin_in_cam,
            scale_px_per_cm: scale,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_has_16_parts_21_dof_and_links_its_joints() {
        let out = simulate(&HandParams::default()).unwrap();
        let t = &out.truth;
        assert_eq!(t.parts.len(), 16);
        assert_eq!(t.angles.len(), 21);
        for f in [0, 20, 37] {
            for (k, part) in t.parts.iter().enumerate() {
                if let Some(p) = part.parent {
                    let joint = t.part_origin_in_cam[f][p]
                        + t.cam_from_part_rot[f][p] * part.joint_in_parent.coords;
                    assert!((joint - t.part_origin_in_cam[f][k]).norm() < 1e-12);
                }
            }
        }
        assert_eq!(out.observations.tracks.visible_count(), 38 * 16 * 12);
    }

    #[test]
    fn ground_truth_places_every_point_where_the_camera_saw_it() {
        use asfm_types::Artifact;
        let out = simulate(&HandParams::default()).unwrap();
        let gt = out.truth.ground_truth();
        gt.validate().unwrap();
        assert_eq!(gt.parts.len(), 16);
        let s = &out.truth.scale_px_per_cm;
        for f in [0, 17, 37] {
            for p in [0, 50, 191] {
                let x = gt.point_in_w(f, p).unwrap();
                let uv = out.observations.tracks.get(f, p).unwrap();
                assert!((s[f] * x.x + 512.0 - uv[0]).abs() < 1e-9, "u of {p} in {f}");
                assert!((s[f] * x.y + 512.0 - uv[1]).abs() < 1e-9, "v of {p} in {f}");
            }
        }
    }

    #[test]
    fn self_occlusion_hides_back_faces_and_bad_params_are_named() {
        let p = HandParams {
            self_occlusion: true,
            ..HandParams::default()
        };
        let out = simulate(&p).unwrap();
        let vis = out.observations.tracks.visible_count();
        assert!(vis > 38 * 192 / 5 && vis < 38 * 192, "visible {vis}");
        let bad = HandParams {
            points_per_part: 3,
            ..HandParams::default()
        };
        let e = simulate(&bad).unwrap_err().to_string();
        assert!(e.contains("points_per_part"), "{e}");
    }
}
