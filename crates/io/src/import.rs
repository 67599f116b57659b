//! Reading tracks, cameras and labels from CSV (the formats of docs/FORMATS.md).
//!
//! Every error names the file, the line (1-based, the header is line 1) and the column.

use asfm_types::geom::{Iso3, Rot3, V3};
use asfm_types::{
    Camera, ComponentTruth, GroundTruth, Intrinsics, Observations, PartTruth, TrajectoryMatrix,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A problem in an input file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file cannot be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A value, a row or the header is wrong.
    #[error("{path}:{line}: column `{column}`: {problem}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// 1-based line (the header is line 1).
        line: u64,
        /// The column name.
        column: String,
        /// What is wrong and how to fix it.
        problem: String,
    },
}

fn bad(path: &Path, line: u64, column: &str, problem: impl Into<String>) -> ImportError {
    ImportError::Bad {
        path: path.to_path_buf(),
        line,
        column: column.to_string(),
        problem: problem.into(),
    }
}

/// A CSV file with named columns; rows come back as fields by column index.
struct Table {
    path: PathBuf,
    columns: Vec<String>,
    rows: Vec<(u64, csv::StringRecord)>,
}

impl Table {
    fn read(path: &Path, required: &[&str]) -> Result<Table, ImportError> {
        let file = std::fs::File::open(path).map_err(|source| ImportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(std::io::BufReader::new(file));
        let columns: Vec<String> = reader
            .headers()
            .map_err(|e| bad(path, 1, "header", format!("cannot read the header: {e}")))?
            .iter()
            .map(|s| s.to_string())
            .collect();
        for r in required {
            if !columns.iter().any(|c| c == r) {
                return Err(bad(
                    path,
                    1,
                    r,
                    format!(
                        "missing; the header must name the columns {}",
                        required.join(",")
                    ),
                ));
            }
        }
        let mut rows = vec![];
        for rec in reader.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                bad(path, line, "row", format!("{e}"))
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            rows.push((line, rec));
        }
        Ok(Table {
            path: path.to_path_buf(),
            columns,
            rows,
        })
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    fn float(&self, line: u64, rec: &csv::StringRecord, name: &str) -> Result<f64, ImportError> {
        let i = self
            .index(name)
            .ok_or_else(|| bad(&self.path, 1, name, "missing"))?;
        let raw = rec.get(i).unwrap_or("");
        let v: f64 = raw
            .parse()
            .map_err(|_| bad(&self.path, line, name, format!("`{raw}` is not a number")))?;
        if !v.is_finite() {
            return Err(bad(
                &self.path,
                line,
                name,
                format!("`{raw}` is not finite; a missing sighting is a missing row"),
            ));
        }
        Ok(v)
    }

    fn integer(&self, line: u64, rec: &csv::StringRecord, name: &str) -> Result<u64, ImportError> {
        let i = self
            .index(name)
            .ok_or_else(|| bad(&self.path, 1, name, "missing"))?;
        let raw = rec.get(i).unwrap_or("");
        raw.parse().map_err(|_| {
            bad(
                &self.path,
                line,
                name,
                format!("`{raw}` is not a non-negative integer"),
            )
        })
    }
}

/// Reads `frame,point,u,v` tracks, an optional cameras file and an optional `point,part`
/// labels file. Frames are the cameras file's frames (sorted by frame number) or, without
/// cameras, the frames named in the tracks; points are sorted by id and keep their ids in
/// `point_ids`. With labels, a labels-only truth comes back too (its root part is the part of
/// the smallest label, by the convention that label 0 is the main body).
pub fn import_csv(
    tracks_path: &Path,
    cameras_path: Option<&Path>,
    labels_path: Option<&Path>,
) -> Result<(Observations, Option<GroundTruth>), ImportError> {
    let tracks = Table::read(tracks_path, &["frame", "point", "u", "v"])?;
    let mut sightings = Vec::with_capacity(tracks.rows.len());
    for (line, rec) in &tracks.rows {
        let frame = tracks.integer(*line, rec, "frame")?;
        let point = tracks.integer(*line, rec, "point")?;
        let u = tracks.float(*line, rec, "u")?;
        let v = tracks.float(*line, rec, "v")?;
        sightings.push((*line, frame, point, [u, v]));
    }

    let cameras = match cameras_path {
        Some(p) => Some(read_cameras(p)?),
        None => None,
    };
    let frame_ids: Vec<u64> = match &cameras {
        Some(c) => c.keys().copied().collect(),
        None => sightings
            .iter()
            .map(|s| s.1)
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
    };
    let frame_idx: BTreeMap<u64, usize> =
        frame_ids.iter().enumerate().map(|(i, f)| (*f, i)).collect();
    let point_ids: Vec<u64> = sightings
        .iter()
        .map(|s| s.2)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let point_idx: BTreeMap<u64, usize> =
        point_ids.iter().enumerate().map(|(i, p)| (*p, i)).collect();

    let mut matrix = TrajectoryMatrix::new(frame_ids.len(), point_ids.len());
    let mut seen: BTreeMap<(usize, usize), u64> = BTreeMap::new();
    for (line, frame, point, uv) in &sightings {
        let Some(&f) = frame_idx.get(frame) else {
            return Err(bad(
                tracks_path,
                *line,
                "frame",
                format!("frame {frame} has no camera in the cameras file"),
            ));
        };
        let p = point_idx[point];
        if let Some(first) = seen.insert((f, p), *line) {
            return Err(bad(
                tracks_path,
                *line,
                "point",
                format!(
                    "duplicate sighting of point {point} in frame {frame} (first on line {first})"
                ),
            ));
        }
        matrix.set(f, p, *uv);
    }

    let (times_s, cams) = match cameras {
        Some(c) => {
            let cams: Vec<Camera> = c.into_values().collect();
            (cams.iter().map(|c| c.time_s).collect(), Some(cams))
        }
        None => (frame_ids.iter().map(|f| *f as f64).collect(), None),
    };
    let observations = Observations {
        times_s,
        cameras: cams,
        tracks: matrix,
        point_ids: point_ids.clone(),
        source: format!("import:{}", tracks_path.display()),
    };

    let truth = match labels_path {
        Some(p) => Some(read_labels(p, &point_idx)?),
        None => None,
    };
    Ok((observations, truth))
}

fn read_cameras(path: &Path) -> Result<BTreeMap<u64, Camera>, ImportError> {
    let cols = [
        "frame", "time_s", "px", "py", "pz", "qw", "qx", "qy", "qz", "fx", "fy", "cx", "cy",
        "width", "height",
    ];
    let t = Table::read(path, &cols)?;
    let has_sun = ["sx", "sy", "sz"].iter().all(|c| t.index(c).is_some());
    let mut out = BTreeMap::new();
    for (line, rec) in &t.rows {
        let line = *line;
        let frame = t.integer(line, rec, "frame")?;
        let f = |name: &str| t.float(line, rec, name);
        let (qw, qx, qy, qz) = (f("qw")?, f("qx")?, f("qy")?, f("qz")?);
        let norm = (qw * qw + qx * qx + qy * qy + qz * qz).sqrt();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(bad(
                path,
                line,
                "qw",
                format!(
                    "the quaternion (qw,qx,qy,qz) has norm {norm:.9}, not 1; give the unit quaternion of w_from_cam"
                ),
            ));
        }
        let q = Rot3::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        let intrinsics = Intrinsics {
            fx: f("fx")?,
            fy: f("fy")?,
            cx: f("cx")?,
            cy: f("cy")?,
            width: t.integer(line, rec, "width")?.min(u32::MAX as u64) as u32,
            height: t.integer(line, rec, "height")?.min(u32::MAX as u64) as u32,
        };
        for (name, v) in [("fx", intrinsics.fx), ("fy", intrinsics.fy)] {
            if v <= 0.0 {
                return Err(bad(
                    path,
                    line,
                    name,
                    format!("the focal length must be positive pixels, is {v}"),
                ));
            }
        }
        let sun_in_w = if has_sun {
            let s = V3::new(f("sx")?, f("sy")?, f("sz")?);
            if s.norm() < 1e-12 {
                return Err(bad(path, line, "sx", "the Sun direction is zero"));
            }
            Some(s.normalize())
        } else {
            None
        };
        let camera = Camera {
            time_s: f("time_s")?,
            w_from_cam: Iso3::from_parts(
                nalgebra::Translation3::new(f("px")?, f("py")?, f("pz")?),
                q,
            ),
            intrinsics,
            sun_in_w,
        };
        if out.insert(frame, camera).is_some() {
            return Err(bad(
                path,
                line,
                "frame",
                format!("frame {frame} has two cameras"),
            ));
        }
    }
    Ok(out)
}

fn read_labels(path: &Path, point_idx: &BTreeMap<u64, usize>) -> Result<GroundTruth, ImportError> {
    let t = Table::read(path, &["point", "part"])?;
    let mut labels: Vec<Option<u64>> = vec![None; point_idx.len()];
    for (line, rec) in &t.rows {
        let point = t.integer(*line, rec, "point")?;
        let part = t.integer(*line, rec, "part")?;
        let Some(&p) = point_idx.get(&point) else {
            return Err(bad(
                path,
                *line,
                "point",
                format!("point {point} does not appear in the tracks"),
            ));
        };
        if labels[p].replace(part).is_some() {
            return Err(bad(
                path,
                *line,
                "point",
                format!("point {point} is labelled twice"),
            ));
        }
    }
    if let Some(p) = labels.iter().position(|l| l.is_none()) {
        let id = point_idx
            .iter()
            .find(|(_, i)| **i == p)
            .map_or(0, |(id, _)| *id);
        return Err(bad(
            path,
            0,
            "point",
            format!("point {id} of the tracks has no label; label every point"),
        ));
    }
    let parts: Vec<u64> = labels
        .iter()
        .flatten()
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let part_idx: BTreeMap<u64, usize> = parts.iter().enumerate().map(|(i, p)| (*p, i)).collect();
    let point_part: Vec<usize> = labels.iter().map(|l| part_idx[&l.unwrap_or(0)]).collect();
    Ok(GroundTruth {
        components: parts
            .iter()
            .enumerate()
            .map(|(i, p)| ComponentTruth {
                name: format!("part_{p}"),
                parent: None,
                joint: None,
                part: i,
            })
            .collect(),
        joints: vec![],
        parts: parts
            .iter()
            .map(|p| PartTruth {
                name: format!("part_{p}"),
                components: vec![part_idx[p]],
                parent: None,
                joint: None,
            })
            .collect(),
        root_part: 0,
        point_component: point_part.clone(),
        point_part,
        point_face: vec![],
        point_normal_in_part: vec![],
        points_in_part: None,
        w_from_part: None,
        outliers: vec![],
    })
}

/// A dense measurement matrix, row-major, NaN for missing entries.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseMatrix {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows × cols` values, row-major; NaN is missing.
    pub values: Vec<f64>,
}

/// Reads a measurement matrix for `asfm factor`: `.npy` (2-D float64, NaN = missing) or CSV
/// (one matrix row per line, no header; an empty field or `NaN` is missing).
pub fn read_matrix(path: &Path) -> Result<DenseMatrix, ImportError> {
    let io = |source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    };
    if path.extension().is_some_and(|e| e == "npy") {
        use ndarray_npy::ReadNpyExt;
        let file = std::fs::File::open(path).map_err(io)?;
        let a = ndarray::Array2::<f64>::read_npy(std::io::BufReader::new(file)).map_err(|e| {
            bad(
                path,
                0,
                "array",
                format!("not a 2-D float64 .npy array: {e}"),
            )
        })?;
        let (rows, cols) = a.dim();
        return Ok(DenseMatrix {
            rows,
            cols,
            values: a.iter().copied().collect(),
        });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let mut values = vec![];
    let mut cols = None;
    let mut rows = 0;
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if *cols.get_or_insert(fields.len()) != fields.len() {
            return Err(bad(
                path,
                i as u64 + 1,
                "row",
                format!(
                    "has {} fields, the first row has {}",
                    fields.len(),
                    cols.unwrap_or(0)
                ),
            ));
        }
        for (j, f) in fields.iter().enumerate() {
            let v = if f.is_empty() || f.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                let v: f64 = f.parse().map_err(|_| {
                    bad(
                        path,
                        i as u64 + 1,
                        &format!("{}", j + 1),
                        format!("`{f}` is not a number"),
                    )
                })?;
                if !v.is_finite() {
                    return Err(bad(
                        path,
                        i as u64 + 1,
                        &format!("{}", j + 1),
                        format!("`{f}` is not finite; leave the field empty for missing"),
                    ));
                }
                v
            };
            values.push(v);
        }
        rows += 1;
    }
    Ok(DenseMatrix {
        rows,
        cols: cols.unwrap_or(0),
        values,
    })
}
