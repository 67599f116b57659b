//! Writing run results for other tools. Every function returns the bytes; the caller writes.

use asfm_types::{ArticulatedModel, GroundTruth, JointKind, Observations};
use std::fmt::Write;

/// `frame,point,u,v`: one row per sighting, in the import format (frame index, point id).
/// Pixels are written in Rust's shortest round-trip form, so import reads back the same bits.
/// A point never seen gets one row `0,<id>,,` (no sighting) so that import keeps its column.
pub fn tracks_csv(obs: &Observations) -> String {
    let mut out = String::from("frame,point,u,v\n");
    let mut seen = vec![false; obs.points()];
    for f in 0..obs.frames() {
        for (p, uv) in obs.tracks.frame(f) {
            seen[p] = true;
            let _ = writeln!(out, "{f},{},{},{}", obs.point_ids[p], uv[0], uv[1]);
        }
    }
    if obs.frames() > 0 {
        for (p, _) in seen.iter().enumerate().filter(|(_, s)| !**s) {
            let _ = writeln!(out, "0,{},,", obs.point_ids[p]);
        }
    }
    out
}

/// The cameras in the import format, or `None` when the observations have none. Floats are
/// written in Rust's shortest round-trip form, so export then import is exact.
pub fn cameras_csv(obs: &Observations) -> Option<String> {
    let cams = obs.cameras.as_ref()?;
    let sun = cams.iter().all(|c| c.sun_in_w.is_some());
    let prior = cams.iter().all(|c| c.pose_prior.is_some());
    let drift = prior
        && cams
            .iter()
            .any(|c| c.pose_prior.is_some_and(|p| p.has_drift()));
    let mut out = String::from("frame,time_s,px,py,pz,qw,qx,qy,qz,fx,fy,cx,cy,width,height");
    out.push_str(if sun { ",sx,sy,sz" } else { "" });
    out.push_str(if prior {
        ",sigma_att_deg,sigma_pos_units"
    } else {
        ""
    });
    out.push_str(if drift {
        ",drift_att_deg,drift_pos_units\n"
    } else {
        "\n"
    });
    for (f, c) in cams.iter().enumerate() {
        let t = c.w_from_cam.translation.vector;
        let q = c.w_from_cam.rotation.quaternion();
        let i = &c.intrinsics;
        let _ = write!(
            out,
            "{f},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            c.time_s, t.x, t.y, t.z, q.w, q.i, q.j, q.k, i.fx, i.fy, i.cx, i.cy, i.width, i.height
        );
        if let (true, Some(s)) = (sun, c.sun_in_w) {
            let _ = write!(out, ",{},{},{}", s.x, s.y, s.z);
        }
        if let (true, Some(p)) = (prior, c.pose_prior) {
            // The RMS per-axis deviations (the full covariance goes to pose_covariance.csv).
            let (a, c) = p.independent_sigmas();
            let _ = write!(out, ",{},{}", a.to_degrees(), c);
            if drift {
                let (a, c) = p.drift_sigmas();
                let _ = write!(out, ",{},{}", a.to_degrees(), c);
            }
        }
        out.push('\n');
    }
    Some(out)
}

/// The full pose covariances in the side-file format of
/// [`crate::import::read_pose_covariances`] (`asfm import --pose-covariance`), or `None`
/// unless every camera states a prior. Shortest round-trip floats: export then import keeps
/// every covariance bit for bit, where the cameras file's σ columns keep only their RMS.
pub fn pose_covariance_csv(obs: &Observations) -> Option<String> {
    let cams = obs.cameras.as_ref()?;
    let priors: Vec<_> = cams.iter().map(|c| c.pose_prior).collect::<Option<_>>()?;
    let mut out = String::from("frame");
    for i in 0..6 {
        for j in i..6 {
            let _ = write!(out, ",{}", crate::import::pose_covariance_column(i, j));
        }
    }
    out.push('\n');
    for (f, p) in priors.iter().enumerate() {
        let _ = write!(out, "{f}");
        for i in 0..6 {
            for j in i..6 {
                let _ = write!(out, ",{}", p.covariance[i][j]);
            }
        }
        out.push('\n');
    }
    Some(out)
}

/// `point,part`: the truth's part of every point.
pub fn labels_csv(obs: &Observations, truth: &GroundTruth) -> String {
    let mut out = String::from("point,part\n");
    for (p, part) in truth.point_part.iter().enumerate() {
        let _ = writeln!(
            out,
            "{},{part}",
            obs.point_ids.get(p).copied().unwrap_or(p as u64)
        );
    }
    out
}

/// `frame,joint,angle`: every joint's value per frame (radians, or units for prismatic).
pub fn joints_csv(model: &ArticulatedModel) -> String {
    let mut out = String::from("frame,joint,kind,angle,observed\n");
    for (j, joint) in model.joints.iter().enumerate() {
        for (f, a) in joint.angles.iter().enumerate() {
            let kind = match joint.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
                JointKind::Rigid => "rigid",
            };
            let _ = writeln!(out, "{f},{j},{kind},{a},{}", joint.observed[f] as u8);
        }
    }
    out
}

/// The trajectory matrix as an F × P × 2 `.npy` array of pixels, NaN where unseen.
pub fn trajectory_npy(obs: &Observations) -> Result<Vec<u8>, String> {
    let (f, p) = (obs.frames(), obs.points());
    let mut a = ndarray::Array3::<f64>::from_elem((f, p, 2), f64::NAN);
    for fi in 0..f {
        for (pi, uv) in obs.tracks.frame(fi) {
            a[[fi, pi, 0]] = uv[0];
            a[[fi, pi, 1]] = uv[1];
        }
    }
    npy_bytes(&a)
}

/// The recovered points in w per frame as an F × P × 3 `.npy` array, NaN for points the model
/// does not hold.
pub fn points_npy(model: &ArticulatedModel, points: usize) -> Result<Vec<u8>, String> {
    let f = model.w_from_part.len();
    let mut a = ndarray::Array3::<f64>::from_elem((f, points, 3), f64::NAN);
    for (pi, part) in model.parts.iter().enumerate() {
        for (k, &p) in part.points.iter().enumerate() {
            if p >= points {
                continue;
            }
            for fi in 0..f {
                let x = model.w_from_part[fi][pi] * part.shape_in_part[k];
                a[[fi, p, 0]] = x.x;
                a[[fi, p, 1]] = x.y;
                a[[fi, p, 2]] = x.z;
            }
        }
    }
    npy_bytes(&a)
}

/// Joint angles as a J × F `.npy` array.
pub fn angles_npy(model: &ArticulatedModel) -> Result<Vec<u8>, String> {
    let f = model.w_from_part.len();
    let mut a = ndarray::Array2::<f64>::zeros((model.joints.len(), f));
    for (j, joint) in model.joints.iter().enumerate() {
        for (fi, v) in joint.angles.iter().enumerate().take(f) {
            a[[j, fi]] = *v;
        }
    }
    npy_bytes(&a)
}

fn npy_bytes<A: ndarray_npy::WritableElement, D: ndarray::Dimension>(
    a: &ndarray::Array<A, D>,
) -> Result<Vec<u8>, String> {
    use ndarray_npy::WriteNpyExt;
    let mut buf = Vec::new();
    a.write_npy(&mut buf).map_err(|e| e.to_string())?;
    Ok(buf)
}

/// A colour per part (a qualitative palette that repeats after 12).
pub fn part_colour(part: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 12] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
        [57, 59, 121],
        [173, 73, 74],
    ];
    PALETTE[part % PALETTE.len()]
}

/// The recovered points of frame `frame` as an ASCII PLY point cloud coloured by part.
pub fn ply(model: &ArticulatedModel, frame: usize) -> Result<String, String> {
    if frame >= model.w_from_part.len() {
        return Err(format!(
            "frame {frame} is outside the model's {} frames",
            model.w_from_part.len()
        ));
    }
    let n: usize = model.parts.iter().map(|p| p.points.len()).sum();
    let mut out = format!(
        "ply\nformat ascii 1.0\ncomment asfm recovered points, frame {frame}\nelement vertex {n}\n\
         property double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
         property int part\nend_header\n"
    );
    for (pi, part) in model.parts.iter().enumerate() {
        let [r, g, b] = part_colour(pi);
        for s in &part.shape_in_part {
            let x = model.w_from_part[frame][pi] * s;
            let _ = writeln!(out, "{} {} {} {r} {g} {b} {pi}", x.x, x.y, x.z);
        }
    }
    Ok(out)
}

/// The model as pretty JSON.
pub fn model_json(model: &ArticulatedModel) -> Result<String, String> {
    serde_json::to_string_pretty(model).map_err(|e| e.to_string())
}

/// A URDF description and its meshes (file name relative to the URDF → OBJ text).
#[derive(Debug, Clone, PartialEq)]
pub struct Urdf {
    /// The URDF XML.
    pub urdf: String,
    /// `meshes/part_<i>.obj` → its text.
    pub meshes: Vec<(String, String)>,
}

/// The articulated model as URDF: a link per part whose visual mesh is the convex hull of its
/// points, a joint per edge with its axis, origin and limits from the recovered range.
///
/// URDF rotates a child link about its joint frame's origin, so each child link's frame is
/// its part frame moved to the joint location `J_c` (the orientation is the part's). The
/// joint origin is then the parent link → child link transform at joint value 0, computed from
/// the model's poses at the first frame where the joint is observed.
pub fn urdf(model: &ArticulatedModel, name: &str) -> Result<Urdf, String> {
    use asfm_types::geom::V3;
    if model.w_from_part.is_empty() {
        return Err("the model has no frames".into());
    }
    let link_from_part = crate::glb::link_from_part(model);
    let mut out = format!(
        "<?xml version=\"1.0\"?>\n<!-- written by asfm {} -->\n<robot name=\"{name}\">\n",
        env!("CARGO_PKG_VERSION")
    );
    let mut meshes = vec![];
    for (pi, part) in model.parts.iter().enumerate() {
        let pts = crate::glb::shape_in_link(part, &link_from_part[pi]);
        let [r, g, b] = part_colour(pi);
        let _ = writeln!(out, "  <link name=\"part_{pi}\">");
        if let Some(obj) = hull_obj(&pts) {
            let file = format!("meshes/part_{pi}.obj");
            let _ = writeln!(
                out,
                "    <visual>\n      <geometry><mesh filename=\"{file}\"/></geometry>\n      <material name=\"part_{pi}\"><color rgba=\"{} {} {} 1\"/></material>\n    </visual>",
                r as f64 / 255.0,
                g as f64 / 255.0,
                b as f64 / 255.0
            );
            meshes.push((file, obj));
        }
        let _ = writeln!(out, "  </link>");
    }
    for (ji, j) in model.joints.iter().enumerate() {
        let origin = crate::glb::joint_origin(model, ji, &link_from_part);
        let axis = V3::from(j.axis_in_child).normalize();
        let kind = match j.kind {
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
            JointKind::Rigid => "fixed",
        };
        let t = origin.translation.vector;
        let (roll, pitch, yaw) = origin.rotation.euler_angles();
        let observed: Vec<f64> = j
            .angles
            .iter()
            .zip(&j.observed)
            .filter(|(_, o)| **o)
            .map(|(a, _)| *a)
            .collect();
        let lo = observed.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = observed.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(out, "  <joint name=\"joint_{ji}\" type=\"{kind}\">");
        let _ = writeln!(
            out,
            "    <parent link=\"part_{}\"/>\n    <child link=\"part_{}\"/>",
            j.parent, j.child
        );
        let _ = writeln!(
            out,
            "    <origin xyz=\"{} {} {}\" rpy=\"{roll} {pitch} {yaw}\"/>",
            t.x, t.y, t.z
        );
        if j.kind != JointKind::Rigid {
            let _ = writeln!(out, "    <axis xyz=\"{} {} {}\"/>", axis.x, axis.y, axis.z);
            let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                (lo, hi)
            } else {
                (0.0, 0.0)
            };
            let _ = writeln!(
                out,
                "    <limit lower=\"{lo}\" upper=\"{hi}\" effort=\"0\" velocity=\"0\"/>"
            );
        }
        let _ = writeln!(out, "  </joint>");
    }
    out.push_str("</robot>\n");
    Ok(Urdf { urdf: out, meshes })
}

/// The convex hull of `points` as Wavefront OBJ text; `None` when it has no volume.
fn hull_obj(points: &[asfm_types::geom::P3]) -> Option<String> {
    let (verts, tris) = crate::glb::hull(points)?;
    let mut obj = String::from("# convex hull of a part's points, written by asfm\n");
    for v in &verts {
        let _ = writeln!(obj, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &tris {
        let _ = writeln!(obj, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    Some(obj)
}
