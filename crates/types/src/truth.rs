//! What only the simulation (or a labels file) knows: the answer every stage is scored against.
//!
//! Nothing downstream but `evaluate` and the tests reads a [`GroundTruth`].
//!
//! Terms: a **component** is one modelled link (main body, a panel, an arm link); a **part** is
//! an effective rigid part: components joined by a fixed joint move as one and form one part.
//! The nominal satellite has 9 components, 8 joints (5 moving) and 6 parts.

use crate::geom::{Iso3, P3, V3};
use crate::model::JointKind;
use crate::{
    Artifact, ArtifactKind, FrameIdx, JointIdx, PartIdx, PointIdx, ValidationError, ensure,
};
use serde::{Deserialize, Serialize};

/// One modelled component (link).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentTruth {
    /// Human name (`main_body`, `panel_1`, `arm_link_3`, ...).
    pub name: String,
    /// The parent component, `None` for the root (main body).
    pub parent: Option<usize>,
    /// The joint linking it to its parent.
    pub joint: Option<JointIdx>,
    /// The effective part it belongs to.
    pub part: PartIdx,
}

/// One joint between two components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTruth {
    /// Human name (`joint_1` ... `joint_8`).
    pub name: String,
    /// Parent component index.
    pub parent_component: usize,
    /// Child component index.
    pub child_component: usize,
    /// Revolute, prismatic or rigid (fixed).
    pub kind: JointKind,
    /// Unit axis in the parent **part** frame.
    pub axis_in_parent: V3,
    /// A point on the axis in the parent **part** frame.
    pub location_in_parent: P3,
    /// The joint value in every frame (radians for revolute, units for prismatic; length F).
    pub angles: Vec<f64>,
    /// Whether the joint moves over the route (a fixed joint does not count as a joint of the
    /// effective model).
    pub moving: bool,
}

/// One effective rigid part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartTruth {
    /// Human name (the name of its first component).
    pub name: String,
    /// The components that form it.
    pub components: Vec<usize>,
    /// Parent part in the effective tree, `None` for the root.
    pub parent: Option<PartIdx>,
    /// The moving joint that links it to its parent part.
    pub joint: Option<JointIdx>,
}

/// A track that slid onto another feature (sim `slide_fraction`): from `frame` on, the
/// track's sightings are those of `followed` (offset kept) until that feature is lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Slide {
    /// The track (column of the observations) that slid.
    pub point: PointIdx,
    /// The first frame whose sighting follows the other feature (the switch frame).
    pub frame: FrameIdx,
    /// The model point it follows from `frame` on (a column < the scene's model points).
    pub followed: PointIdx,
}

/// The truth of a scene. Labels-only truths (from an imported labels file) leave the 3D fields
/// empty: `w_from_part` and `points_in_part` are `None` and `joints` is empty.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Components (links).
    pub components: Vec<ComponentTruth>,
    /// Joints between components.
    pub joints: Vec<JointTruth>,
    /// Effective rigid parts.
    pub parts: Vec<PartTruth>,
    /// The root part (the main body, fixed in w).
    pub root_part: PartIdx,
    /// Component of every point (length P); for labels-only truths, equal to the part.
    pub point_component: Vec<usize>,
    /// Effective part of every point (length P).
    pub point_part: Vec<PartIdx>,
    /// Face index of every point on its component (length P; empty when unknown).
    pub point_face: Vec<u32>,
    /// Outward unit normal of every point's face in its part frame (length P; empty when unknown).
    pub point_normal_in_part: Vec<V3>,
    /// Every point's position in its part's frame (length P).
    pub points_in_part: Option<Vec<P3>>,
    /// Pose of every part in every frame: `w_from_part[frame][part]`.
    pub w_from_part: Option<Vec<Vec<Iso3>>>,
    /// The sightings that are gross outliers (replaced by a random pixel), sorted.
    pub outliers: Vec<(FrameIdx, PointIdx)>,
    /// The pixel noise σ (per coordinate) of the sightings that are not outliers, when known
    /// (sim: `noise_px`). Added in artifact format version 3.
    pub noise_px: Option<f64>,
    /// The true pose of every frame's camera (length F), when known; the observations'
    /// cameras may carry pose errors (sim `pose_noise_*`, `pose_drift_*`). Added in artifact
    /// format version 2.
    pub w_from_cam: Option<Vec<Iso3>>,
    /// The tracks that slid onto another feature, sorted by track (sim `slide_fraction`); the
    /// per-point vectors describe a slid track's first piece, [`GroundTruth::sighting_part`]
    /// each sighting. Added in artifact format version 3.
    #[serde(default)]
    pub slides: Vec<Slide>,
    /// The tracks carrying a random-walk pixel drift, sorted (sim `drift_fraction`). Added in
    /// artifact format version 3.
    #[serde(default)]
    pub drifting: Vec<PointIdx>,
    /// The tracks that are a lost feature found again (sim `redetect`): (new column, the
    /// original point), sorted by new column; the per-point vectors give a new column its
    /// original point's entries. Added in artifact format version 3.
    #[serde(default)]
    pub redetected: Vec<(PointIdx, PointIdx)>,
}

impl GroundTruth {
    /// The true 3D position of point `p` in w at frame `f`, when the truth has 3D.
    pub fn point_in_w(&self, f: FrameIdx, p: PointIdx) -> Option<P3> {
        let shape = self.points_in_part.as_ref()?;
        let poses = self.w_from_part.as_ref()?;
        Some(poses[f][self.point_part[p]] * shape[p])
    }

    /// The indices of the moving joints: the joints of the effective model.
    pub fn moving_joints(&self) -> Vec<JointIdx> {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.moving)
            .map(|(i, _)| i)
            .collect()
    }

    /// The joint axis in w at frame `f` (parent part's rotation applied to the axis).
    pub fn joint_axis_in_w(&self, j: JointIdx, f: FrameIdx) -> Option<V3> {
        let poses = self.w_from_part.as_ref()?;
        let joint = &self.joints[j];
        let parent_part = self.components[joint.parent_component].part;
        Some(poses[f][parent_part].rotation * joint.axis_in_parent)
    }

    /// A point on the joint axis in w at frame `f`.
    pub fn joint_location_in_w(&self, j: JointIdx, f: FrameIdx) -> Option<P3> {
        let poses = self.w_from_part.as_ref()?;
        let joint = &self.joints[j];
        let parent_part = self.components[joint.parent_component].part;
        Some(poses[f][parent_part] * joint.location_in_parent)
    }

    /// The true part of the sighting of track `p` in frame `f`: the followed point's part from
    /// a slide's switch frame on, else `point_part[p]`.
    pub fn sighting_part(&self, f: FrameIdx, p: PointIdx) -> PartIdx {
        match self.slides.binary_search_by_key(&p, |s| s.point) {
            Ok(i) if f >= self.slides[i].frame => self
                .point_part
                .get(self.slides[i].followed)
                .copied()
                .unwrap_or(self.point_part[p]),
            _ => self.point_part[p],
        }
    }

    /// The part every track is scored as: `point_part`, except that a slid track takes the
    /// part of the majority of its sightings in `tracks` (the first piece's on a tie).
    pub fn scored_parts(&self, tracks: &crate::TrajectoryMatrix) -> Vec<PartIdx> {
        let mut parts = self.point_part.clone();
        for s in &self.slides {
            if s.point >= parts.len() || s.point >= tracks.points() {
                continue;
            }
            let seen = tracks.track(s.point);
            let after = seen.iter().filter(|(f, _)| *f >= s.frame).count();
            if 2 * after > seen.len() {
                parts[s.point] = self.sighting_part(s.frame, s.point);
            }
        }
        parts
    }

    /// Number of points P.
    pub fn points(&self) -> usize {
        self.point_part.len()
    }

    /// Number of frames F, when the truth has motion.
    pub fn frames(&self) -> Option<usize> {
        self.w_from_part.as_ref().map(|w| w.len())
    }
}

impl Artifact for GroundTruth {
    const KIND: ArtifactKind = ArtifactKind::Truth;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        let p = self.point_part.len();
        let nparts = self.parts.len();
        let ncomp = self.components.len();
        ensure(
            self.root_part < nparts.max(1),
            k,
            || "root_part".into(),
            || format!("{} is not one of the {nparts} parts", self.root_part),
        )?;
        ensure(
            self.point_component.len() == p,
            k,
            || "point_component".into(),
            || {
                format!(
                    "has {} entries, point_part has {p}",
                    self.point_component.len()
                )
            },
        )?;
        for (i, &part) in self.point_part.iter().enumerate() {
            ensure(
                part < nparts,
                k,
                || format!("point_part[{i}]"),
                || format!("names part {part} but there are {nparts}"),
            )?;
        }
        for (i, &c) in self.point_component.iter().enumerate() {
            ensure(
                c < ncomp.max(nparts),
                k,
                || format!("point_component[{i}]"),
                || format!("names component {c} but there are {ncomp}"),
            )?;
        }
        for (i, c) in self.components.iter().enumerate() {
            ensure(
                c.part < nparts,
                k,
                || format!("components[{i}].part"),
                || format!("names part {} of {nparts}", c.part),
            )?;
            if let Some(par) = c.parent {
                ensure(
                    par < ncomp && par != i,
                    k,
                    || format!("components[{i}].parent"),
                    || format!("names component {par} of {ncomp}"),
                )?;
            }
            if let Some(j) = c.joint {
                ensure(
                    j < self.joints.len(),
                    k,
                    || format!("components[{i}].joint"),
                    || format!("names joint {j} of {}", self.joints.len()),
                )?;
            }
        }
        for (i, part) in self.parts.iter().enumerate() {
            if let Some(par) = part.parent {
                ensure(
                    par < nparts && par != i,
                    k,
                    || format!("parts[{i}].parent"),
                    || format!("names part {par} of {nparts}"),
                )?;
            }
        }
        let frames = self.w_from_part.as_ref().map(|w| w.len());
        for (i, j) in self.joints.iter().enumerate() {
            ensure(
                j.parent_component < ncomp && j.child_component < ncomp,
                k,
                || format!("joints[{i}]"),
                || "names a component that does not exist".into(),
            )?;
            ensure(
                (j.axis_in_parent.norm() - 1.0).abs() < 1e-9,
                k,
                || format!("joints[{i}].axis_in_parent"),
                || "must be a unit vector".into(),
            )?;
            if let Some(f) = frames {
                ensure(
                    j.angles.len() == f,
                    k,
                    || format!("joints[{i}].angles"),
                    || format!("has {} entries for {f} frames", j.angles.len()),
                )?;
            }
        }
        if let Some(shape) = &self.points_in_part {
            ensure(
                shape.len() == p,
                k,
                || "points_in_part".into(),
                || format!("has {} entries for {p} points", shape.len()),
            )?;
        }
        if let Some(w) = &self.w_from_part {
            for (f, row) in w.iter().enumerate() {
                ensure(
                    row.len() == nparts,
                    k,
                    || format!("w_from_part[{f}]"),
                    || format!("has {} poses for {nparts} parts", row.len()),
                )?;
            }
        }
        ensure(
            self.point_face.is_empty() || self.point_face.len() == p,
            k,
            || "point_face".into(),
            || "must be empty or one per point".into(),
        )?;
        ensure(
            self.point_normal_in_part.is_empty() || self.point_normal_in_part.len() == p,
            k,
            || "point_normal_in_part".into(),
            || "must be empty or one per point".into(),
        )?;
        for (n, &(f, pt)) in self.outliers.iter().enumerate() {
            ensure(
                pt < p && frames.is_none_or(|fr| f < fr),
                k,
                || format!("outliers[{n}]"),
                || format!("({f}, {pt}) is outside the scene"),
            )?;
        }
        for (n, sl) in self.slides.iter().enumerate() {
            ensure(
                sl.point < p
                    && sl.followed < p
                    && sl.followed != sl.point
                    && frames.is_none_or(|fr| sl.frame < fr)
                    && (n == 0 || self.slides[n - 1].point < sl.point),
                k,
                || format!("slides[{n}]"),
                || format!("{sl:?} is outside the scene or out of order"),
            )?;
        }
        for (n, &d) in self.drifting.iter().enumerate() {
            ensure(
                d < p && (n == 0 || self.drifting[n - 1] < d),
                k,
                || format!("drifting[{n}]"),
                || format!("{d} is outside the scene or out of order"),
            )?;
        }
        for (n, &(c, o)) in self.redetected.iter().enumerate() {
            ensure(
                c < p && o < c && (n == 0 || self.redetected[n - 1].0 < c),
                k,
                || format!("redetected[{n}]"),
                || format!("({c}, {o}) is outside the scene or out of order"),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let moving = self.moving_joints().len();
        vec![
            format!(
                "components: {}, parts: {}, joints: {} ({} moving)",
                self.components.len(),
                self.parts.len(),
                self.joints.len(),
                moving
            ),
            format!("points: {}", self.points()),
            format!(
                "frames: {}",
                self.frames()
                    .map_or("none (labels only)".into(), |f| f.to_string())
            ),
            format!("gross outlier sightings: {}", self.outliers.len()),
            format!(
                "slid tracks: {}, drifting tracks: {}, redetected tracks: {}",
                self.slides.len(),
                self.drifting.len(),
                self.redetected.len()
            ),
        ]
    }
}
