//! # asfm-python: the `asfm._asfm` extension module
//!
//! The thin PyO3 layer of the `asfm` Python package (polars / pydantic-core style): the core
//! stays the Rust library, this crate converts at the boundary and calls it.
//!
//! - Artifacts are Python classes wrapping the Rust values ([`Observations`], [`Truth`],
//!   [`Model`], ...); their arrays are handed out as new numpy arrays (the numpy crate), and
//!   their plain records (a model's parts and joints) as dicts.
//! - Stage parameters come as keyword arguments: they are laid over the stage's `Params`
//!   defaults as JSON and parsed with serde (`deny_unknown_fields`), so a misspelt name is a
//!   [`ParameterError`] that names it, exactly as `--set` would.
//! - Each stage runs with the GIL released (`Python::detach`); its progress reaches a Python
//!   callable `progress(event, what, n)` (the Python side maps it to tqdm), called with the
//!   GIL re-acquired.
//! - Errors: a stage's error becomes [`StageError`] with the stage's own message, a bad
//!   parameter [`ParameterError`], an unreadable file [`ArtifactError`]; all derive from
//!   [`AsfmError`].
//!
//! The Python-facing documentation (shapes, units) is in `asfm/_asfm.pyi` and the package's
//! docstrings.
#![deny(missing_docs)]
// No `unsafe` of our own here; PyO3's macros expand to FFI glue that uses it, which is why
// this crate cannot take the workspace's `unsafe_code = "forbid"` (Cargo.toml).

use asfm_types::{Artifact, JointKind, Progress};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::PathBuf;
use std::sync::Arc;

pyo3::create_exception!(
    _asfm,
    AsfmError,
    PyException,
    "Base class of every asfm error."
);
pyo3::create_exception!(
    _asfm,
    StageError,
    AsfmError,
    "A stage refused its input or failed numerically; the message is the stage's."
);
pyo3::create_exception!(
    _asfm,
    ParameterError,
    AsfmError,
    "A stage parameter is unknown or out of range; the message names it."
);
pyo3::create_exception!(
    _asfm,
    ArtifactError,
    AsfmError,
    "A file could not be read or is not the artifact expected."
);

fn stage_err(e: impl std::fmt::Display) -> PyErr {
    StageError::new_err(e.to_string())
}

fn artifact_err(e: impl std::fmt::Display) -> PyErr {
    ArtifactError::new_err(e.to_string())
}

/// Lays `over` onto `base` (objects merged key by key, anything else replaced).
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// A stage's params: its defaults with the keyword arguments laid over them.
fn params<P: Serialize + DeserializeOwned + Default>(
    py: Python<'_>,
    stage: &str,
    kwargs: Option<&Bound<'_, PyDict>>,
    skip: &[&str],
) -> PyResult<P> {
    let mut value = serde_json::to_value(P::default())
        .map_err(|e| ParameterError::new_err(format!("{stage}: {e}")))?;
    if let Some(kw) = kwargs {
        let kw = kw.copy()?;
        for k in skip {
            if kw.contains(k)? {
                kw.del_item(k)?;
            }
        }
        let text: String = py.import("json")?.call_method1("dumps", (kw,))?.extract()?;
        let over: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| ParameterError::new_err(format!("{stage}: {e}")))?;
        merge(&mut value, over);
    }
    serde_json::from_value(value).map_err(|e| ParameterError::new_err(format!("{stage}: {e}")))
}

/// Forwards a stage's progress to a Python callable `progress(event, what, n)`.
struct PyProgress {
    callback: Option<Py<PyAny>>,
}

impl PyProgress {
    fn call(&self, event: &str, what: &str, n: u64) {
        if let Some(cb) = &self.callback {
            Python::attach(|py| {
                if let Err(e) = cb.call1(py, (event, what, n)) {
                    // A failing progress callback must not abort the stage: report it once.
                    e.print(py);
                }
            });
        }
    }
}

impl Progress for PyProgress {
    fn start(&self, what: &str, total: u64) {
        self.call("start", what, total);
    }
    fn advance(&self, steps: u64) {
        self.call("advance", "", steps);
    }
    fn message(&self, text: &str) {
        self.call("message", text, 0);
    }
    fn finish(&self) {
        self.call("finish", "", 0);
    }
}

fn progress_of(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<PyProgress> {
    let callback = match kwargs {
        Some(kw) => kw
            .get_item("progress")?
            .filter(|p| !p.is_none())
            .map(|p| p.unbind()),
        None => None,
    };
    Ok(PyProgress { callback })
}

macro_rules! wrapper {
    ($name:ident, $rust:ty, $doc:literal) => {
        wrapper!($name, $rust, $doc, {});
    };
    ($name:ident, $rust:ty, $doc:literal, { $($methods:tt)* }) => {
        #[doc = $doc]
        #[pyclass(frozen, module = "asfm._asfm")]
        pub struct $name {
            inner: Arc<$rust>,
        }

        impl $name {
            fn new(value: $rust) -> Self {
                Self {
                    inner: Arc::new(value),
                }
            }
        }

        #[pymethods]
        impl $name {
            /// The artifact's one-line-per-fact summary (as `asfm inspect` prints it).
            fn summary(&self) -> Vec<String> {
                self.inner.summary()
            }

            fn __repr__(&self) -> String {
                format!(
                    "<asfm.{} {}>",
                    stringify!($name),
                    self.inner.summary().first().cloned().unwrap_or_default()
                )
            }

            /// Writes the artifact to `path` (an `.asfm` file that `asfm.load` and the CLI read).
            fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
                let inner = self.inner.clone();
                py.detach(move || {
                    asfm_io::write_artifact(
                        &path,
                        inner.as_ref(),
                        &asfm_io::Provenance::new("python", 1),
                    )
                })
                .map(|_header| ())
                .map_err(artifact_err)
            }

            $($methods)*
        }
    };
}

wrapper!(
    Observations,
    asfm_types::Observations,
    "The tracks and (when known) the cameras.",
    {
        /// Builds observations from a 2F × P trajectory matrix (rows 2f and 2f + 1 are frame f's
        /// u and v, pixels) and an optional F × P visibility mask (default: the finite entries).
        /// Without cameras only the camera-free stages apply (segment in LSA mode, factor).
        #[staticmethod]
        #[pyo3(signature = (tracks, mask=None))]
        fn from_tracks(
            tracks: PyReadonlyArray2<'_, f64>,
            mask: Option<PyReadonlyArray2<'_, bool>>,
        ) -> PyResult<Self> {
            let w = tracks.as_array();
            let (rows, points) = w.dim();
            if rows % 2 != 0 || rows == 0 || points == 0 {
                return Err(StageError::new_err(format!(
                    "tracks must be 2F × P with F, P > 0; got {rows} × {points}"
                )));
            }
            let frames = rows / 2;
            let mask = mask.map(|m| m.as_array().to_owned());
            if let Some(m) = &mask
                && m.dim() != (frames, points)
            {
                return Err(StageError::new_err(format!(
                    "mask must be F × P = {frames} × {points}; got {:?}",
                    m.dim()
                )));
            }
            let mut uv = Vec::with_capacity(frames * points);
            let mut visible = Vec::with_capacity(frames * points);
            for f in 0..frames {
                for p in 0..points {
                    let (u, v) = (w[(2 * f, p)], w[(2 * f + 1, p)]);
                    let seen = match &mask {
                        Some(m) => m[(f, p)],
                        None => u.is_finite() && v.is_finite(),
                    };
                    if seen && !(u.is_finite() && v.is_finite()) {
                        return Err(StageError::new_err(format!(
                            "frame {f}, point {p}: marked visible but not finite ({u}, {v})"
                        )));
                    }
                    uv.push(if seen { [u, v] } else { [0.0, 0.0] });
                    visible.push(seen);
                }
            }
            let tracks = asfm_types::TrajectoryMatrix::from_parts(frames, points, uv, visible)
                .ok_or_else(|| StageError::new_err("inconsistent track sizes"))?;
            let obs = asfm_types::Observations {
                times_s: (0..frames).map(|f| f as f64).collect(),
                cameras: None,
                tracks,
                point_ids: (0..points as u64).collect(),
                source: "python".into(),
            };
            obs.validate().map_err(stage_err)?;
            Ok(Self::new(obs))
        }

        /// Number of frames F.
        #[getter]
        fn frames(&self) -> usize {
            self.inner.frames()
        }

        /// Number of points P.
        #[getter]
        fn points(&self) -> usize {
            self.inner.points()
        }

        /// The 2F × P trajectory matrix, pixels: row 2f is frame f's u, row 2f + 1 its v; NaN
        /// where the point is not seen.
        #[getter]
        fn tracks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
            let o = &self.inner;
            let (f, p) = (o.frames(), o.points());
            let mut w = ndarray::Array2::from_elem((2 * f, p), f64::NAN);
            for fi in 0..f {
                for (pi, uv) in o.tracks.frame(fi) {
                    w[(2 * fi, pi)] = uv[0];
                    w[(2 * fi + 1, pi)] = uv[1];
                }
            }
            w.into_pyarray(py)
        }

        /// The F × P visibility mask (bool).
        #[getter]
        fn mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
            let o = &self.inner;
            let (f, p) = (o.frames(), o.points());
            let mut m = ndarray::Array2::from_elem((f, p), false);
            for fi in 0..f {
                for (pi, seen) in o.tracks.mask_row(fi).iter().enumerate() {
                    m[(fi, pi)] = *seen;
                }
            }
            m.into_pyarray(py)
        }

        /// The points' ids (length P, uint64).
        #[getter]
        fn point_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
            self.inner.point_ids.clone().into_pyarray(py)
        }

        /// Frame times, seconds (length F).
        #[getter]
        fn times_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
            self.inner.times_s.clone().into_pyarray(py)
        }

        /// Whether the cameras are known.
        #[getter]
        fn has_cameras(&self) -> bool {
            self.inner.has_cameras()
        }

        /// The cameras as a dict of arrays, or None: `w_from_cam` (F × 4 × 4 homogeneous
        /// transforms, model units), `centers_in_w` (F × 3), `intrinsics` (F × 4: fx, fy, cx, cy
        /// in pixels), `image_size` (F × 2: width, height), `sun_in_w` (F × 3 unit vectors, NaN
        /// when unknown).
        #[getter]
        fn cameras<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
            let Some(cams) = &self.inner.cameras else {
                return Ok(None);
            };
            let f = cams.len();
            let mut pose = ndarray::Array3::zeros((f, 4, 4));
            let mut centers = ndarray::Array2::zeros((f, 3));
            let mut intr = ndarray::Array2::zeros((f, 4));
            let mut size = ndarray::Array2::<u32>::zeros((f, 2));
            let mut sun = ndarray::Array2::from_elem((f, 3), f64::NAN);
            for (i, c) in cams.iter().enumerate() {
                let h = c.w_from_cam.to_homogeneous();
                for r in 0..4 {
                    for k in 0..4 {
                        pose[(i, r, k)] = h[(r, k)];
                    }
                }
                let ctr = c.center_in_w();
                for k in 0..3 {
                    centers[(i, k)] = ctr[k];
                }
                let n = &c.intrinsics;
                for (k, v) in [n.fx, n.fy, n.cx, n.cy].into_iter().enumerate() {
                    intr[(i, k)] = v;
                }
                size[(i, 0)] = n.width;
                size[(i, 1)] = n.height;
                if let Some(s) = c.sun_in_w {
                    for k in 0..3 {
                        sun[(i, k)] = s[k];
                    }
                }
            }
            let d = PyDict::new(py);
            d.set_item("w_from_cam", pose.into_pyarray(py))?;
            d.set_item("centers_in_w", centers.into_pyarray(py))?;
            d.set_item("intrinsics", intr.into_pyarray(py))?;
            d.set_item("image_size", size.into_pyarray(py))?;
            d.set_item("sun_in_w", sun.into_pyarray(py))?;
            Ok(Some(d))
        }
    }
);
wrapper!(
    Truth,
    asfm_types::GroundTruth,
    "What only a simulation (or given labels) knows.",
    {
        /// The true part of every point (length P, int64).
        #[getter]
        fn labels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
            self.inner
                .point_part
                .iter()
                .map(|p| *p as i64)
                .collect::<Vec<_>>()
                .into_pyarray(py)
        }

        /// The true joints' angles per frame, radians (J × F; J = every joint, moving or not).
        #[getter]
        fn angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
            let rows: Vec<Vec<f64>> = self.inner.joints.iter().map(|j| j.angles.clone()).collect();
            rows_array(py, rows)
        }

        /// Per true joint a dict: `name`, `kind`, `moving`, `parent_component`, `child_component`,
        /// `axis_in_parent` (3), `location_in_parent` (3, model units).
        #[getter]
        fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
            let list = PyList::empty(py);
            for j in &self.inner.joints {
                let d = PyDict::new(py);
                d.set_item("name", &j.name)?;
                d.set_item("kind", kind_name(j.kind))?;
                d.set_item("moving", j.moving)?;
                d.set_item("parent_component", j.parent_component)?;
                d.set_item("child_component", j.child_component)?;
                d.set_item("axis_in_parent", vec3(py, &j.axis_in_parent))?;
                d.set_item("location_in_parent", vec3(py, &j.location_in_parent.coords))?;
                list.append(d)?;
            }
            Ok(list)
        }

        /// The effective rigid parts' parent (None for the root), in part order.
        #[getter]
        fn parents(&self) -> Vec<Option<usize>> {
            self.inner.parts.iter().map(|p| p.parent).collect()
        }

        /// The root part's index.
        #[getter]
        fn root(&self) -> usize {
            self.inner.root_part
        }
    }
);
wrapper!(
    RaySpace,
    asfm_types::RaySpace,
    "Rayspace output: per point the stationary flag and 3D estimates.",
    {
        /// Per point whether it was found stationary (on the main body), length P.
        #[getter]
        fn stationary<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
            self.inner
                .points
                .iter()
                .map(|p| p.stationary)
                .collect::<Vec<_>>()
                .into_pyarray(py)
        }
    }
);
wrapper!(
    Segmentation,
    asfm_types::Segmentation,
    "A segment label per point.",
    {
        /// The segment of every point (length P, int64; −1 for unlabelled).
        #[getter]
        fn labels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
            labels_array(py, &self.inner.labels)
        }

        /// Number of segments.
        #[getter]
        fn segments(&self) -> usize {
            self.inner.segments
        }

        /// The main body's segment, if known.
        #[getter]
        fn main_body(&self) -> Option<usize> {
            self.inner.main_body
        }
    }
);
wrapper!(
    RigidBodies,
    asfm_types::RigidBodies,
    "Rigid output: per segment its motion and shape."
);
wrapper!(
    Merged,
    asfm_types::Merged,
    "Segments after merging, with their rigid bodies.",
    {
        /// The merged component of every point (length P, int64; −1 for unlabelled).
        #[getter]
        fn labels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
            labels_array(py, &self.inner.segmentation.labels)
        }
    }
);
wrapper!(
    KinematicChain,
    asfm_types::KinematicChain,
    "The kinematic tree over the merged components.",
    {
        /// Each component's parent in the tree (None for the root and isolated components).
        #[getter]
        fn parents(&self) -> Vec<Option<usize>> {
            self.inner.parent.clone()
        }

        /// The root component.
        #[getter]
        fn root(&self) -> usize {
            self.inner.root
        }
    }
);
wrapper!(
    Model,
    asfm_types::ArticulatedModel,
    "The articulated model: parts, tree, joints, angles.",
    {
        /// Per part a dict: `points` (its trajectory-matrix columns, int64), `shape_in_part`
        /// (n × 3, model units, part frame), `parent` (None for the root), `joint` (the joint to
        /// its parent, or None).
        #[getter]
        fn parts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
            let list = PyList::empty(py);
            for p in &self.inner.parts {
                let d = PyDict::new(py);
                d.set_item(
                    "points",
                    p.points
                        .iter()
                        .map(|i| *i as i64)
                        .collect::<Vec<_>>()
                        .into_pyarray(py),
                )?;
                let shape: Vec<Vec<f64>> = p
                    .shape_in_part
                    .iter()
                    .map(|s| vec![s.x, s.y, s.z])
                    .collect();
                let shape = if shape.is_empty() {
                    ndarray::Array2::<f64>::zeros((0, 3)).into_pyarray(py)
                } else {
                    rows_array(py, shape)?
                };
                d.set_item("shape_in_part", shape)?;
                d.set_item("parent", p.parent)?;
                d.set_item("joint", p.joint)?;
                list.append(d)?;
            }
            Ok(list)
        }

        /// Per joint a dict: `parent`, `child` (parts), `kind` (`revolute`, `prismatic`, `rigid`),
        /// `axis_in_parent`, `axis_in_child` (unit 3-vectors), `location_in_parent`,
        /// `location_in_child` (3, model units), `angles` (F, radians or units), `observed`
        /// (F, bool), `range`, `axis_std_rad`, `location_std` (None when unknown).
        #[getter]
        fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
            let list = PyList::empty(py);
            for j in &self.inner.joints {
                let d = PyDict::new(py);
                d.set_item("parent", j.parent)?;
                d.set_item("child", j.child)?;
                d.set_item("kind", kind_name(j.kind))?;
                d.set_item("axis_in_parent", vec3(py, &j.axis_in_parent))?;
                d.set_item("axis_in_child", vec3(py, &j.axis_in_child))?;
                d.set_item("location_in_parent", vec3(py, &j.location_in_parent.coords))?;
                d.set_item("location_in_child", vec3(py, &j.location_in_child.coords))?;
                d.set_item("angles", j.angles.clone().into_pyarray(py))?;
                d.set_item("observed", j.observed.clone().into_pyarray(py))?;
                d.set_item("range", j.range)?;
                d.set_item("axis_std_rad", j.axis_std_rad)?;
                d.set_item("location_std", j.location_std)?;
                list.append(d)?;
            }
            Ok(list)
        }

        /// Every joint's value per frame (J × F; radians for revolute joints, model units for
        /// prismatic ones).
        #[getter]
        fn angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
            let frames = self.inner.w_from_part.len();
            if self.inner.joints.is_empty() {
                return Ok(ndarray::Array2::<f64>::zeros((0, frames)).into_pyarray(py));
            }
            rows_array(
                py,
                self.inner.joints.iter().map(|j| j.angles.clone()).collect(),
            )
        }

        /// Each part's parent (None for the root).
        #[getter]
        fn parents(&self) -> Vec<Option<usize>> {
            self.inner.parts.iter().map(|p| p.parent).collect()
        }

        /// The root part.
        #[getter]
        fn root(&self) -> usize {
            self.inner.root
        }

        /// Every part's pose per frame, `w_from_part` (F × parts × 4 × 4 homogeneous transforms).
        #[getter]
        fn w_from_part<'py>(
            &self,
            py: Python<'py>,
        ) -> Bound<'py, numpy::PyArray<f64, ndarray::Ix4>> {
            let m = &self.inner;
            let (f, n) = (m.w_from_part.len(), m.parts.len());
            let mut a = ndarray::Array4::zeros((f, n, 4, 4));
            for (fi, row) in m.w_from_part.iter().enumerate() {
                for (pi, iso) in row.iter().enumerate() {
                    let h = iso.to_homogeneous();
                    for r in 0..4 {
                        for c in 0..4 {
                            a[(fi, pi, r, c)] = h[(r, c)];
                        }
                    }
                }
            }
            a.into_pyarray(py)
        }

        /// The recovered 3D points per frame (F × P × 3, model units, NaN for points the model
        /// lacks); `points` is P (default: one past the largest point index).
        #[pyo3(signature = (points=None))]
        fn points_in_w<'py>(
            &self,
            py: Python<'py>,
            points: Option<usize>,
        ) -> Bound<'py, PyArray3<f64>> {
            let m = &self.inner;
            let p = points.unwrap_or_else(|| {
                m.parts
                    .iter()
                    .flat_map(|p| p.points.iter().copied())
                    .max()
                    .map_or(0, |x| x + 1)
            });
            let f = m.w_from_part.len();
            let mut a = ndarray::Array3::from_elem((f, p, 3), f64::NAN);
            for (pi, part) in m.parts.iter().enumerate() {
                for (k, &pt) in part.points.iter().enumerate() {
                    if pt >= p {
                        continue;
                    }
                    for fi in 0..f {
                        let x = m.w_from_part[fi][pi] * part.shape_in_part[k];
                        for c in 0..3 {
                            a[(fi, pt, c)] = x[c];
                        }
                    }
                }
            }
            a.into_pyarray(py)
        }

        /// The reprojection RMS over all inlier sightings, pixels.
        #[getter]
        fn reprojection_rms_px(&self) -> f64 {
            self.inner.reprojection_rms_px
        }

        /// The model as an animated glTF 2.0 binary (`.glb` bytes; see docs/FORMATS.md).
        #[pyo3(signature = (seconds_per_frame=0.1, hulls=true))]
        fn to_glb(&self, seconds_per_frame: f64, hulls: bool) -> PyResult<Vec<u8>> {
            asfm_io::glb::glb(
                &self.inner,
                &asfm_io::glb::GlbOptions {
                    seconds_per_frame,
                    hulls,
                    ..Default::default()
                },
            )
            .map_err(stage_err)
        }
    }
);
wrapper!(
    Evaluation,
    asfm_types::Evaluation,
    "The evaluate stage's metrics.",
    {
        /// The metrics as evaluation.json has them (nested dict, counts int, flags bool).
        fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
            json_to_py(py, &asfm_pipeline::evaluation_json(&self.inner))
        }

        /// One metric by dotted name (`joints.axis_error_deg`), None when unavailable.
        fn get(&self, key: &str) -> Option<f64> {
            self.inner.get(key).map(|v| nan_or(Some(v)))
        }
    }
);

fn nan_or(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn kind_name(k: JointKind) -> &'static str {
    match k {
        JointKind::Revolute => "revolute",
        JointKind::Prismatic => "prismatic",
        JointKind::Rigid => "rigid",
    }
}

fn vec3<'py>(py: Python<'py>, v: &asfm_types::geom::V3) -> Bound<'py, PyArray1<f64>> {
    vec![v.x, v.y, v.z].into_pyarray(py)
}

fn rows_array<'py>(py: Python<'py>, rows: Vec<Vec<f64>>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cols = rows.first().map_or(0, |r| r.len());
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    let a = ndarray::Array2::from_shape_vec((rows.len(), cols), flat)
        .map_err(|e| StageError::new_err(format!("ragged rows: {e}")))?;
    Ok(a.into_pyarray(py))
}

fn labels_array<'py>(py: Python<'py>, labels: &[Option<usize>]) -> Bound<'py, PyArray1<i64>> {
    labels
        .iter()
        .map(|l| l.map_or(-1, |s| s as i64))
        .collect::<Vec<_>>()
        .into_pyarray(py)
}

fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(stage_err)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A simulated scene: the observations and the truth.
#[pyclass(frozen, module = "asfm._asfm")]
pub struct Scene {
    /// The tracks and cameras.
    #[pyo3(get)]
    observations: Py<Observations>,
    /// The truth.
    #[pyo3(get)]
    truth: Py<Truth>,
}

#[pymethods]
impl Scene {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "<asfm.Scene {} frames × {} points>",
            self.observations.get().inner.frames(),
            self.observations.bind(py).get().inner.points()
        )
    }
}

/// Simulates a scene (sim's parameters as keywords, e.g. `route="flyby"`, `points=800`).
#[pyfunction]
#[pyo3(signature = (**kwargs))]
fn simulate(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Scene> {
    let p: asfm_sim::Params = params(py, "sim", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let out = py
        .detach(|| asfm_sim::run(&asfm_sim::Input::default(), &p, &progress))
        .map_err(stage_err)?;
    Ok(Scene {
        observations: Py::new(py, Observations::new(out.observations))?,
        truth: Py::new(py, Truth::new(out.truth))?,
    })
}

/// Reads tracks (and cameras, labels) CSV files as `asfm import` does; returns
/// `(observations, truth or None)`.
#[pyfunction]
#[pyo3(signature = (tracks, cameras=None, labels=None))]
fn import_tracks(
    py: Python<'_>,
    tracks: PathBuf,
    cameras: Option<PathBuf>,
    labels: Option<PathBuf>,
) -> PyResult<(Observations, Option<Truth>)> {
    let (obs, truth) = py
        .detach(|| asfm_io::import_csv(&tracks, cameras.as_deref(), labels.as_deref()))
        .map_err(artifact_err)?;
    Ok((Observations::new(obs), truth.map(Truth::new)))
}

/// Reads any artifact file (`.asfm`) and returns its typed object.
#[pyfunction]
fn load(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyAny>> {
    use asfm_types::ArtifactKind as K;
    let header = asfm_io::read_header(&path).map_err(artifact_err)?;
    fn read<A: Artifact + Send>(py: Python<'_>, path: &std::path::Path) -> PyResult<A> {
        py.detach(|| asfm_io::read_artifact::<A>(path))
            .map(|(_, a)| a)
            .map_err(artifact_err)
    }
    let obj = match header.kind {
        K::Observations => Py::new(py, Observations::new(read(py, &path)?))?.into_any(),
        K::Truth => Py::new(py, Truth::new(read(py, &path)?))?.into_any(),
        K::RaySpace => Py::new(py, RaySpace::new(read(py, &path)?))?.into_any(),
        K::Segmentation => Py::new(py, Segmentation::new(read(py, &path)?))?.into_any(),
        K::Rigid => Py::new(py, RigidBodies::new(read(py, &path)?))?.into_any(),
        K::Merged => Py::new(py, Merged::new(read(py, &path)?))?.into_any(),
        K::Chain => Py::new(py, KinematicChain::new(read(py, &path)?))?.into_any(),
        K::Model => Py::new(py, Model::new(read(py, &path)?))?.into_any(),
        K::Evaluation => Py::new(py, Evaluation::new(read(py, &path)?))?.into_any(),
        other => {
            return Err(ArtifactError::new_err(format!(
                "{}: a {other:?} artifact has no Python type yet",
                path.display()
            )));
        }
    };
    Ok(obj)
}

fn set_strings(py: Python<'_>, set: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    let mut out = Vec::new();
    if let Some(d) = set {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            let value = if let Ok(b) = v.extract::<bool>()
                && v.is_instance_of::<pyo3::types::PyBool>()
            {
                b.to_string()
            } else if v.is_instance_of::<pyo3::types::PyString>() {
                v.extract::<String>()?
            } else {
                py.import("builtins")?
                    .call_method1("repr", (v,))?
                    .extract()?
            };
            out.push(format!("{key}={value}"));
        }
    }
    Ok(out)
}

/// Runs the pipeline into the run folder `out` as `asfm run` does (same cache, same
/// artifacts, report.html unless `report=False`) and returns the evaluation as
/// evaluation.json has it (a dict), or None when the run has no evaluation.
#[pyfunction]
#[pyo3(signature = (out, config=None, set=None, until=None, oracle=None, force=false, report=true))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    out: PathBuf,
    config: Option<PathBuf>,
    set: Option<&Bound<'_, PyDict>>,
    until: Option<String>,
    oracle: Option<Vec<String>>,
    force: bool,
    report: bool,
) -> PyResult<Option<Py<PyAny>>> {
    let sets = set_strings(py, set)?;
    let stage = |s: &str| -> PyResult<asfm_pipeline::StageName> {
        s.parse().map_err(|e: String| ParameterError::new_err(e))
    };
    let until = until.as_deref().map(stage).transpose()?;
    let oracles = oracle
        .unwrap_or_default()
        .iter()
        .map(|s| stage(s))
        .collect::<PyResult<Vec<_>>>()?;
    let folder = out.join("config.toml");
    let path = config.or_else(|| folder.exists().then_some(folder));
    let text = match &path {
        Some(p) => Some(std::fs::read_to_string(p).map_err(|e| {
            ArtifactError::new_err(format!(
                "{}: cannot read the configuration: {e}",
                p.display()
            ))
        })?),
        None => None,
    };
    let source = path
        .as_ref()
        .map_or("the default configuration".to_string(), |p| {
            p.display().to_string()
        });
    let cfg = asfm_pipeline::Config::resolve(text.as_deref(), &source, &sets)
        .map_err(|e| ParameterError::new_err(e.to_string()))?;
    let options = asfm_pipeline::RunOptions {
        out: out.clone(),
        until,
        force,
        oracles,
        ..Default::default()
    };
    let result = py.detach(|| {
        let r = asfm_pipeline::run(&cfg, &options, &asfm_pipeline::Silent)?;
        if report {
            asfm_pipeline::report::write_run_report(&out)?;
        }
        Ok::<_, asfm_pipeline::Error>(r)
    });
    let r = result.map_err(stage_err)?;
    r.evaluation
        .as_ref()
        .map(|e| json_to_py(py, &asfm_pipeline::evaluation_json(e)).map(|b| b.unbind()))
        .transpose()
}

/// Writes `run_dir/report.html` (as `asfm report`) and returns its path.
#[pyfunction]
fn write_report(py: Python<'_>, run_dir: PathBuf) -> PyResult<PathBuf> {
    py.detach(|| asfm_pipeline::report::write_run_report(&run_dir))
        .map_err(stage_err)
}

/// Access to a wrapper's Rust value.
trait Inner {
    /// The wrapped type.
    type Value;
    /// A shared handle on it.
    fn value(&self) -> Arc<Self::Value>;
}

macro_rules! inner {
    ($($name:ident => $rust:ty),*) => {$(
        impl Inner for $name {
            type Value = $rust;
            fn value(&self) -> Arc<$rust> {
                self.inner.clone()
            }
        }
    )*};
}
inner!(Observations => asfm_types::Observations, RaySpace => asfm_types::RaySpace,
       Segmentation => asfm_types::Segmentation, RigidBodies => asfm_types::RigidBodies,
       Merged => asfm_types::Merged, KinematicChain => asfm_types::KinematicChain);

/// rayspace alone: `rayspace(observations, **params)`.
#[pyfunction]
#[pyo3(signature = (observations, **kwargs))]
fn stage_rayspace(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<RaySpace> {
    let p: asfm_rayspace::Params = params(py, "rayspace", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let obs = observations.get().value();
    py.detach(|| {
        asfm_rayspace::run(
            &asfm_rayspace::Input {
                observations: &obs,
                noise_px: None,
            },
            &p,
            &progress,
        )
    })
    .map(RaySpace::new)
    .map_err(stage_err)
}

/// segment alone: `segment(observations, rayspace=None, **params)` (without rayspace, as
/// for tracks without cameras, the subspace affinity is the one that applies).
#[pyfunction]
#[pyo3(signature = (observations, rayspace=None, **kwargs))]
fn stage_segment(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    rayspace: Option<&Bound<'_, RaySpace>>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Segmentation> {
    let p: asfm_segment::Params = params(py, "segment", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let obs = observations.get().value();
    let rays = rayspace.map(|r| r.get().value());
    py.detach(|| {
        asfm_segment::run(
            &asfm_segment::Input {
                observations: &obs,
                rayspace: rays.as_deref(),
            },
            &p,
            &progress,
        )
    })
    .map(Segmentation::new)
    .map_err(stage_err)
}

/// rigid alone: `rigid(observations, rayspace, segmentation, **params)`.
#[pyfunction]
#[pyo3(signature = (observations, rayspace, segmentation, **kwargs))]
fn stage_rigid(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    rayspace: &Bound<'_, RaySpace>,
    segmentation: &Bound<'_, Segmentation>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<RigidBodies> {
    let p: asfm_rigid::Params = params(py, "rigid", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let (obs, rays, seg) = (
        observations.get().value(),
        rayspace.get().value(),
        segmentation.get().value(),
    );
    py.detach(|| {
        asfm_rigid::run(
            &asfm_rigid::Input {
                observations: &obs,
                rayspace: &rays,
                segmentation: &seg,
            },
            &p,
            &progress,
        )
    })
    .map(RigidBodies::new)
    .map_err(stage_err)
}

/// merge alone: `merge(observations, rayspace, segmentation, rigid, **params)`.
#[pyfunction]
#[pyo3(signature = (observations, rayspace, segmentation, rigid, **kwargs))]
fn stage_merge(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    rayspace: &Bound<'_, RaySpace>,
    segmentation: &Bound<'_, Segmentation>,
    rigid: &Bound<'_, RigidBodies>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Merged> {
    let p: asfm_merge::Params = params(py, "merge", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let (obs, rays, seg, bodies) = (
        observations.get().value(),
        rayspace.get().value(),
        segmentation.get().value(),
        rigid.get().value(),
    );
    py.detach(|| {
        asfm_merge::run(
            &asfm_merge::Input {
                observations: &obs,
                rayspace: &rays,
                segmentation: &seg,
                rigid: &bodies,
            },
            &p,
            &progress,
        )
    })
    .map(Merged::new)
    .map_err(stage_err)
}

/// chain alone: `chain(observations, merged, **params)`.
#[pyfunction]
#[pyo3(signature = (observations, merged, **kwargs))]
fn stage_chain(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    merged: &Bound<'_, Merged>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<KinematicChain> {
    let p: asfm_chain::Params = params(py, "chain", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let (obs, m) = (observations.get().value(), merged.get().value());
    py.detach(|| {
        asfm_chain::run(
            &asfm_chain::Input {
                observations: &obs,
                merged: &m,
            },
            &p,
            &progress,
        )
    })
    .map(KinematicChain::new)
    .map_err(stage_err)
}

/// articulate alone: `articulate(observations, merged, chain, **params)`. The pose samples
/// draw every frame alone from its camera's prior (no rayspace posterior draws here).
#[pyfunction]
#[pyo3(signature = (observations, merged, chain, **kwargs))]
fn stage_articulate(
    py: Python<'_>,
    observations: &Bound<'_, Observations>,
    merged: &Bound<'_, Merged>,
    chain: &Bound<'_, KinematicChain>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Model> {
    let p: asfm_articulate::Params = params(py, "articulate", kwargs, &["progress"])?;
    let progress = progress_of(kwargs)?;
    let (obs, m, c) = (
        observations.get().value(),
        merged.get().value(),
        chain.get().value(),
    );
    py.detach(|| {
        asfm_articulate::run(
            &asfm_articulate::Input {
                observations: &obs,
                merged: &m,
                chain: &c,
                pose_draws: &[],
            },
            &p,
            &progress,
        )
    })
    .map(Model::new)
    .map_err(stage_err)
}

/// The `asfm._asfm` module.
#[pymodule]
fn _asfm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("AsfmError", py.get_type::<AsfmError>())?;
    m.add("StageError", py.get_type::<StageError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("ArtifactError", py.get_type::<ArtifactError>())?;
    m.add_class::<Observations>()?;
    m.add_class::<Truth>()?;
    m.add_class::<RaySpace>()?;
    m.add_class::<Segmentation>()?;
    m.add_class::<RigidBodies>()?;
    m.add_class::<Merged>()?;
    m.add_class::<KinematicChain>()?;
    m.add_class::<Model>()?;
    m.add_class::<Evaluation>()?;
    m.add_class::<Scene>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(import_tracks, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(write_report, m)?)?;
    m.add_function(wrap_pyfunction!(stage_rayspace, m)?)?;
    m.add_function(wrap_pyfunction!(stage_segment, m)?)?;
    m.add_function(wrap_pyfunction!(stage_rigid, m)?)?;
    m.add_function(wrap_pyfunction!(stage_merge, m)?)?;
    m.add_function(wrap_pyfunction!(stage_chain, m)?)?;
    m.add_function(wrap_pyfunction!(stage_articulate, m)?)?;
    Ok(())
}
