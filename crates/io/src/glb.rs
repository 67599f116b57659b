//! glTF 2.0 binary (`.glb`) export of an articulated model, so that it plays in Blender,
//! three.js or any glTF viewer.
//!
//! # Layout of the file
//!
//! - One top node `w` turns the world frame w (z up) into glTF's y-up convention (a rotation
//!   of −90° about x); every part without a parent hangs below it.
//! - One node per part, nested as the kinematic tree: a child part's node is a child of its
//!   parent part's node. A node's frame is the part's *link* frame: the part frame moved to the
//!   joint location `J_c` for a revolute joint (as in the URDF export), so that the joint turns
//!   the node about its own origin.
//! - Each part's node holds one mesh with two primitives: its points (mode `POINTS`) and the
//!   convex hull of its points (triangles, semi-transparent), both in the part's colour
//!   ([`crate::export::part_colour`]).
//! - One animation, `pass`, one key per frame at `frame × seconds_per_frame` seconds, linear
//!   interpolation:
//!   - a revolute joint animates its child node's rotation, `rest · R(axis, φ_f)` with `rest`
//!     the joint's origin at φ = 0 and `axis` the unit axis in the child's link frame; its
//!     translation is constant;
//!   - a prismatic joint animates the translation `t_rest + rest · (axis d_f)`;
//!   - a part without a parent (the root) animates its whole pose `w_from_part` (constant for
//!     a main body fixed in w); a child without a joint animates its pose relative to its
//!     parent; a rigid joint is a constant transform.
//! - Every part node's `extras` say which part and joint it is and, for a joint, its kind, its
//!   axis in the link frame and its rest rotation, so that a reader can turn the animated
//!   rotation back into the joint angle: `R(axis, φ) = rest⁻¹ · rotation`.
//!
//! Floats are 32-bit in glTF: positions and quaternions carry about 7 significant digits, so
//! an angle read back from the animation agrees with the model's to about 1e-7 rad.

use crate::export::part_colour;
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{ArticulatedModel, JointKind};
use gltf::json;
use json::validation::Checked::Valid;
use json::validation::USize64;
use nalgebra::UnitQuaternion;
use std::borrow::Cow;

/// Choices for [`glb`].
#[derive(Debug, Clone, PartialEq)]
pub struct GlbOptions {
    /// Name of the scene and of the asset's generator note.
    pub name: String,
    /// Animation time of one frame, seconds (default 0.1: a 100-frame pass plays in 10 s).
    /// Must be positive and finite.
    pub seconds_per_frame: f64,
    /// Also write each part's convex hull as a triangle mesh (default true).
    pub hulls: bool,
}

impl Default for GlbOptions {
    fn default() -> Self {
        Self {
            name: "asfm_model".into(),
            seconds_per_frame: 0.1,
            hulls: true,
        }
    }
}

/// A part's shape points in its link frame (`link_from_part`, see [`link_from_part`]); the
/// URDF and glTF exports share it.
pub(crate) fn shape_in_link(part: &asfm_types::ModelPart, link_from_part: &Iso3) -> Vec<P3> {
    part.shape_in_part
        .iter()
        .map(|p| link_from_part * p)
        .collect()
}

/// The part frame moved to the joint location of a revolute joint to its parent (identity
/// otherwise): `link_from_part` per part. The URDF and glTF exports share it.
pub(crate) fn link_from_part(model: &ArticulatedModel) -> Vec<Iso3> {
    let mut link_from_part = vec![Iso3::identity(); model.parts.len()];
    for j in &model.joints {
        if j.kind == JointKind::Revolute && j.child < link_from_part.len() {
            link_from_part[j.child] = Iso3::translation(
                -j.location_in_child.x,
                -j.location_in_child.y,
                -j.location_in_child.z,
            );
        }
    }
    link_from_part
}

/// `parent_link_from_child_link` of `joint` at joint value 0 (the joint's origin), from the
/// model's poses at the first frame where the joint is observed.
pub(crate) fn joint_origin(
    model: &ArticulatedModel,
    joint: usize,
    link_from_part: &[Iso3],
) -> Iso3 {
    let j = &model.joints[joint];
    let f = j
        .observed
        .iter()
        .position(|o| *o)
        .unwrap_or(0)
        .min(model.w_from_part.len().saturating_sub(1));
    let q = j.angles.get(f).copied().unwrap_or(0.0);
    let w = &model.w_from_part[f];
    let parent_link_from_child_link = link_from_part[j.parent]
        * w[j.parent].inverse()
        * w[j.child]
        * link_from_part[j.child].inverse();
    let axis = V3::from(j.axis_in_child).normalize();
    match j.kind {
        JointKind::Revolute => parent_link_from_child_link * Iso3::rotation(-axis * q),
        JointKind::Prismatic => {
            parent_link_from_child_link * Iso3::translation(-axis.x * q, -axis.y * q, -axis.z * q)
        }
        JointKind::Rigid => parent_link_from_child_link,
    }
}

/// The binary buffer and the accessors written into it.
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

impl Builder {
    /// Appends `data` (f32 or u32 values) as one buffer view and one accessor.
    fn accessor(
        &mut self,
        bytes: Vec<u8>,
        count: usize,
        type_: json::accessor::Type,
        component: json::accessor::ComponentType,
        target: Option<json::buffer::Target>,
        min_max: Option<(Vec<f32>, Vec<f32>)>,
    ) -> json::Index<json::Accessor> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        let length = bytes.len();
        self.bin.extend_from_slice(&bytes);
        let view = self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(length),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: None,
        });
        let (min, max) = match min_max {
            Some((lo, hi)) => (Some(serde_json::json!(lo)), Some(serde_json::json!(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A float accessor of `n`-vectors; `bounds` adds the min/max glTF requires for positions
    /// and animation inputs.
    fn floats(
        &mut self,
        values: &[f32],
        n: usize,
        target: Option<json::buffer::Target>,
        bounds: bool,
    ) -> json::Index<json::Accessor> {
        use json::accessor::Type;
        let type_ = match n {
            1 => Type::Scalar,
            3 => Type::Vec3,
            _ => Type::Vec4,
        };
        let min_max = bounds.then(|| {
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            for chunk in values.chunks(n) {
                for (k, v) in chunk.iter().enumerate() {
                    lo[k] = lo[k].min(*v);
                    hi[k] = hi[k].max(*v);
                }
            }
            (lo, hi)
        });
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.accessor(
            bytes,
            values.len() / n,
            type_,
            json::accessor::ComponentType::F32,
            target,
            min_max,
        )
    }
}

fn quat(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
}

fn vec3(v: &V3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn raw(value: serde_json::Value) -> json::Extras {
    serde_json::value::to_raw_value(&value).ok()
}

/// What animates a part's node.
enum Motion {
    /// A constant local transform.
    Fixed(Iso3),
    /// Constant translation, rotation per frame.
    Rotation([f32; 3], Vec<[f32; 4]>),
    /// Constant rotation, translation per frame.
    Translation([f32; 4], Vec<[f32; 3]>),
    /// The whole local transform per frame.
    Pose(Vec<Iso3>),
}

/// The model as a `.glb` file ([module docs](self) for the layout). Fails on a model without
/// frames or whose parents form a cycle, and on a non-positive `seconds_per_frame`.
pub fn glb(model: &ArticulatedModel, options: &GlbOptions) -> Result<Vec<u8>, String> {
    let frames = model.w_from_part.len();
    if frames == 0 {
        return Err("the model has no frames".into());
    }
    if !(options.seconds_per_frame.is_finite() && options.seconds_per_frame > 0.0) {
        return Err(format!(
            "seconds_per_frame is {}; it must be positive",
            options.seconds_per_frame
        ));
    }
    let n = model.parts.len();
    for (i, part) in model.parts.iter().enumerate() {
        let mut at = part.parent;
        let mut steps = 0;
        while let Some(p) = at {
            if p >= n || steps > n {
                return Err(format!(
                    "part {i}: its parents form a cycle or leave the model"
                ));
            }
            at = model.parts[p].parent;
            steps += 1;
        }
        if let Some(j) = part.joint
            && model.joints.get(j).is_none_or(|joint| joint.child != i)
        {
            return Err(format!(
                "part {i}: joint {j} is not the joint to its parent"
            ));
        }
    }
    let link_from_part = link_from_part(model);
    let mut b = Builder {
        root: json::Root::default(),
        bin: Vec::new(),
    };
    b.root.asset = json::Asset {
        copyright: None,
        extensions: None,
        extras: None,
        generator: Some(format!("asfm {}", env!("CARGO_PKG_VERSION"))),
        min_version: None,
        version: "2.0".into(),
    };

    // Materials: per part a points colour and a semi-transparent hull.
    let mut point_material = Vec::with_capacity(n);
    let mut hull_material = Vec::with_capacity(n);
    for pi in 0..n {
        let [r, g, bl] = part_colour(pi);
        let rgb = [r as f32 / 255.0, g as f32 / 255.0, bl as f32 / 255.0];
        let material = |alpha: f32, name: String| json::Material {
            alpha_mode: Valid(if alpha < 1.0 {
                json::material::AlphaMode::Blend
            } else {
                json::material::AlphaMode::Opaque
            }),
            double_sided: true,
            name: Some(name),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor([
                    rgb[0], rgb[1], rgb[2], alpha,
                ]),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.8),
                ..Default::default()
            },
            ..Default::default()
        };
        point_material.push(b.root.push(material(1.0, format!("part_{pi}_points"))));
        hull_material.push(b.root.push(material(0.35, format!("part_{pi}_hull"))));
    }

    // Meshes.
    let mut meshes = Vec::with_capacity(n);
    for (pi, part) in model.parts.iter().enumerate() {
        let pts = shape_in_link(part, &link_from_part[pi]);
        if pts.is_empty() {
            meshes.push(None);
            continue;
        }
        let flat: Vec<f32> = pts.iter().flat_map(|p| vec3(&p.coords)).collect();
        let positions = b.floats(&flat, 3, Some(json::buffer::Target::ArrayBuffer), true);
        let primitive = |positions, indices, material, mode| json::mesh::Primitive {
            attributes: [(Valid(json::mesh::Semantic::Positions), positions)].into(),
            extensions: None,
            extras: None,
            indices,
            material: Some(material),
            mode: Valid(mode),
            targets: None,
        };
        let mut primitives = vec![primitive(
            positions,
            None,
            point_material[pi],
            json::mesh::Mode::Points,
        )];
        if options.hulls
            && let Some((verts, tris)) = hull(&pts)
        {
            let flat: Vec<f32> = verts.iter().flat_map(|p| vec3(&p.coords)).collect();
            let positions = b.floats(&flat, 3, Some(json::buffer::Target::ArrayBuffer), true);
            let idx: Vec<u8> = tris
                .iter()
                .flatten()
                .flat_map(|i| i.to_le_bytes())
                .collect();
            let indices = b.accessor(
                idx,
                tris.len() * 3,
                json::accessor::Type::Scalar,
                json::accessor::ComponentType::U32,
                Some(json::buffer::Target::ElementArrayBuffer),
                None,
            );
            primitives.push(primitive(
                positions,
                Some(indices),
                hull_material[pi],
                json::mesh::Mode::Triangles,
            ));
        }
        meshes.push(Some(b.root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some(format!("part_{pi}")),
            primitives,
            weights: None,
        })));
    }

    // How each part's node moves.
    let motions: Vec<Motion> = (0..n)
        .map(|pi| {
            let part = &model.parts[pi];
            let local = |f: usize| match part.parent {
                None => model.w_from_part[f][pi] * link_from_part[pi].inverse(),
                Some(p) => {
                    link_from_part[p]
                        * model.w_from_part[f][p].inverse()
                        * model.w_from_part[f][pi]
                        * link_from_part[pi].inverse()
                }
            };
            match (part.parent, part.joint) {
                (Some(_), Some(j)) => {
                    let joint = &model.joints[j];
                    let origin = joint_origin(model, j, &link_from_part);
                    let axis = V3::from(joint.axis_in_child).normalize();
                    match joint.kind {
                        JointKind::Revolute => Motion::Rotation(
                            vec3(&origin.translation.vector),
                            joint
                                .angles
                                .iter()
                                .map(|q| quat(&(origin.rotation * UnitQuaternion::new(axis * *q))))
                                .collect(),
                        ),
                        JointKind::Prismatic => Motion::Translation(
                            quat(&origin.rotation),
                            joint
                                .angles
                                .iter()
                                .map(|d| {
                                    vec3(
                                        &(origin.translation.vector
                                            + origin.rotation * (axis * *d)),
                                    )
                                })
                                .collect(),
                        ),
                        JointKind::Rigid => Motion::Fixed(origin),
                    }
                }
                _ => {
                    let poses: Vec<Iso3> = (0..frames).map(local).collect();
                    let constant = poses.windows(2).all(|w| w[0] == w[1]);
                    if constant {
                        Motion::Fixed(poses[0])
                    } else {
                        Motion::Pose(poses)
                    }
                }
            }
        })
        .collect();

    // Nodes: index of part pi's node is pi + 1 (node 0 is `w`).
    let node_index = |pi: usize| json::Index::<json::Node>::new(pi as u32 + 1);
    let w_children: Vec<_> = (0..n)
        .filter(|pi| model.parts[*pi].parent.is_none())
        .map(node_index)
        .collect();
    let y_up = UnitQuaternion::from_axis_angle(&V3::x_axis(), -std::f64::consts::FRAC_PI_2);
    b.root.push(json::Node {
        name: Some("w".into()),
        rotation: Some(json::scene::UnitQuaternion(quat(&y_up))),
        children: (!w_children.is_empty()).then_some(w_children),
        extras: raw(serde_json::json!({
            "asfm": "the world frame w (Hill frame, z up) turned to glTF's y up"
        })),
        ..Default::default()
    });
    for pi in 0..n {
        let children: Vec<_> = (0..n)
            .filter(|c| model.parts[*c].parent == Some(pi))
            .map(node_index)
            .collect();
        let (translation, rotation) = match &motions[pi] {
            Motion::Fixed(iso) => (vec3(&iso.translation.vector), quat(&iso.rotation)),
            Motion::Rotation(t, r) => (*t, r[0]),
            Motion::Translation(r, t) => (t[0], *r),
            Motion::Pose(p) => (vec3(&p[0].translation.vector), quat(&p[0].rotation)),
        };
        let part = &model.parts[pi];
        let mut extras = serde_json::json!({ "part": pi, "points": part.points.len() });
        if let Some(j) = part.joint {
            let joint = &model.joints[j];
            extras["joint"] = serde_json::json!(j);
            extras["kind"] = serde_json::json!(match joint.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
                JointKind::Rigid => "rigid",
            });
            extras["axis"] = serde_json::json!(vec3(&V3::from(joint.axis_in_child).normalize()));
            let origin = joint_origin(model, j, &link_from_part);
            extras["rest_rotation"] = serde_json::json!(quat(&origin.rotation));
        }
        b.root.push(json::Node {
            name: Some(format!("part_{pi}")),
            mesh: meshes[pi],
            translation: Some(translation),
            rotation: Some(json::scene::UnitQuaternion(rotation)),
            children: (!children.is_empty()).then_some(children),
            extras: raw(extras),
            ..Default::default()
        });
    }
    b.root.push(json::Scene {
        extensions: None,
        extras: None,
        name: Some(options.name.clone()),
        nodes: vec![json::Index::new(0)],
    });
    b.root.scene = Some(json::Index::new(0));

    // The animation.
    let times: Vec<f32> = (0..frames)
        .map(|f| (f as f64 * options.seconds_per_frame) as f32)
        .collect();
    if frames > 1 && motions.iter().any(|m| !matches!(m, Motion::Fixed(_))) {
        let input = b.floats(&times, 1, None, true);
        let mut channels = Vec::new();
        let mut samplers: Vec<json::animation::Sampler> = Vec::new();
        let mut channel = |b: &mut Builder,
                           pi: usize,
                           path: json::animation::Property,
                           values: Vec<f32>,
                           width: usize| {
            let output = b.floats(&values, width, None, false);
            samplers.push(json::animation::Sampler {
                extensions: None,
                extras: None,
                input,
                interpolation: Valid(json::animation::Interpolation::Linear),
                output,
            });
            channels.push(json::animation::Channel {
                sampler: json::Index::new(samplers.len() as u32 - 1),
                target: json::animation::Target {
                    extensions: None,
                    extras: None,
                    node: node_index(pi),
                    path: Valid(path),
                },
                extensions: None,
                extras: None,
            });
        };
        use json::animation::Property;
        for (pi, m) in motions.iter().enumerate() {
            match m {
                Motion::Fixed(_) => {}
                Motion::Rotation(_, r) => {
                    channel(&mut b, pi, Property::Rotation, r.concat(), 4);
                }
                Motion::Translation(_, t) => {
                    channel(&mut b, pi, Property::Translation, t.concat(), 3);
                }
                Motion::Pose(p) => {
                    let t: Vec<f32> = p
                        .iter()
                        .flat_map(|iso| vec3(&iso.translation.vector))
                        .collect();
                    let r: Vec<f32> = p.iter().flat_map(|iso| quat(&iso.rotation)).collect();
                    channel(&mut b, pi, Property::Translation, t, 3);
                    channel(&mut b, pi, Property::Rotation, r, 4);
                }
            }
        }
        b.root.push(json::Animation {
            extensions: None,
            extras: raw(serde_json::json!({
                "seconds_per_frame": options.seconds_per_frame,
                "frames": frames,
            })),
            channels,
            name: Some("pass".into()),
            samplers,
        });
    }

    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    b.root.push(json::Buffer {
        byte_length: USize64::from(b.bin.len()),
        name: None,
        uri: None,
        extensions: None,
        extras: None,
    });
    let json_bytes = b.root.to_vec().map_err(|e| e.to_string())?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0, // to_vec computes it
        },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(b.bin)),
    };
    glb.to_vec().map_err(|e| e.to_string())
}

/// The convex hull of `points` (vertices, triangles); `None` when it has no volume.
pub(crate) fn hull(points: &[P3]) -> Option<(Vec<P3>, Vec<[u32; 3]>)> {
    use parry3d_f64::math::Vector3 as PVec;
    if points.len() < 4 {
        return None;
    }
    let pts: Vec<PVec> = points.iter().map(|p| PVec::new(p.x, p.y, p.z)).collect();
    let (verts, tris) = parry3d_f64::transformation::try_convex_hull(&pts).ok()?;
    if verts.len() < 4 {
        return None;
    }
    Some((verts.iter().map(|v| P3::new(v.x, v.y, v.z)).collect(), tris))
}

/// Reads a `.glb` written by [`glb`] back (parsing and validating it with the gltf crate) and
/// returns each revolute joint's angle per frame, decoded from its animated rotation through
/// the node's `extras` (`R(axis, φ) = rest⁻¹ · rotation`): `(joint index, angles)` in node
/// order. Angles are wrapped to (−π, π].
pub fn revolute_angles(bytes: &[u8]) -> Result<Vec<(usize, Vec<f64>)>, String> {
    let doc = gltf::Gltf::from_slice(bytes).map_err(|e| e.to_string())?;
    let blob = doc.blob.as_deref().ok_or("the file has no BIN chunk")?;
    let mut out = Vec::new();
    for node in doc.nodes() {
        let Some(extras) = node.extras().as_ref() else {
            continue;
        };
        let extras: serde_json::Value =
            serde_json::from_str(extras.get()).map_err(|e| e.to_string())?;
        if extras["kind"] != "revolute" {
            continue;
        }
        let joint = extras["joint"]
            .as_u64()
            .ok_or("a joint node without `joint`")? as usize;
        let floats = |key: &str| -> Result<Vec<f64>, String> {
            extras[key]
                .as_array()
                .ok_or_else(|| format!("node {}: no `{key}`", node.index()))?
                .iter()
                .map(|v| v.as_f64().ok_or_else(|| format!("`{key}` is not numbers")))
                .collect()
        };
        let (axis, rest) = (floats("axis")?, floats("rest_rotation")?);
        if axis.len() != 3 || rest.len() != 4 {
            return Err(format!(
                "node {}: bad `axis` or `rest_rotation`",
                node.index()
            ));
        }
        let axis = V3::new(axis[0], axis[1], axis[2]);
        let rest = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rest[3], rest[0], rest[1], rest[2],
        ));
        // The joint angle of a node rotation (glTF's x, y, z, w): twice the atan2 of the
        // rotation from the rest pose, about the axis.
        let angle_of = |q: [f32; 4]| {
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[3] as f64,
                q[0] as f64,
                q[1] as f64,
                q[2] as f64,
            ));
            let r = rest.inverse() * q;
            2.0 * r.imag().dot(&axis).atan2(r.w)
        };
        let mut angles = None;
        for anim in doc.animations() {
            for ch in anim.channels() {
                if ch.target().node().index() != node.index()
                    || ch.target().property() != gltf::animation::Property::Rotation
                {
                    continue;
                }
                let reader = ch.reader(|_| Some(blob));
                if let Some(gltf::animation::util::ReadOutputs::Rotations(r)) =
                    reader.read_outputs()
                {
                    angles = Some(
                        r.into_f32()
                            .map(|q| {
                                let phi = angle_of(q);
                                let tau = std::f64::consts::TAU;
                                phi - tau * (phi / tau).round()
                            })
                            .collect::<Vec<f64>>(),
                    );
                }
            }
        }
        let (_, rotation, _) = node.transform().decomposed();
        let angles = angles.unwrap_or_else(|| {
            // Not animated (a single frame): the node's own rotation.
            vec![angle_of(rotation)]
        });
        out.push((joint, angles));
    }
    Ok(out)
}
