//! # asfm-sim: stage 0, the camera simulation and test oracle
//!
//! **Takes** nothing but its [`Params`]; **gives** an [`Output`] with the
//! [`asfm_types::Observations`] a real inspector would have (camera poses, intrinsics, times,
//! Sun directions, the F × P tracks with their mask) and the [`asfm_types::GroundTruth`]
//! (component, part, face and normal of every point, the kinematic tree, joint axes, locations
//! and angles per frame, every part's pose per frame, the gross outliers). Nothing downstream
//! but evaluate and the tests reads the truth. [`Output::counts`] says why pairs were not seen
//! (back-facing, unlit, faded, occluded, shadowed, ...), for reports; [`summary()`] gives the
//! numbers `asfm run --until sim` prints.
//!
//! **Implements** seed 001 section 2 ("Simulation set-up"): the nominal satellite (main body,
//! two panels on joints 1, 2, a six-link arm on joints 3-8; joints 1, 2 from −1.26 to
//! 1.26 rad, joints 3, 5, 6 from −0.94 to 0.94 rad, 4, 7, 8 fixed), a geostationary primary at
//! equinox with the Sun in the orbit plane turning once per orbit in the Hill frame, the 2 × 1
//! NMC and the one-hour fly-by phased by the illumination offset θ, visibility with facing,
//! lighting, occlusion and shadowing, error-function fading around 90°, and a pinhole camera.
//!
//! **Our choices** where the seed is silent (all are params; see `docs/method/sim.md`):
//! - link sizes, joint axes and locations ([`Satellite::nominal`]): about 2 × 10 × 9.8 units;
//!   the panel axes point outward along the booms so the two panels turn in opposite senses;
//! - NMC semi-axis a = 25 (range 25-50), fly-by at range 30 over ±60 in-track, camera looking
//!   at (0, 0, 3.4) with f = 1 800 px on a 1 024 × 1 024 image;
//! - 2 000 points, the arm links three times as dense as the body and panels; σ = 0.5 px noise,
//!   no gross outliers by default;
//! - the fade `½ erfc((α − 80°)/(√2 · 4°))` of the camera and Sun incidence angles, multiplied,
//!   against a per-point threshold uniform in (0, 1);
//! - joint angles go linearly in the frame index from the first to the last frame, unless a
//!   joint's [`Profile`] says otherwise (sinusoid, stop-and-go, a window of the pass);
//! - a family of random satellites ([`generator`], `satellite = "random"` with
//!   `satellite_seed`): bus, 0-4 panels on 1- or 2-axis drives, an arm of 2-5 links, an
//!   azimuth-elevation dish, a hinged boom, tilted axes, fixed joints, checked against
//!   collisions and the field of view.
//!
//! **Determinism.** Points and thresholds come from ChaCha8 stream 0 of `seed`; the noise and
//! outliers of frame f from stream f + 1, so frames run in parallel (rayon) and the output is
//! identical for any thread count; the tracker defects ([`defects`]: slides, drift,
//! re-detection, all off by default) from their own stream, after the frames.
//!
//! ```
//! use asfm_sim::{run, summary, Input, Params, Route};
//! let params = Params { frames: 10, points: 300, route: Route::Flyby, ..Params::default() };
//! let out = run(&Input::default(), &params, &asfm_types::NoProgress).unwrap();
//! assert_eq!(out.observations.frames(), 10);
//! assert_eq!(out.truth.parts.len(), 6);
//! let s = summary(&out.observations, &out.truth);
//! assert!(s.visible_fraction > 0.05);
//! ```
#![deny(missing_docs)]

pub mod defects;
pub mod generator;
pub mod hand;
pub mod params;
pub mod points;
pub mod route;
pub mod satellite;
pub mod summary;
pub mod visibility;

pub use params::{
    BoxSpec, CameraKnowledge, ComponentSpec, JointSpec, JointType, Params, PoseErrorKind, Profile,
    Projection, Route, Satellite,
};
pub use summary::{PartVisibility, SimSummary, summary};

use asfm_types::geom::{P3, V3};
use asfm_types::model::JointKind;
use asfm_types::{
    Camera, ComponentTruth, GroundTruth, Intrinsics, JointTruth, Observations, PartTruth, Progress,
    TrajectoryMatrix,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use satellite::{FACES_PER_BOX, Kinematics};
use std::marker::PhantomData;
use visibility::{Fade, FrameScene, sight};
pub use visibility::{Sighting, SightingCounts};

/// Bump when the output changes for the same params.
pub const STAGE_VERSION: u32 = 2;

/// The artifacts sim reads: none (it is the first stage).
#[derive(Debug, Clone, Copy, Default)]
pub struct Input<'a> {
    _none: PhantomData<&'a ()>,
}

/// What sim gives: the inspector's observations and the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Cameras, times, Sun directions and the tracks (`observations.asfm`).
    pub observations: Observations,
    /// Everything else (`truth.asfm`).
    pub truth: GroundTruth,
    /// Why the (frame, point) pairs were or were not seen (diagnostics for reports; not an
    /// artifact).
    pub counts: SightingCounts,
}

/// Errors of the sim stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter makes no sense.
    #[error("sim: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field path, e.g. `frames` or `satellite.joints[2].axis`.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The random satellite could not be drawn within its bounded retries.
    #[error("sim: satellite_seed {seed}: {problem}")]
    Generator {
        /// The satellite seed.
        seed: u64,
        /// What failed.
        problem: String,
    },
    /// The route puts the camera where no pose can be built.
    #[error("sim: frame {frame}: degenerate camera: {problem}")]
    DegenerateCamera {
        /// The frame.
        frame: usize,
        /// What is wrong.
        problem: String,
    },
}

/// The intrinsics of `params`: fx = fy = focal, principal point at the image center.
pub fn intrinsics(params: &Params) -> Intrinsics {
    Intrinsics {
        fx: params.focal_px,
        fy: params.focal_px,
        cx: 0.5 * params.image_width as f64,
        cy: 0.5 * params.image_height as f64,
        width: params.image_width,
        height: params.image_height,
    }
}

/// The cameras of the route, one per frame.
pub fn cameras(params: &Params) -> Result<Vec<Camera>, Error> {
    let look_at = P3::from(params.look_at);
    let intr = intrinsics(params);
    (0..params.frames)
        .map(|f| {
            let s = route::sample(params, route::frame_time(params, f));
            Ok(Camera {
                time_s: s.time_s,
                w_from_cam: route::camera_pose(f, &s, &look_at)?,
                intrinsics: intr,
                sun_in_w: Some(s.sun_in_w),
                pose_prior: None,
            })
        })
        .collect()
}

/// The ChaCha8 stream of the pose errors (after every frame's stream).
const POSE_STREAM: u64 = u64::MAX - 1;

/// The cameras of the observations: the true ones with the pose errors of `params`
/// (per-frame noise plus a random walk), each with its prior: the per-frame variance
/// σ_noise² and the walk's variance so far, σ_drift² · f / (F − 1), per axis (all zero =
/// exact). The errors
/// come from their own ChaCha8 stream, so the tracks are the same with and without them.
pub fn cameras_with_pose_errors(params: &Params, true_cams: &[Camera]) -> Vec<Camera> {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    rng.set_stream(POSE_STREAM);
    let frames = true_cams.len();
    let steps = frames.saturating_sub(1).max(1) as f64;
    let mut noise = [params.pose_noise_deg.to_radians(), params.pose_noise_units];
    let mut drift = [params.pose_drift_deg.to_radians(), params.pose_drift_units];
    if params.pose_error_kind == PoseErrorKind::Drift {
        // Independent walks add in variance.
        for k in 0..2 {
            drift[k] = drift[k].hypot(noise[k]);
            noise[k] = 0.0;
        }
    }
    let mut walk = [V3::zeros(), V3::zeros()];
    let mut normal = || -> V3 {
        V3::new(
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        )
    };
    true_cams
        .iter()
        .enumerate()
        .map(|(f, cam)| {
            // Draws are made whatever the sigmas, so a seed gives the same errors at any level.
            let step = [normal(), normal()];
            let white = [normal(), normal()];
            if f > 0 {
                for k in 0..2 {
                    walk[k] += step[k] * (drift[k] / steps.sqrt());
                }
            }
            let err: Vec<V3> = (0..2).map(|k| white[k] * noise[k] + walk[k]).collect();
            // The prior states both parts: the per-frame variance and the walk's so far.
            let mut covariance = [[0.0; 6]; 6];
            let mut walked = [[0.0; 6]; 6];
            for i in 0..6 {
                covariance[i][i] = noise[i / 3].powi(2);
                walked[i][i] = drift[i / 3].powi(2) * f as f64 / steps;
            }
            // The prior's convention: R_true = exp([e]×) R_given, C_true = C_given + e_C.
            let rotation =
                asfm_types::geom::Rot3::from_scaled_axis(-err[0]) * cam.w_from_cam.rotation;
            let center = cam.w_from_cam.translation.vector - err[1];
            Camera {
                w_from_cam: asfm_types::geom::Iso3::from_parts(center.into(), rotation),
                pose_prior: Some(asfm_types::PosePrior {
                    covariance,
                    drift: walked,
                }),
                ..cam.clone()
            }
        })
        .collect()
}

/// The per-frame stream of ChaCha8 for noise and outliers (stream 0 is the points).
fn frame_rng(seed: u64, frame: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(frame as u64 + 1);
    rng
}

/// Runs the simulation.
pub fn run(_input: &Input<'_>, params: &Params, progress: &dyn Progress) -> Result<Output, Error> {
    params.validate()?;
    let sat = &params.satellite;
    let kin = Kinematics::new(params)?;
    let model_points = points::sample_points(sat, params.points, params.seed)?;
    let cams = cameras(params)?;
    let frames = params.frames;
    let npts = model_points.len();
    let fade = Fade {
        mid_rad: params.fade_center_deg.to_radians(),
        width_rad: params.fade_width_deg.to_radians(),
    };
    let intr = intrinsics(params);
    // The weak-perspective depth of every frame: that of `look_at`.
    let look_at = P3::from(params.look_at);
    let z_ref: Vec<f64> = cams
        .iter()
        .map(|c| c.w_from_cam.inverse_transform_point(&look_at).z.max(1e-9))
        .collect();

    progress.start("sim: visibility", frames as u64);
    let mut uv = vec![[0.0, 0.0]; frames * npts];
    let mut visible = vec![false; frames * npts];
    // The noiseless pixels, which the tracker defects need (a slid track follows another
    // feature's projection).
    let mut clean = vec![[0.0, 0.0]; frames * npts];
    let per_frame: Vec<(Vec<usize>, SightingCounts)> = uv
        .par_chunks_mut(npts)
        .zip(visible.par_chunks_mut(npts))
        .zip(clean.par_chunks_mut(npts))
        .enumerate()
        .map(|(f, ((uv_row, vis_row), clean_row))| {
            let cam = &cams[f];
            let occluders = kin.occluders_in_w(f);
            let scene = FrameScene {
                camera: cam,
                sun_in_w: cam.sun_in_w.unwrap_or_else(V3::x),
                occluders_in_w: &occluders,
                fade,
            };
            let poses = &kin.w_from_comp[f];
            let mut rng = frame_rng(params.seed, f);
            let mut outliers = Vec::new();
            let mut counts = SightingCounts::default();
            for (p, mp) in model_points.iter().enumerate() {
                let pose = &poses[mp.component];
                let p_in_w = pose * mp.p_in_comp;
                let n_in_w = pose.rotation * mp.n_in_comp;
                let own = mp.component * FACES_PER_BOX + mp.face;
                let sighting = sight(&scene, &p_in_w, &n_in_w, own, mp.threshold);
                counts.add(&sighting);
                let Some(px) = sighting.pixel() else {
                    continue;
                };
                let px = match params.projection {
                    Projection::Perspective => px,
                    Projection::Affine => {
                        let pc = cam.w_from_cam.inverse_transform_point(&p_in_w);
                        [
                            intr.cx + intr.fx * pc.x / z_ref[f],
                            intr.cy + intr.fy * pc.y / z_ref[f],
                        ]
                    }
                };
                clean_row[p] = px;
                let du: f64 = rng.sample(StandardNormal);
                let dv: f64 = rng.sample(StandardNormal);
                let gross: f64 = rng.random();
                let pixel = if gross < params.outlier_fraction {
                    outliers.push(p);
                    [
                        rng.random::<f64>() * intr.width as f64,
                        rng.random::<f64>() * intr.height as f64,
                    ]
                } else {
                    [px[0] + params.noise_px * du, px[1] + params.noise_px * dv]
                };
                uv_row[p] = pixel;
                vis_row[p] = true;
            }
            progress.advance(1);
            (outliers, counts)
        })
        .collect();
    let counts = per_frame
        .iter()
        .fold(SightingCounts::default(), |a, (_, c)| a.merged(*c));
    let mut outliers_per_frame: Vec<Vec<usize>> = per_frame.into_iter().map(|(o, _)| o).collect();
    progress.finish();

    let (uv, visible, record) = if defects::any(params) {
        let mut outlier = vec![false; frames * npts];
        for (f, ps) in outliers_per_frame.iter().enumerate() {
            for &p in ps {
                outlier[f * npts + p] = true;
            }
        }
        let mut t = defects::Tracks {
            frames,
            points: npts,
            uv,
            visible,
            outlier,
        };
        let record = defects::apply(params, &mut t, &clean);
        outliers_per_frame = (0..frames)
            .map(|f| {
                (0..t.points)
                    .filter(|&p| t.outlier[f * t.points + p])
                    .collect()
            })
            .collect();
        (t.uv, t.visible, record)
    } else {
        let record = defects::Record {
            origin: (0..npts).collect(),
            ..Default::default()
        };
        (uv, visible, record)
    };
    drop(clean);
    let columns = record.origin.len();
    let tracks = TrajectoryMatrix::from_parts(frames, columns, uv, visible).ok_or_else(|| {
        Error::InvalidParam {
            field: "points".into(),
            problem: "internal size mismatch".into(),
        }
    })?;
    let given = cameras_with_pose_errors(params, &cams);
    let true_poses = cams.iter().map(|c| c.w_from_cam).collect();
    let observations = Observations {
        times_s: cams.iter().map(|c| c.time_s).collect(),
        cameras: match params.camera {
            CameraKnowledge::Known => Some(given),
            CameraKnowledge::Unknown => None,
        },
        tracks,
        point_ids: (0..columns as u64).collect(),
        source: match (params.camera, params.projection) {
            (CameraKnowledge::Known, Projection::Perspective) => {
                format!("sim:{}", params.route.name())
            }
            (c, p) => format!(
                "sim:{} camera={} projection={}",
                params.route.name(),
                if c == CameraKnowledge::Known {
                    "known"
                } else {
                    "unknown"
                },
                if p == Projection::Affine {
                    "affine"
                } else {
                    "perspective"
                }
            ),
        },
    };
    let mut truth = build_truth(params, &kin, &model_points, &outliers_per_frame, &record);
    truth.w_from_cam = Some(true_poses);
    Ok(Output {
        observations,
        truth,
        counts,
    })
}

/// The ground truth of the scene.
fn build_truth(
    params: &Params,
    kin: &Kinematics,
    model_points: &[points::ModelPoint],
    outliers_per_frame: &[Vec<usize>],
    record: &defects::Record,
) -> GroundTruth {
    let sat = &params.satellite;
    // One entry per column of the observations: a redetected column is its original point.
    let columns: Vec<&points::ModelPoint> =
        record.origin.iter().map(|&o| &model_points[o]).collect();
    let model_points = columns.as_slice();
    let n = sat.components.len();
    let mut joint_of = vec![None; n];
    for (j, js) in sat.joints.iter().enumerate() {
        joint_of[js.child] = Some(j);
    }
    let components = sat
        .components
        .iter()
        .enumerate()
        .map(|(c, cs)| ComponentTruth {
            name: cs.name.clone(),
            parent: joint_of[c].map(|j| sat.joints[j].parent),
            joint: joint_of[c],
            part: kin.comp_part[c],
        })
        .collect();
    let joints = sat
        .joints
        .iter()
        .enumerate()
        .map(|(j, js)| {
            // Axis and location are given in the parent component frame; the truth keeps them
            // in the parent part frame.
            let part_from_parent = &kin.part_from_comp[js.parent];
            let axis = V3::from(js.axis).normalize();
            JointTruth {
                name: js.name.clone(),
                parent_component: js.parent,
                child_component: js.child,
                kind: match js.kind {
                    JointType::Revolute => JointKind::Revolute,
                    JointType::Prismatic => JointKind::Prismatic,
                },
                axis_in_parent: (part_from_parent.rotation * axis).normalize(),
                location_in_parent: part_from_parent * P3::from(js.location),
                angles: kin.angles[j].clone(),
                moving: js.moving(),
            }
        })
        .collect();
    let parts = kin
        .part_components
        .iter()
        .map(|cs| {
            let first = cs[0];
            let j = joint_of[first];
            PartTruth {
                name: sat.components[first].name.clone(),
                components: cs.clone(),
                parent: j.map(|j| kin.comp_part[sat.joints[j].parent]),
                joint: j,
            }
        })
        .collect();
    let point_part: Vec<usize> = model_points
        .iter()
        .map(|m| kin.comp_part[m.component])
        .collect();
    let mut outliers: Vec<(usize, usize)> = outliers_per_frame
        .iter()
        .enumerate()
        .flat_map(|(f, ps)| ps.iter().map(move |&p| (f, p)))
        .collect();
    outliers.sort_unstable();
    GroundTruth {
        components,
        joints,
        parts,
        root_part: 0,
        point_component: model_points.iter().map(|m| m.component).collect(),
        point_part,
        point_face: model_points.iter().map(|m| m.face as u32).collect(),
        point_normal_in_part: model_points
            .iter()
            .map(|m| kin.part_from_comp[m.component].rotation * m.n_in_comp)
            .collect(),
        points_in_part: Some(
            model_points
                .iter()
                .map(|m| kin.part_from_comp[m.component] * m.p_in_comp)
                .collect(),
        ),
        w_from_part: Some(kin.w_from_part()),
        outliers,
        noise_px: Some(params.noise_px),
        w_from_cam: None,
        slides: record.slides.clone(),
        drifting: record.drifting.clone(),
        redetected: record.redetected.clone(),
    }
}
