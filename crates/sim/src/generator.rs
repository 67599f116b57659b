//! A family of satellites: a seeded generator of random articulated satellites
//! (`satellite = "random"`, `satellite_seed`).
//!
//! A satellite is a bus (a box of random proportions at the origin, fixed in w) with
//! appendages on its faces, each tried in a random order:
//! - **0-4 solar panels** on the ±y faces (then −z and −x), on a 1-axis drive (a rotation
//!   about the boom direction) or a 2-axis drive (two joints in series with a small yoke
//!   between them, the second turning the panel about its wide axis), the panel on a boom (a
//!   fixed joint: boom and panel are one part) or directly on the drive;
//! - a **robotic arm** of 2-5 links on the +z face: a yaw joint at the base, then pitch joints
//!   (sometimes a roll), each link separated from the next by a gap large enough for its
//!   rotation; with probability `prismatic_probability` a joint is a slide along the link;
//! - an **antenna dish** (a square plate) on an azimuth-elevation gimbal (an azimuth housing
//!   between the two joints, the plate beside its end) on the −x face (the Earth face: the only one whose outward view both routes
//!   see lit);
//! - a **boom** (a thin long box with a tip box on a fixed joint) on a hinge, on a free ±y or
//!   ±z face.
//!
//! Nothing is mounted on the +x face: the fly-by (x = −R) never sees past the bus to it.
//!
//! Every joint axis is tilted from the bus axis it is built on by 2°-20° about a random
//! perpendicular direction. A joint is fixed with probability [`FIXED_PROBABILITY`] (its
//! components then form one effective part), and at most [`MAX_MOVING_JOINTS`] joints move.
//! A moving joint gets a range of at least [`MIN_RANGE_DEG`] and a profile: linear (40 %),
//! sinusoidal, stop-and-go or moving only in a window of the pass (20 % each).
//!
//! **Checks.** At [`CHECK_SAMPLES`] evenly spaced instants of the pass (the satellite does not
//! depend on the frame count), every two components that are not one rigid part must be at
//! least [`CLEARANCE`] apart (separating-axis test of the oriented boxes: a parent and its
//! moving child included, so no child box penetrates its parent at any frame), and every box
//! corner must stay within the camera's field at the closest range ([`GeneratorOptions`]).
//! An appendage that fails is drawn again up to [`APPENDAGE_TRIES`] times, then left out; a
//! satellite with no moving joint is drawn again, up to [`MAX_ATTEMPTS`] times, after which
//! [`Error::Generator`] says so.
//!
//! **Points.** Densities are set so that every effective part expects at least half its
//! equal share of the point budget (`1 / (2 · parts)` of the points; the nominal satellite's
//! smallest part has 9 % of them with 6 parts), the bus keeping density 1.
//!
//! Every draw comes from ChaCha8 seeded with `satellite_seed` (stream = attempt number), so
//! the same seed gives the same satellite, whatever the other params but the camera geometry
//! and `look_at` (which bound its size) and `prismatic_probability`.

use crate::Error;
use crate::params::{BoxSpec, ComponentSpec, JointSpec, JointType, Params, Profile, Satellite};
use crate::satellite::spec_motion;
use asfm_types::geom::{Iso3, P3, Rot3, V3};
use nalgebra::Unit;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Whole-satellite draws before giving up.
pub const MAX_ATTEMPTS: u64 = 64;
/// Draws of one appendage before leaving it out.
pub const APPENDAGE_TRIES: usize = 24;
/// Instants of the pass at which collisions and the field of view are checked.
pub const CHECK_SAMPLES: usize = 401;
/// Least distance between two components that are not one rigid part, model units.
pub const CLEARANCE: f64 = 0.03;
/// Probability that a joint is fixed.
pub const FIXED_PROBABILITY: f64 = 0.15;
/// At most this many joints move (the nominal satellite has 5).
pub const MAX_MOVING_JOINTS: usize = 8;
/// The least total range of a moving revolute joint, degrees.
pub const MIN_RANGE_DEG: f64 = 24.0;
/// Tilt of every joint axis from its bus axis, degrees (uniform in this range).
pub const TILT_DEG: (f64, f64) = (2.0, 20.0);

/// What bounds a random satellite.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorOptions {
    /// The satellite seed.
    pub seed: u64,
    /// Probability that an arm joint is prismatic, in [0, 1].
    pub prismatic_probability: f64,
    /// The point the camera looks at (the center of the field ball).
    pub look_at: P3,
    /// Radius of the ball around `look_at` every box corner must stay in, model units: the
    /// half field of view at the closest range of either route,
    /// `min(nmc_semi_minor, flyby_range) · min(width, height) / (2 f)` (7.1 by default).
    pub radius: f64,
}

impl GeneratorOptions {
    /// The options of `params` (`satellite_seed`, `prismatic_probability`, `look_at` and the
    /// camera geometry of both routes).
    pub fn from_params(params: &Params) -> Self {
        let closest = params.nmc_semi_minor.min(params.flyby_range);
        let half_px = 0.5 * f64::from(params.image_width.min(params.image_height));
        Self {
            seed: params.satellite_seed,
            prismatic_probability: params.prismatic_probability,
            look_at: P3::from(params.look_at),
            radius: closest * half_px / params.focal_px,
        }
    }
}

/// The random satellite of `params` (`satellite_seed`, see [`GeneratorOptions::from_params`]).
pub fn random_satellite(params: &Params) -> Result<Satellite, Error> {
    generate(&GeneratorOptions::from_params(params))
}

/// Draws a satellite (see the module docs).
pub fn generate(opts: &GeneratorOptions) -> Result<Satellite, Error> {
    let bad = |problem: String| Error::Generator {
        seed: opts.seed,
        problem,
    };
    if !(opts.prismatic_probability.is_finite()
        && (0.0..=1.0).contains(&opts.prismatic_probability))
    {
        return Err(bad(format!(
            "prismatic_probability must be in [0, 1], is {}",
            opts.prismatic_probability
        )));
    }
    if !(opts.radius.is_finite() && opts.radius > 3.0) {
        return Err(bad(format!(
            "the camera's field at the closest range is {:.2} units across (radius); \
             a satellite needs more than 3",
            opts.radius
        )));
    }
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        rng.set_stream(attempt);
        let mut b = Builder::new(&mut rng, opts);
        let mut kinds = vec![Kind::Arm, Kind::Dish, Kind::Boom];
        let panels = match rng.random::<f64>() {
            x if x < 0.1 => 0,
            x if x < 0.25 => 1,
            x if x < 0.7 => 2,
            x if x < 0.8 => 3,
            _ => 4,
        };
        kinds.extend(std::iter::repeat_n(Kind::Panel, panels));
        // Which optional appendages this satellite has.
        kinds.retain(|k| match k {
            Kind::Arm => rng.random::<f64>() < 0.75,
            Kind::Dish => rng.random::<f64>() < 0.45,
            Kind::Boom => rng.random::<f64>() < 0.35,
            Kind::Panel => true,
        });
        // A random order (Fisher-Yates), so no kind always gets the free faces first.
        for i in (1..kinds.len()).rev() {
            let j = rng.random_range(0..=i);
            kinds.swap(i, j);
        }
        for kind in kinds {
            b.try_add(&mut rng, kind);
        }
        if b.moving() == 0 {
            continue;
        }
        return Ok(b.finish());
    }
    Err(bad(format!(
        "no satellite with a moving joint in {MAX_ATTEMPTS} draws of {APPENDAGE_TRIES} tries \
         per appendage (field radius {:.2} units around the look-at point)",
        opts.radius
    )))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Panel,
    Arm,
    Dish,
    Boom,
}

/// An oriented box in w.
struct Obb {
    center: P3,
    axes: [V3; 3],
    half: [f64; 3],
}

impl Obb {
    fn new(pose: &Iso3, shape: &BoxSpec) -> Self {
        let m = pose.rotation.to_rotation_matrix();
        Self {
            center: pose * P3::from(shape.center),
            axes: [
                m.matrix().column(0).into_owned(),
                m.matrix().column(1).into_owned(),
                m.matrix().column(2).into_owned(),
            ],
            half: shape.half_extents,
        }
    }

    fn radius_along(&self, l: &V3) -> f64 {
        (0..3)
            .map(|i| self.half[i] * self.axes[i].dot(l).abs())
            .sum()
    }

    fn corners(&self) -> impl Iterator<Item = P3> + '_ {
        (0..8).map(move |k| {
            let mut p = self.center;
            for i in 0..3 {
                let sign = if k >> i & 1 == 1 { 1.0 } else { -1.0 };
                p += self.axes[i] * (sign * self.half[i]);
            }
            p
        })
    }
}

/// The largest gap between the two boxes' projections over the 15 separating axes: positive
/// when they are apart, and a lower bound on their distance then.
pub fn box_separation(a_pose: &Iso3, a: &BoxSpec, b_pose: &Iso3, b: &BoxSpec) -> f64 {
    let (a, b) = (Obb::new(a_pose, a), Obb::new(b_pose, b));
    let d = b.center - a.center;
    let mut best = f64::NEG_INFINITY;
    let mut test = |l: V3| {
        let n = l.norm();
        if n < 1e-9 {
            return;
        }
        let l = l / n;
        let gap = d.dot(&l).abs() - a.radius_along(&l) - b.radius_along(&l);
        best = best.max(gap);
    };
    for i in 0..3 {
        test(a.axes[i]);
        test(b.axes[i]);
        for j in 0..3 {
            test(a.axes[i].cross(&b.axes[j]));
        }
    }
    best
}

/// The pass fraction of check sample `k`.
fn sample_s(k: usize) -> f64 {
    k as f64 / (CHECK_SAMPLES - 1) as f64
}

fn unit(k: usize, sign: f64) -> V3 {
    let mut v = V3::zeros();
    v[k] = sign;
    v
}

/// `axis` turned by a random 2°-20° about a random direction perpendicular to it.
fn tilted(rng: &mut ChaCha8Rng, axis: V3) -> [f64; 3] {
    let r = V3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let mut perp = axis.cross(&r);
    if perp.norm() < 1e-6 {
        perp = axis.cross(&V3::new(0.3, -0.5, 0.8));
    }
    let angle = rng.random_range(TILT_DEG.0..TILT_DEG.1).to_radians();
    let t = Rot3::from_axis_angle(&Unit::new_normalize(perp), angle) * axis;
    [t.x, t.y, t.z]
}

fn random_profile(rng: &mut ChaCha8Rng) -> Profile {
    let x: f64 = rng.random();
    if x < 0.4 {
        Profile::Linear
    } else if x < 0.6 {
        Profile::Sinusoid {
            cycles: rng.random_range(1.0..2.0),
            phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
        }
    } else if x < 0.8 {
        Profile::StopAndGo {
            segments: rng.random_range(2..=4),
            duty: rng.random_range(0.3..0.7),
        }
    } else {
        let from = rng.random_range(0.0..0.4);
        Profile::Window {
            from,
            to: (from + rng.random_range(0.3..0.6)).min(1.0),
        }
    }
}

/// One appendage being drawn: its components and joints, appended after the accepted ones.
struct Draft {
    base: usize,
    components: Vec<ComponentSpec>,
    joints: Vec<JointSpec>,
    budget: usize,
    moving: usize,
    prismatic_probability: f64,
}

impl Draft {
    /// Drops what was drawn (the appendage does not fit).
    fn abandon(&mut self) {
        self.components.clear();
        self.joints.clear();
    }

    /// Adds a component (box from `from` along `dir` for `length`, half extents `lateral` on
    /// the other two axes in index order) and returns its index.
    fn add_box(
        &mut self,
        name: &str,
        from: P3,
        k: usize,
        sign: f64,
        length: f64,
        lateral: [f64; 2],
    ) -> usize {
        let n = unit(k, sign);
        let center = from + n * (0.5 * length);
        let mut half = [0.0; 3];
        half[k] = 0.5 * length;
        half[(k + 1) % 3] = lateral[0];
        half[(k + 2) % 3] = lateral[1];
        self.components.push(ComponentSpec {
            name: name.to_string(),
            shape: BoxSpec {
                center: [center.x, center.y, center.z],
                half_extents: half,
            },
            density: 1.0,
        });
        self.base + self.components.len() - 1
    }

    /// Adds a joint; `half_range_deg` gives the range of a moving revolute joint, `None` makes
    /// it fixed. A fixed draw or an exhausted budget makes it fixed at a small offset.
    #[allow(clippy::too_many_arguments)]
    fn add_joint(
        &mut self,
        rng: &mut ChaCha8Rng,
        parent: usize,
        child: usize,
        axis: [f64; 3],
        location: P3,
        half_range_deg: (f64, f64),
        fixed: bool,
    ) {
        let fixed = fixed || self.moving >= self.budget || rng.random::<f64>() < FIXED_PROBABILITY;
        let offset = rng.random_range(-8.0_f64..8.0).to_radians();
        let (start, end, profile) = if fixed {
            (offset, offset, Profile::Linear)
        } else {
            self.moving += 1;
            let h = rng
                .random_range(half_range_deg.0.max(0.5 * MIN_RANGE_DEG)..half_range_deg.1)
                .to_radians();
            let (a, b) = (offset - h, offset + h);
            let (a, b) = if rng.random::<f64>() < 0.5 {
                (a, b)
            } else {
                (b, a)
            };
            (a, b, random_profile(rng))
        };
        self.joints.push(JointSpec {
            name: String::new(),
            parent,
            child,
            axis,
            location: [location.x, location.y, location.z],
            start_rad: start,
            end_rad: end,
            kind: JointType::Revolute,
            profile,
        });
    }
}

struct Builder<'a> {
    opts: &'a GeneratorOptions,
    bus: [f64; 3],
    components: Vec<ComponentSpec>,
    joints: Vec<JointSpec>,
    /// `poses[component][sample]`.
    poses: Vec<Vec<Iso3>>,
    /// The rigid group of every component (components joined by fixed joints share one).
    group: Vec<usize>,
    /// Free faces of the bus, by (axis, sign index).
    free: [[bool; 2]; 3],
    counts: [usize; 4],
}

impl<'a> Builder<'a> {
    fn new(rng: &mut ChaCha8Rng, opts: &'a GeneratorOptions) -> Self {
        let bus = [
            rng.random_range(0.7..1.3),
            rng.random_range(0.9..1.8),
            rng.random_range(0.9..1.8),
        ];
        Self {
            opts,
            bus,
            components: vec![ComponentSpec {
                name: "main_body".into(),
                shape: BoxSpec {
                    center: [0.0; 3],
                    half_extents: bus,
                },
                density: 1.0,
            }],
            joints: vec![],
            poses: vec![vec![Iso3::identity(); CHECK_SAMPLES]],
            group: vec![0],
            free: [[true; 2]; 3],
            counts: [0; 4],
        }
    }

    fn moving(&self) -> usize {
        self.joints.iter().filter(|j| j.moving()).count()
    }

    /// How far from `p` along `n` the center line stays inside 95 % of the field ball.
    fn reach(&self, p: &P3, n: &V3) -> f64 {
        let r = 0.95 * self.opts.radius;
        let q = p - self.opts.look_at;
        // |q + t n|² = r² → t² + 2 (q·n) t + |q|² − r² = 0.
        let b = q.dot(n);
        let c = q.norm_squared() - r * r;
        let disc = b * b - c;
        if disc <= 0.0 {
            0.0
        } else {
            (-b + disc.sqrt()).max(0.0)
        }
    }

    /// A point on the bus face (axis k, sign), offset at random within `spread` of each
    /// tangential half extent.
    fn face_point(&self, rng: &mut ChaCha8Rng, k: usize, sign: f64, spread: f64) -> P3 {
        let mut p = P3::origin();
        p[k] = sign * self.bus[k];
        for t in [(k + 1) % 3, (k + 2) % 3] {
            p[t] = rng.random_range(-spread..=spread) * self.bus[t];
        }
        p
    }

    /// Takes a free face among `candidates` (axis, sign), at random.
    fn take_face(
        &mut self,
        rng: &mut ChaCha8Rng,
        candidates: &[(usize, f64)],
    ) -> Option<(usize, f64)> {
        let free: Vec<(usize, f64)> = candidates
            .iter()
            .copied()
            .filter(|&(k, s)| self.free[k][usize::from(s > 0.0)])
            .collect();
        if free.is_empty() {
            return None;
        }
        Some(free[rng.random_range(0..free.len())])
    }

    fn try_add(&mut self, rng: &mut ChaCha8Rng, kind: Kind) {
        // No appendage on +x: the fly-by (x = −R) never sees past the bus to that side.
        let faces: &[(usize, f64)] = match kind {
            Kind::Panel => {
                let y = [(1, 1.0), (1, -1.0)];
                if y.iter().any(|&(k, s)| self.free[k][usize::from(s > 0.0)]) {
                    &[(1, 1.0), (1, -1.0)]
                } else {
                    &[(2, -1.0), (0, -1.0)]
                }
            }
            Kind::Arm => &[(2, 1.0)],
            // The dish plate's wide faces look along its face normal: only the −x (Earth) face
            // shows them to both routes lit (±z faces are never lit, the Sun being in the
            // orbit plane).
            Kind::Dish => &[(0, -1.0)],
            Kind::Boom => &[(1, 1.0), (1, -1.0), (2, -1.0), (2, 1.0)],
        };
        let Some((k, sign)) = self.take_face(rng, faces) else {
            return;
        };
        let slot = kind as usize;
        let prefix = match kind {
            Kind::Panel => format!("panel_{}", self.counts[slot] + 1),
            Kind::Arm => "arm".to_string(),
            Kind::Dish => "dish".to_string(),
            Kind::Boom => "boom".to_string(),
        };
        for _ in 0..APPENDAGE_TRIES {
            let mut draft = Draft {
                base: self.components.len(),
                components: vec![],
                joints: vec![],
                budget: MAX_MOVING_JOINTS - self.moving(),
                moving: 0,
                prismatic_probability: self.opts.prismatic_probability,
            };
            match kind {
                Kind::Panel => self.draw_panel(rng, &mut draft, k, sign, &prefix),
                Kind::Arm => self.draw_arm(rng, &mut draft, &prefix),
                Kind::Dish => self.draw_dish(rng, &mut draft, k, sign, &prefix),
                Kind::Boom => self.draw_boom(rng, &mut draft, k, sign, &prefix),
            }
            if draft.components.is_empty() {
                continue;
            }
            if let Some((poses, groups)) = self.check(&draft) {
                self.accept(draft, poses, groups);
                self.free[k][usize::from(sign > 0.0)] = false;
                self.counts[slot] += 1;
                return;
            }
        }
    }

    fn draw_panel(&self, rng: &mut ChaCha8Rng, d: &mut Draft, k: usize, sign: f64, name: &str) {
        let n = unit(k, sign);
        // The panel's thin axis: x on the ±y and ±z faces (its wide faces look along x, toward
        // both routes), y on the −x face.
        let h = if k == 0 { 1 } else { 0 };
        let p0 = self.face_point(rng, k, sign, 0.3);
        let reach = self.reach(&p0, &n);
        let two_axis = rng.random::<f64>() < 0.35;
        let boom = rng.random::<f64>() < 0.7;
        let mut gap = rng.random_range(0.08..0.15);
        let mut at = p0 + n * gap;
        let mut parent = 0;
        let mut joint_at = p0;
        let mut joint_axis = tilted(rng, n);
        let mut range = (25.0, 75.0);
        if two_axis {
            let yh = rng.random_range(0.2..0.3);
            let yoke = d.add_box(&format!("{name}_yoke"), at, k, sign, 2.0 * yh, [yh, yh]);
            d.add_joint(rng, parent, yoke, joint_axis, joint_at, range, false);
            parent = yoke;
            gap = rng.random_range(0.08..0.12);
            joint_at = at + n * (2.0 * yh + 0.5 * gap);
            at += n * (2.0 * yh + gap);
            // The second axis is the panel's wide axis: its inner edge turns in place.
            joint_axis = tilted(rng, unit(3 - k - h, 1.0));
            range = (12.0, 35.0);
        }
        let left = reach - (at - p0).dot(&n);
        let (boom_len, panel_len) = if boom {
            let b = rng.random_range(0.4..1.1);
            (b, rng.random_range(2.2_f64..3.6).min(left - b))
        } else {
            (0.0, rng.random_range(2.2_f64..3.6).min(left))
        };
        if panel_len < 1.2 {
            d.abandon();
            return;
        }
        let mut lateral = [0.0; 2];
        // lateral[0] is axis (k+1)%3, lateral[1] is (k+2)%3.
        let t = rng.random_range(0.03..0.06);
        let w = rng.random_range(0.8..1.3);
        let first = if boom {
            let bw = rng.random_range(0.05..0.09);
            let b = d.add_box(&format!("{name}_boom"), at, k, sign, boom_len, [bw, bw]);
            d.add_joint(rng, parent, b, joint_axis, joint_at, range, false);
            at += n * boom_len;
            Some(b)
        } else {
            None
        };
        for (i, ax) in [(k + 1) % 3, (k + 2) % 3].into_iter().enumerate() {
            lateral[i] = if ax == h { t } else { w };
        }
        let panel = d.add_box(name, at, k, sign, panel_len, lateral);
        match first {
            Some(b) => d.add_joint(rng, b, panel, joint_axis, at, range, true),
            None => d.add_joint(rng, parent, panel, joint_axis, joint_at, range, false),
        }
    }

    fn draw_arm(&self, rng: &mut ChaCha8Rng, d: &mut Draft, name: &str) {
        let n = V3::z();
        let p0 = self.face_point(rng, 2, 1.0, 0.4);
        let reach = self.reach(&p0, &n);
        let links = rng.random_range(2..=5usize);
        let mut widths: Vec<f64> = (0..links).map(|_| rng.random_range(0.18..0.4)).collect();
        widths.sort_by(|a, b| b.total_cmp(a));
        let mut lengths: Vec<f64> = (0..links).map(|_| rng.random_range(0.6..1.8)).collect();
        let gaps: Vec<f64> = (0..links)
            .map(|i| {
                let w = widths[i].max(if i > 0 { widths[i - 1] } else { 0.0 });
                rng.random_range(0.1..0.18) + if i > 0 { 0.65 * w } else { 0.0 }
            })
            .collect();
        let total: f64 = lengths.iter().sum::<f64>() + gaps.iter().sum::<f64>();
        let room = 0.9 * reach;
        if total > room {
            let fixed: f64 = gaps.iter().sum();
            if room - fixed < 0.4 * links as f64 {
                return;
            }
            let scale = (room - fixed) / lengths.iter().sum::<f64>();
            for l in &mut lengths {
                *l *= scale;
            }
        }
        let mut top = p0;
        let mut parent = 0;
        for i in 0..links {
            let joint_at = if i == 0 {
                p0
            } else {
                top + n * (0.5 * gaps[i])
            };
            let from = top + n * gaps[i];
            let link = d.add_box(
                &format!("{name}_link_{}", i + 1),
                from,
                2,
                1.0,
                lengths[i],
                [widths[i], widths[i]],
            );
            let prismatic = i > 0 && rng.random::<f64>() < d.prismatic_probability;
            if prismatic {
                let fixed = d.moving >= d.budget;
                let travel = rng
                    .random_range(0.3_f64..0.8)
                    .min(0.6 * lengths[i - 1].max(0.5));
                if !fixed {
                    d.moving += 1;
                }
                d.joints.push(JointSpec {
                    name: String::new(),
                    parent,
                    child: link,
                    axis: tilted(rng, n),
                    location: [joint_at.x, joint_at.y, joint_at.z],
                    start_rad: 0.0,
                    end_rad: if fixed { 0.0 } else { travel },
                    kind: JointType::Prismatic,
                    profile: if fixed {
                        Profile::Linear
                    } else {
                        random_profile(rng)
                    },
                });
            } else {
                let (axis, range) = if i == 0 || rng.random::<f64>() < 0.25 {
                    (V3::z(), (20.0, 80.0))
                } else if rng.random::<f64>() < 0.5 {
                    (V3::x(), (15.0, 50.0))
                } else {
                    (V3::y(), (15.0, 50.0))
                };
                let axis = tilted(rng, axis);
                d.add_joint(rng, parent, link, axis, joint_at, range, false);
            }
            top = from + n * lengths[i];
            parent = link;
        }
    }

    /// The dish: an azimuth housing (a box on the face, turning about the face normal) and
    /// the plate beside its outer end, turning about the line from the housing toward the
    /// plate (elevation). Beside, not in front: the housing's outer face is then seen and lit
    /// on the fly-by, where only −x faces are lit.
    fn draw_dish(&self, rng: &mut ChaCha8Rng, d: &mut Draft, k: usize, sign: f64, name: &str) {
        let n = unit(k, sign);
        let p0 = self.face_point(rng, k, sign, 0.25);
        let reach = self.reach(&p0, &n);
        let gap = rng.random_range(0.08..0.14);
        let len = rng.random_range(0.6..1.1);
        let hw = rng.random_range(0.22..0.32);
        let plate_gap = rng.random_range(0.12..0.2);
        let thick = rng.random_range(0.1..0.16);
        let side = rng.random_range(0.45..0.7);
        if gap + len + 0.5 * thick > reach {
            return;
        }
        let housing = d.add_box(
            &format!("{name}_housing"),
            p0 + n * gap,
            k,
            sign,
            len,
            [hw, hw],
        );
        let az = tilted(rng, n);
        d.add_joint(rng, 0, housing, az, p0, (20.0, 80.0), false);
        let tip = p0 + n * (gap + len);
        let t = if rng.random::<f64>() < 0.5 {
            (k + 1) % 3
        } else {
            (k + 2) % 3
        };
        let toward = unit(t, if rng.random::<f64>() < 0.5 { 1.0 } else { -1.0 });
        let el_at = tip - n * (0.5 * thick);
        let from = el_at - n * (0.5 * thick) + toward * (hw + plate_gap + side);
        let plate = d.add_box(name, from, k, sign, thick, [side, side]);
        let el = tilted(rng, toward);
        d.add_joint(rng, housing, plate, el, el_at, (15.0, 45.0), false);
    }

    fn draw_boom(&self, rng: &mut ChaCha8Rng, d: &mut Draft, k: usize, sign: f64, name: &str) {
        let n = unit(k, sign);
        let p0 = self.face_point(rng, k, sign, 0.35);
        let reach = self.reach(&p0, &n);
        let gap = rng.random_range(0.1..0.18);
        let tip = rng.random_range(0.15..0.25);
        let len = rng
            .random_range(1.2_f64..2.6)
            .min(reach - gap - 2.0 * tip - 0.05);
        if len < 0.8 {
            return;
        }
        let w = rng.random_range(0.06..0.1);
        let boom = d.add_box(name, p0 + n * gap, k, sign, len, [w, w]);
        let tangential = if rng.random::<f64>() < 0.5 {
            (k + 1) % 3
        } else {
            (k + 2) % 3
        };
        let fixed = rng.random::<f64>() < 0.2;
        let hinge = tilted(rng, unit(tangential, 1.0));
        d.add_joint(rng, 0, boom, hinge, p0, (12.0, 35.0), fixed);
        let end = p0 + n * (gap + len);
        let t = d.add_box(&format!("{name}_tip"), end, k, sign, 2.0 * tip, [tip, tip]);
        let along = tilted(rng, n);
        d.add_joint(rng, boom, t, along, end, (0.0, 1.0), true);
    }

    /// The draft's poses at every sample and rigid groups, when it clears every check.
    #[allow(clippy::type_complexity)]
    fn check(&self, d: &Draft) -> Option<(Vec<Vec<Iso3>>, Vec<usize>)> {
        let mut poses: Vec<Vec<Iso3>> = Vec::with_capacity(d.components.len());
        let mut groups = Vec::with_capacity(d.components.len());
        for (i, js) in d.joints.iter().enumerate() {
            debug_assert_eq!(js.child, d.base + i);
            let parent_poses = if js.parent < d.base {
                &self.poses[js.parent]
            } else {
                &poses[js.parent - d.base]
            };
            let row: Vec<Iso3> = (0..CHECK_SAMPLES)
                .map(|s| parent_poses[s] * spec_motion(js, js.value_at(sample_s(s))))
                .collect();
            poses.push(row);
            let parent_group = if js.parent < d.base {
                self.group[js.parent]
            } else {
                groups[js.parent - d.base]
            };
            groups.push(if js.moving() {
                d.base + i
            } else {
                parent_group
            });
        }
        if poses.len() != d.components.len() {
            return None;
        }
        let r2 = self.opts.radius * self.opts.radius;
        for (i, c) in d.components.iter().enumerate() {
            for s in (0..CHECK_SAMPLES).step_by(4) {
                let obb = Obb::new(&poses[i][s], &c.shape);
                if obb
                    .corners()
                    .any(|p| (p - self.opts.look_at).norm_squared() > r2)
                {
                    return None;
                }
            }
        }
        for (i, c) in d.components.iter().enumerate() {
            let others = self
                .components
                .iter()
                .enumerate()
                .map(|(j, o)| (j, o, self.group[j], &self.poses[j]))
                .chain(
                    d.components[..i]
                        .iter()
                        .enumerate()
                        .map(|(j, o)| (d.base + j, o, groups[j], &poses[j])),
                );
            for (_j, o, group, other_poses) in others {
                if group == groups[i] {
                    continue;
                }
                for s in 0..CHECK_SAMPLES {
                    if box_separation(&poses[i][s], &c.shape, &other_poses[s], &o.shape) < CLEARANCE
                    {
                        return None;
                    }
                }
            }
        }
        Some((poses, groups))
    }

    fn accept(&mut self, d: Draft, poses: Vec<Vec<Iso3>>, groups: Vec<usize>) {
        self.components.extend(d.components);
        self.joints.extend(d.joints);
        self.poses.extend(poses);
        self.group.extend(groups);
    }

    /// Names the joints and sets the point densities.
    fn finish(mut self) -> Satellite {
        for (j, js) in self.joints.iter_mut().enumerate() {
            js.name = format!("joint_{}", j + 1);
        }
        let n = self.components.len();
        // Effective parts: the rigid groups, numbered in order.
        let mut part_of_group = std::collections::BTreeMap::new();
        let part: Vec<usize> = (0..n)
            .map(|c| {
                let next = part_of_group.len();
                *part_of_group.entry(self.group[c]).or_insert(next)
            })
            .collect();
        let parts = part_of_group.len();
        let area = |c: &ComponentSpec| {
            let e = c.shape.half_extents;
            8.0 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2])
        };
        let mut part_area = vec![0.0; parts];
        for (c, cs) in self.components.iter().enumerate() {
            part_area[part[c]] += area(cs);
        }
        let share = 0.5 / parts as f64;
        let mut weight = part_area.clone();
        let mut small = vec![false; parts];
        for _ in 0..parts {
            let total: f64 = weight.iter().sum();
            let mut changed = false;
            for p in 0..parts {
                if !small[p] && weight[p] / total < share {
                    small[p] = true;
                    changed = true;
                }
            }
            let big: f64 = (0..parts).filter(|&p| !small[p]).map(|p| weight[p]).sum();
            let k = small.iter().filter(|&&s| s).count() as f64;
            let each = share * big / (1.0 - k * share);
            for p in 0..parts {
                if small[p] {
                    weight[p] = each;
                }
            }
            if !changed {
                break;
            }
        }
        for (c, cs) in self.components.iter_mut().enumerate() {
            let p = part[c];
            cs.density = if small[p] {
                weight[p] / part_area[p]
            } else {
                1.0
            };
        }
        Satellite {
            components: self.components,
            joints: self.joints,
        }
    }
}
