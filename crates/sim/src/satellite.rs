//! The articulated satellite: component poses per frame, effective parts, faces and points.
//!
//! Every component frame coincides with w at the home pose (all joint angles 0). A joint turns
//! its child about the axis line through `location` along `axis` (both in the parent
//! component frame), so `w_from_child = w_from_parent ∘ T(location) ∘ R(axis, angle) ∘
//! T(−location)`. Components joined by a fixed joint form one effective part whose frame is
//! the frame of its first (root-most) component.

use crate::{Error, JointSpec, JointType, Params, Satellite};
use asfm_types::geom::{Iso3, P3, Rot3, V3};
use nalgebra::{Translation3, Unit};

/// The six faces of a box, in order: −x, +x, −y, +y, −z, +z. Face `k` has outward normal
/// `±e_(k/2)` (minus for even k).
pub const FACES_PER_BOX: usize = 6;

/// A rectangle in 3D: the face of a box, used as an occluder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Center.
    pub center: P3,
    /// Outward unit normal.
    pub normal: V3,
    /// First in-plane unit axis.
    pub u: V3,
    /// Second in-plane unit axis.
    pub v: V3,
    /// Half length along `u`.
    pub half_u: f64,
    /// Half length along `v`.
    pub half_v: f64,
}

impl Rect {
    /// Moves the rectangle by a rigid transform.
    pub fn transformed(&self, a_from_b: &Iso3) -> Rect {
        Rect {
            center: a_from_b * self.center,
            normal: a_from_b.rotation * self.normal,
            u: a_from_b.rotation * self.u,
            v: a_from_b.rotation * self.v,
            half_u: self.half_u,
            half_v: self.half_v,
        }
    }

    /// Whether the ray `origin + t dir` meets the rectangle for some `t` in `(t_min, t_max)`.
    /// Both sides of the rectangle block.
    #[inline]
    pub fn blocks(&self, origin: &P3, dir: &V3, t_min: f64, t_max: f64) -> bool {
        let denom = self.normal.dot(dir);
        if denom.abs() < 1e-14 {
            return false;
        }
        let t = self.normal.dot(&(self.center - origin)) / denom;
        if !(t > t_min && t < t_max) {
            return false;
        }
        let q = origin + dir * t - self.center;
        q.dot(&self.u).abs() <= self.half_u && q.dot(&self.v).abs() <= self.half_v
    }
}

/// The six faces of one component with a bounding sphere, so that a ray far from the
/// component skips its faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Occluder {
    /// The faces (−x, +x, −y, +y, −z, +z).
    pub faces: [Rect; FACES_PER_BOX],
    /// Center of the bounding sphere.
    pub center: P3,
    /// Radius of the bounding sphere.
    pub radius: f64,
}

impl Occluder {
    /// The occluder of a box given by center and half extents.
    pub fn from_box(center: [f64; 3], half: [f64; 3]) -> Self {
        Self {
            faces: box_faces(center, half),
            center: P3::from(center),
            radius: V3::from(half).norm() * (1.0 + 1e-9) + 1e-9,
        }
    }

    /// Moves the occluder by a rigid transform.
    pub fn transformed(&self, a_from_b: &Iso3) -> Self {
        Self {
            faces: self.faces.map(|r| r.transformed(a_from_b)),
            center: a_from_b * self.center,
            radius: self.radius,
        }
    }

    /// Whether the ray `origin + t dir` (unit `dir`) may meet the sphere for `t` in
    /// `[t_min, t_max]`.
    #[inline]
    pub fn may_block(&self, origin: &P3, dir: &V3, t_min: f64, t_max: f64) -> bool {
        let oc = self.center - origin;
        let t = oc.dot(dir).clamp(t_min, t_max);
        (oc - dir * t).norm_squared() <= self.radius * self.radius
    }
}

/// The faces of a box given by center and half extents, in the box's frame.
pub fn box_faces(center: [f64; 3], half: [f64; 3]) -> [Rect; FACES_PER_BOX] {
    let c = V3::from(center);
    let e = [V3::x(), V3::y(), V3::z()];
    std::array::from_fn(|k| {
        let axis = k / 2;
        let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
        let a1 = (axis + 1) % 3;
        let a2 = (axis + 2) % 3;
        Rect {
            center: P3::from(c + e[axis] * (sign * half[axis])),
            normal: e[axis] * sign,
            u: e[a1],
            v: e[a2],
            half_u: half[a1],
            half_v: half[a2],
        }
    })
}

/// The satellite resolved for one route: poses of every component in every frame, the
/// effective parts, and the faces of every component in its own frame.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// `w_from_comp[frame][component]`.
    pub w_from_comp: Vec<Vec<Iso3>>,
    /// Joint angles `angles[joint][frame]`, radians.
    pub angles: Vec<Vec<f64>>,
    /// The effective part of every component.
    pub comp_part: Vec<usize>,
    /// The components of every part, in increasing order (the first gives the part frame).
    pub part_components: Vec<Vec<usize>>,
    /// `part_from_comp[component]`: constant, since a part is rigid.
    pub part_from_comp: Vec<Iso3>,
    /// The occluder (faces and bounding sphere) of every component in its own frame.
    pub occluders_in_comp: Vec<Occluder>,
}

/// The value (angle, or offset of a prismatic joint) of joint `j` at frame `f`: its profile
/// at the pass fraction s = f / (F − 1) (linear in the frame index from `start_rad` at frame 0
/// to `end_rad` at frame F − 1 by default); s = 0 when F = 1.
pub fn joint_angle(sat: &Satellite, j: usize, f: usize, frames: usize) -> f64 {
    let js = &sat.joints[j];
    if frames <= 1 {
        return js.value_at(0.0);
    }
    let s = f as f64 / (frames - 1) as f64;
    js.value_at(s)
}

/// The transform a revolute joint applies to its child, in the parent frame, at `angle`.
pub fn joint_motion(axis: &[f64; 3], location: &[f64; 3], angle: f64) -> Iso3 {
    let loc = V3::from(*location);
    let rot = Rot3::from_axis_angle(&Unit::new_normalize(V3::from(*axis)), angle);
    Translation3::from(loc) * rot * Translation3::from(-loc)
}

/// The transform joint `js` applies to its child, in the parent frame, at `value`: a
/// rotation about its axis line ([`joint_motion`]) or a translation by `value` along its
/// axis (prismatic).
pub fn spec_motion(js: &JointSpec, value: f64) -> Iso3 {
    match js.kind {
        JointType::Revolute => joint_motion(&js.axis, &js.location, value),
        JointType::Prismatic => Iso3::from_parts(
            Translation3::from(V3::from(js.axis).normalize() * value),
            Rot3::identity(),
        ),
    }
}

impl Kinematics {
    /// Resolves the satellite of `params` over `params.frames` frames (validating them first).
    pub fn new(params: &Params) -> Result<Self, Error> {
        params.validate()?;
        let sat = &params.satellite;
        let n = sat.components.len();
        let frames = params.frames;
        // The joint of each non-root component (validated: exactly one, parent before child).
        let mut joint_of = vec![usize::MAX; n];
        for (j, js) in sat.joints.iter().enumerate() {
            joint_of[js.child] = j;
        }
        let angles: Vec<Vec<f64>> = (0..sat.joints.len())
            .map(|j| {
                (0..frames)
                    .map(|f| joint_angle(sat, j, f, frames))
                    .collect()
            })
            .collect();
        let w_from_comp: Vec<Vec<Iso3>> = (0..frames)
            .map(|f| {
                let mut poses = vec![Iso3::identity(); n];
                // Components are ordered so that every parent comes before its child.
                for c in 1..n {
                    let js = &sat.joints[joint_of[c]];
                    poses[c] = poses[js.parent] * spec_motion(js, angles[joint_of[c]][f]);
                }
                poses
            })
            .collect();
        // Effective parts: a component joins its parent's part across a fixed joint.
        let mut comp_part = vec![usize::MAX; n];
        let mut part_components: Vec<Vec<usize>> = Vec::new();
        for c in 0..n {
            let same_as_parent = c > 0 && !sat.joints[joint_of[c]].moving();
            if same_as_parent {
                let p = comp_part[sat.joints[joint_of[c]].parent];
                comp_part[c] = p;
                part_components[p].push(c);
            } else {
                comp_part[c] = part_components.len();
                part_components.push(vec![c]);
            }
        }
        let part_from_comp: Vec<Iso3> = (0..n)
            .map(|c| {
                let first = part_components[comp_part[c]][0];
                let w0 = &w_from_comp.first().map_or(Iso3::identity(), |p| p[first]);
                let wc = &w_from_comp.first().map_or(Iso3::identity(), |p| p[c]);
                w0.inverse() * wc
            })
            .collect();
        let occluders_in_comp = sat
            .components
            .iter()
            .map(|cs| Occluder::from_box(cs.shape.center, cs.shape.half_extents))
            .collect();
        Ok(Self {
            w_from_comp,
            angles,
            comp_part,
            part_components,
            part_from_comp,
            occluders_in_comp,
        })
    }

    /// Number of components.
    pub fn components(&self) -> usize {
        self.comp_part.len()
    }

    /// Number of effective parts.
    pub fn parts(&self) -> usize {
        self.part_components.len()
    }

    /// `w_from_part[frame][part]`.
    pub fn w_from_part(&self) -> Vec<Vec<Iso3>> {
        self.w_from_comp
            .iter()
            .map(|poses| self.part_components.iter().map(|cs| poses[cs[0]]).collect())
            .collect()
    }

    /// The occluder of every component in w at frame `f` (index = component).
    pub fn occluders_in_w(&self, f: usize) -> Vec<Occluder> {
        self.occluders_in_comp
            .iter()
            .zip(&self.w_from_comp[f])
            .map(|(o, pose)| o.transformed(pose))
            .collect()
    }
}

/// Whether `p` lies inside or on the box `(center, half)` (with a small tolerance).
pub fn in_box(p: &P3, center: [f64; 3], half: [f64; 3]) -> bool {
    (0..3).all(|k| (p[k] - center[k]).abs() <= half[k] + 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_bounding_sphere_never_culls_a_ray_that_hits_a_face() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let occ = Occluder::from_box([0.3, -0.2, 1.0], [0.5, 1.5, 0.2]).transformed(
            &(Translation3::new(0.5, 0.0, -1.0) * Rot3::from_euler_angles(0.3, -0.7, 1.1)),
        );
        let (mut hits, mut culled) = (0, 0);
        for _ in 0..20_000 {
            let o = P3::new(
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
            );
            let d = V3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let t_max = rng.random_range(0.5..8.0);
            let hit = occ.faces.iter().any(|r| r.blocks(&o, &d, 1e-7, t_max));
            let may = occ.may_block(&o, &d, 1e-7, t_max);
            hits += usize::from(hit);
            culled += usize::from(!may);
            assert!(may || !hit, "culled a ray that hits: {o:?} {d:?} {t_max}");
        }
        assert!(hits > 200 && culled > 5_000, "hits {hits}, culled {culled}");
    }

    #[test]
    fn a_box_has_six_outward_faces_of_the_right_size() {
        let faces = box_faces([1.0, 2.0, 3.0], [0.5, 1.0, 2.0]);
        for (k, r) in faces.iter().enumerate() {
            let axis = k / 2;
            let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
            assert_eq!(r.normal[axis], sign);
            let off = r.center - P3::new(1.0, 2.0, 3.0);
            assert!((off.dot(&r.normal) - [0.5, 1.0, 2.0][axis]).abs() < 1e-15);
            assert!(r.u.dot(&r.normal) == 0.0 && r.v.dot(&r.normal) == 0.0);
        }
        let area: f64 = faces.iter().map(|r| 4.0 * r.half_u * r.half_v).sum();
        assert!((area - 2.0 * (1.0 * 2.0 + 1.0 * 4.0 + 2.0 * 4.0)).abs() < 1e-12);
    }
}
