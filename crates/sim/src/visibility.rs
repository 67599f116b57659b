//! Visibility of one point in one frame.
//!
//! A point is seen when, in this order of checks:
//! 1. its face is turned toward the camera (`n · (C − p) > 0`),
//! 2. its face is lit (`n · s > 0`),
//! 3. it is in front of the camera and projects inside the image,
//! 4. its fading level `L = fade(α_cam) · fade(α_sun)` exceeds its per-point threshold τ
//!    (drawn once per point, uniform in (0, 1)), with
//!    `fade(α) = ½ erfc((α − α_mid) / (√2 σ))` of the incidence angle α between the face
//!    normal and the ray to the camera (or the Sun),
//! 5. the segment from the point to the camera center crosses no face of any component
//!    (occlusion), and
//! 6. the ray from the point toward the Sun crosses no face of any component (shadow).
//!
//! Because τ is fixed per point and the incidence angles change smoothly along the route, a
//! track fades in or out once instead of flickering. The point's own face is skipped in the
//! ray tests; other faces are two-sided.

use crate::satellite::{FACES_PER_BOX, Occluder};
use asfm_types::Camera;
use asfm_types::geom::{P3, V3};

/// Why a point is or is not seen in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sighting {
    /// Seen at this noiseless pixel.
    Visible([f64; 2]),
    /// The face is turned away from the camera.
    BackFacing,
    /// The face is turned away from the Sun.
    Unlit,
    /// Behind the camera.
    Behind,
    /// Projects outside the image.
    OutsideImage,
    /// Its fading level is below its threshold (grazing view or grazing light).
    Faded,
    /// Another face lies between the point and the camera.
    Occluded,
    /// Another face lies between the point and the Sun.
    Shadowed,
}

impl Sighting {
    /// The pixel, when visible.
    pub fn pixel(&self) -> Option<[f64; 2]> {
        match self {
            Sighting::Visible(uv) => Some(*uv),
            _ => None,
        }
    }
}

/// How many (frame, point) pairs ended in each [`Sighting`] (the first failed check wins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct SightingCounts {
    /// Seen.
    pub visible: u64,
    /// Face turned away from the camera.
    pub back_facing: u64,
    /// Face turned away from the Sun.
    pub unlit: u64,
    /// Behind the camera.
    pub behind: u64,
    /// Outside the image.
    pub outside_image: u64,
    /// Faded (grazing view or light).
    pub faded: u64,
    /// Occluded toward the camera.
    pub occluded: u64,
    /// Shadowed toward the Sun.
    pub shadowed: u64,
}

impl SightingCounts {
    /// Counts one sighting.
    pub fn add(&mut self, s: &Sighting) {
        match s {
            Sighting::Visible(_) => self.visible += 1,
            Sighting::BackFacing => self.back_facing += 1,
            Sighting::Unlit => self.unlit += 1,
            Sighting::Behind => self.behind += 1,
            Sighting::OutsideImage => self.outside_image += 1,
            Sighting::Faded => self.faded += 1,
            Sighting::Occluded => self.occluded += 1,
            Sighting::Shadowed => self.shadowed += 1,
        }
    }

    /// The sum of two counts.
    pub fn merged(self, o: Self) -> Self {
        Self {
            visible: self.visible + o.visible,
            back_facing: self.back_facing + o.back_facing,
            unlit: self.unlit + o.unlit,
            behind: self.behind + o.behind,
            outside_image: self.outside_image + o.outside_image,
            faded: self.faded + o.faded,
            occluded: self.occluded + o.occluded,
            shadowed: self.shadowed + o.shadowed,
        }
    }

    /// Total number of pairs counted.
    pub fn total(&self) -> u64 {
        self.visible
            + self.back_facing
            + self.unlit
            + self.behind
            + self.outside_image
            + self.faded
            + self.occluded
            + self.shadowed
    }
}

/// The error-function fade: `fade(α) = ½ erfc((α − α_mid) / (√2 σ))`, 1 for head-on light or
/// view, ½ at `α_mid`, → 0 beyond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fade {
    /// Angle of level ½, radians.
    pub mid_rad: f64,
    /// Width σ, radians.
    pub width_rad: f64,
}

impl Fade {
    /// The level for an incidence angle whose cosine is `cos_alpha`.
    #[inline]
    pub fn level(&self, cos_alpha: f64) -> f64 {
        let alpha = cos_alpha.clamp(-1.0, 1.0).acos();
        0.5 * libm::erfc((alpha - self.mid_rad) / (std::f64::consts::SQRT_2 * self.width_rad))
    }
}

/// Everything about a frame that the per-point test needs.
#[derive(Debug, Clone, Copy)]
pub struct FrameScene<'a> {
    /// The camera of the frame.
    pub camera: &'a Camera,
    /// Unit vector toward the Sun in w.
    pub sun_in_w: V3,
    /// Every component's faces in w (the global face index is `component * 6 + face`).
    pub occluders_in_w: &'a [Occluder],
    /// The fade.
    pub fade: Fade,
}

/// Ray-start offset that keeps a point from hitting its own neighbourhood, model units.
const RAY_EPS: f64 = 1e-7;

/// Decides whether a point at `p_in_w` on the face with outward normal `n_in_w` (global face
/// index `own_face`, skipped in the ray tests) and fading threshold `threshold` is seen.
pub fn sight(
    scene: &FrameScene<'_>,
    p_in_w: &P3,
    n_in_w: &V3,
    own_face: usize,
    threshold: f64,
) -> Sighting {
    let center = scene.camera.center_in_w();
    let to_cam = center - p_in_w;
    let dist = to_cam.norm();
    if dist <= 0.0 {
        return Sighting::Behind;
    }
    let dir_cam = to_cam / dist;
    let cos_cam = n_in_w.dot(&dir_cam);
    if cos_cam <= 0.0 {
        return Sighting::BackFacing;
    }
    let cos_sun = n_in_w.dot(&scene.sun_in_w);
    if cos_sun <= 0.0 {
        return Sighting::Unlit;
    }
    let p_in_cam = scene.camera.w_from_cam.inverse_transform_point(p_in_w);
    let Some(uv) = scene.camera.intrinsics.project(&p_in_cam) else {
        return Sighting::Behind;
    };
    if !scene.camera.intrinsics.contains(uv) {
        return Sighting::OutsideImage;
    }
    if scene.fade.level(cos_cam) * scene.fade.level(cos_sun) <= threshold {
        return Sighting::Faded;
    }
    let blocked = |dir: &V3, t_max: f64| {
        scene.occluders_in_w.iter().enumerate().any(|(c, occ)| {
            occ.may_block(p_in_w, dir, RAY_EPS, t_max)
                && occ.faces.iter().enumerate().any(|(k, r)| {
                    c * FACES_PER_BOX + k != own_face && r.blocks(p_in_w, dir, RAY_EPS, t_max)
                })
        })
    };
    if blocked(&dir_cam, dist) {
        return Sighting::Occluded;
    }
    if blocked(&scene.sun_in_w, f64::INFINITY) {
        return Sighting::Shadowed;
    }
    Sighting::Visible(uv)
}
