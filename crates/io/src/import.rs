//! Reading tracks, cameras and labels from CSV (the formats of docs/FORMATS.md).
//!
//! Every error names the file, the record (1-based, the header not counted: the fourth
//! record is the fifth line, `cameras.csv:4`), the column, and the line for editors.

use crate::mat::{MatError, MatVariable};
use asfm_types::geom::{Iso3, Rot3, V3};
use asfm_types::{
    Camera, ComponentTruth, GroundTruth, Intrinsics, Observations, PartTruth, PosePrior,
    TrajectoryMatrix,
};
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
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
    #[error("{path}{at}: column `{column}`: {problem}{on_line}", path = .path.display(), at = record_name(*.record, *.line), on_line = line_note(*.record, *.line))]
    Bad {
        /// The file.
        path: PathBuf,
        /// 1-based record, the header not counted (0 = the header).
        record: u64,
        /// 1-based line (the header is line 1), what editors and `sed -n Np` count.
        line: u64,
        /// The column name.
        column: String,
        /// What is wrong and how to fix it.
        problem: String,
    },
    /// A MAT file cannot be read or lacks what a Hopkins-style import needs.
    #[error(transparent)]
    Mat(#[from] MatError),
}

/// `:4` for record 4, `:header` for the header, nothing for the whole file (line 0).
fn record_name(record: u64, line: u64) -> String {
    match (record, line) {
        (_, 0) => String::new(),
        (0, _) => ":header".into(),
        (r, _) => format!(":{r}"),
    }
}

/// ` (line 5)` after a record's message, for editors and `sed -n 5p`.
fn line_note(record: u64, line: u64) -> String {
    if record == 0 || line == 0 {
        String::new()
    } else {
        format!(" (line {line})")
    }
}

/// Where in a CSV file: the record (1-based, the header not counted; 0 = the header) and
/// the line (1-based, the header is line 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Place {
    /// 1-based record, the header not counted (0 = the header or the whole file).
    pub record: u64,
    /// 1-based line (the header is line 1; 0 = the whole file).
    pub line: u64,
}

/// The header's place.
const HEADER: Place = Place { record: 0, line: 1 };
/// No place: the error is about the whole file.
const WHOLE_FILE: Place = Place { record: 0, line: 0 };

/// The place of a csv position (the csv crate counts the header as record 0).
fn place(p: Option<&csv::Position>) -> Place {
    p.map_or(Place { record: 0, line: 0 }, |p| Place {
        record: p.record(),
        line: p.line(),
    })
}

fn bad(path: &Path, at: Place, column: &str, problem: impl Into<String>) -> ImportError {
    ImportError::Bad {
        path: path.to_path_buf(),
        record: at.record,
        line: at.line,
        column: column.to_string(),
        problem: problem.into(),
    }
}

/// A CSV file with named columns; rows come back as fields by column index.
struct Table {
    path: PathBuf,
    columns: Vec<String>,
    rows: Vec<(Place, csv::StringRecord)>,
}

type CsvReader = csv::Reader<std::io::BufReader<std::fs::File>>;

/// Opens a CSV file and checks its header names every required column.
fn open_csv(path: &Path, required: &[&str]) -> Result<(CsvReader, Vec<String>), ImportError> {
    let file = std::fs::File::open(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(std::io::BufReader::with_capacity(1 << 16, file));
    let columns: Vec<String> = reader
        .headers()
        .map_err(|e| {
            bad(
                path,
                HEADER,
                "header",
                format!("cannot read the header: {e}"),
            )
        })?
        .iter()
        .map(|s| s.to_string())
        .collect();
    for r in required {
        if !columns.iter().any(|c| c == r) {
            return Err(bad(
                path,
                HEADER,
                r,
                format!(
                    "missing; the header must name the columns {}",
                    required.join(",")
                ),
            ));
        }
    }
    Ok((reader, columns))
}

impl Table {
    fn read(path: &Path, required: &[&str]) -> Result<Table, ImportError> {
        let (mut reader, columns) = open_csv(path, required)?;
        let mut rows = vec![];
        for rec in reader.records() {
            let rec = rec.map_err(|e| {
                let line = place(e.position());
                bad(path, line, "row", format!("{e}"))
            })?;
            let line = place(rec.position());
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

    fn float(&self, line: Place, rec: &csv::StringRecord, name: &str) -> Result<f64, ImportError> {
        let i = self
            .index(name)
            .ok_or_else(|| bad(&self.path, HEADER, name, "missing"))?;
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

    fn integer(
        &self,
        line: Place,
        rec: &csv::StringRecord,
        name: &str,
    ) -> Result<u64, ImportError> {
        let i = self
            .index(name)
            .ok_or_else(|| bad(&self.path, HEADER, name, "missing"))?;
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

fn field(rec: &csv::ByteRecord, i: usize) -> &str {
    rec.get(i)
        .map(|b| std::str::from_utf8(b).unwrap_or("\u{fffd}"))
        .unwrap_or("")
}

fn parse_integer(path: &Path, line: Place, name: &str, raw: &str) -> Result<u64, ImportError> {
    raw.parse().map_err(|_| {
        bad(
            path,
            line,
            name,
            format!("`{raw}` is not a non-negative integer"),
        )
    })
}

fn parse_float(path: &Path, line: Place, name: &str, raw: &str) -> Result<f64, ImportError> {
    let v: f64 = raw
        .parse()
        .map_err(|_| bad(path, line, name, format!("`{raw}` is not a number")))?;
    if !v.is_finite() {
        return Err(bad(
            path,
            line,
            name,
            format!("`{raw}` is not finite; a missing sighting is a missing row"),
        ));
    }
    Ok(v)
}

/// Reads the next record into `rec`; `false` at the end of the file.
fn next_record(
    path: &Path,
    reader: &mut CsvReader,
    rec: &mut csv::ByteRecord,
) -> Result<bool, ImportError> {
    reader.read_byte_record(rec).map_err(|e| {
        let line = place(e.position());
        bad(path, line, "row", format!("{e}"))
    })
}

const TRACK_COLUMNS: [&str; 4] = ["frame", "point", "u", "v"];

/// The tracks file's column indices of frame, point, u, v.
fn track_columns(columns: &[String]) -> [usize; 4] {
    TRACK_COLUMNS.map(|name| columns.iter().position(|c| c == name).unwrap_or(0))
}

/// The record of the first sighting of (`frame_id`, `point_id`) in the tracks file (for the
/// message about a duplicate; read again because places are not kept).
fn first_sighting(path: &Path, frame_id: u64, point_id: u64) -> Place {
    let Ok((mut reader, columns)) = open_csv(path, &TRACK_COLUMNS) else {
        return WHOLE_FILE;
    };
    let [c_frame, c_point, c_u, c_v] = track_columns(&columns);
    let mut rec = csv::ByteRecord::new();
    while let Ok(true) = next_record(path, &mut reader, &mut rec) {
        if field(&rec, c_frame).parse() == Ok(frame_id)
            && field(&rec, c_point).parse() == Ok(point_id)
            && !(field(&rec, c_u).is_empty() && field(&rec, c_v).is_empty())
        {
            return place(rec.position());
        }
    }
    WHOLE_FILE
}

/// What [`import_csv_noted`] read: the observations, the labels-only truth when labels were
/// given, and what the files hold beyond the tracks (reported to the user, not an error).
#[derive(Debug, Clone)]
pub struct CsvImport {
    /// The tracks (and cameras, when given).
    pub observations: Observations,
    /// The labels-only truth, when a labels file was given.
    pub truth: Option<GroundTruth>,
    /// Labels naming a point the tracks do not have (ignored: users label every model point,
    /// seen or not).
    pub labels_without_tracks: usize,
    /// Frames of the cameras file in which the tracks have no sighting (kept as frames
    /// without sightings: the frames of the observations are the cameras file's).
    pub cameras_without_tracks: usize,
    /// Rows repeating an earlier row's label or camera exactly (ignored).
    pub repeated_rows: usize,
}

impl CsvImport {
    /// One line per thing worth telling the user (extra labels, camera frames without
    /// sightings, repeated rows); empty when there is none.
    pub fn notes(&self) -> Vec<String> {
        let mut notes = vec![];
        if self.labels_without_tracks > 0 {
            notes.push(format!(
                "{} labelled point{} not in the tracks (ignored)",
                self.labels_without_tracks,
                plural(self.labels_without_tracks)
            ));
        }
        if self.cameras_without_tracks > 0 {
            notes.push(format!(
                "{} camera frame{} with no sighting in the tracks (kept, empty)",
                self.cameras_without_tracks,
                plural(self.cameras_without_tracks)
            ));
        }
        if self.repeated_rows > 0 {
            notes.push(format!(
                "{} repeated label or camera row{} (identical to an earlier one; ignored)",
                self.repeated_rows,
                plural(self.repeated_rows)
            ));
        }
        notes
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// [`import_csv_noted`] without the notes.
pub fn import_csv(
    tracks_path: &Path,
    cameras_path: Option<&Path>,
    labels_path: Option<&Path>,
) -> Result<(Observations, Option<GroundTruth>), ImportError> {
    let i = import_csv_noted(tracks_path, cameras_path, labels_path, None)?;
    Ok((i.observations, i.truth))
}

/// Reads `frame,point,u,v` tracks, an optional cameras file and an optional `point,part`
/// labels file. Frames are the cameras file's frames (sorted by frame number) or, without
/// cameras, the frames named in the tracks; points are sorted by id and keep their ids in
/// `point_ids`. A row whose `u` and `v` are both empty names a point without a sighting in
/// that frame (the export writes one for every point never seen, so export → import keeps
/// every point column). With labels, a labels-only truth comes back too (its root part is the
/// part of the smallest label, by the convention that label 0 is the main body).
///
/// The files are read as users write them: a labels file may name points the tracks do not
/// have and a cameras file frames without sightings (both counted in the result); a row that
/// repeats an earlier one exactly is ignored; only contradictions are errors (a point with
/// two different labels, a frame with two different cameras).
///
/// The tracks file is streamed twice: once for the frame and point ids, once for the pixels,
/// which go straight into the trajectory matrix, so memory is the matrix alone.
///
/// `pose_covariance_path`, a side file of full 6 × 6 pose covariances per frame
/// ([`read_pose_covariances`]; it needs the cameras file), replaces the per-frame covariance
/// the σ columns give, for every frame it names (a drift from the drift columns stays).
pub fn import_csv_noted(
    tracks_path: &Path,
    cameras_path: Option<&Path>,
    labels_path: Option<&Path>,
    pose_covariance_path: Option<&Path>,
) -> Result<CsvImport, ImportError> {
    let mut repeated_rows = 0;
    let cameras = match cameras_path {
        Some(p) => {
            let (mut c, repeated) = read_cameras(p)?;
            repeated_rows += repeated;
            if let Some(cp) = pose_covariance_path {
                for (frame, (at, prior)) in read_pose_covariances(cp)? {
                    let Some(cam) = c.get_mut(&frame) else {
                        return Err(bad(
                            cp,
                            at,
                            "frame",
                            format!("frame {frame} is not in the cameras file {}", p.display()),
                        ));
                    };
                    // The side file gives the per-frame part; a drift stated by the cameras
                    // file's drift columns stays.
                    let drift = cam.pose_prior.map_or([[0.0; 6]; 6], |p| p.drift);
                    cam.pose_prior = Some(PosePrior { drift, ..prior });
                }
            }
            Some(c)
        }
        None => {
            if let Some(cp) = pose_covariance_path {
                return Err(bad(
                    cp,
                    WHOLE_FILE,
                    "frame",
                    "pose covariances need the cameras file they belong to (--cameras)",
                ));
            }
            None
        }
    };
    let path = tracks_path;
    let mut rec = csv::ByteRecord::new();

    // Pass 1: the ids, and every error in them.
    let (mut reader, columns) = open_csv(path, &TRACK_COLUMNS)?;
    let [c_frame, c_point, c_u, c_v] = track_columns(&columns);
    let mut frame_set: BTreeSet<u64> = BTreeSet::new();
    let mut point_set: HashSet<u64> = HashSet::new();
    while next_record(path, &mut reader, &mut rec)? {
        let line = place(rec.position());
        let frame_id = parse_integer(path, line, "frame", field(&rec, c_frame))?;
        let point_id = parse_integer(path, line, "point", field(&rec, c_point))?;
        match &cameras {
            Some(c) if !c.contains_key(&frame_id) => {
                return Err(bad(
                    path,
                    line,
                    "frame",
                    format!("frame {frame_id} has no camera in the cameras file"),
                ));
            }
            Some(_) => {}
            None => {
                frame_set.insert(frame_id);
            }
        }
        point_set.insert(point_id);
    }
    drop(reader);
    let frame_ids: Vec<u64> = match &cameras {
        Some(c) => c.keys().copied().collect(),
        None => frame_set.into_iter().collect(),
    };
    let mut point_ids: Vec<u64> = point_set.into_iter().collect();
    point_ids.sort_unstable();
    let frame_of: HashMap<u64, usize> =
        frame_ids.iter().enumerate().map(|(i, f)| (*f, i)).collect();
    let point_of: HashMap<u64, usize> =
        point_ids.iter().enumerate().map(|(i, p)| (*p, i)).collect();

    // Pass 2: the pixels, straight into the matrix.
    let mut matrix = TrajectoryMatrix::new(frame_ids.len(), point_ids.len());
    let (mut reader, _) = open_csv(path, &TRACK_COLUMNS)?;
    while next_record(path, &mut reader, &mut rec)? {
        let line = place(rec.position());
        let frame_id = parse_integer(path, line, "frame", field(&rec, c_frame))?;
        let point_id = parse_integer(path, line, "point", field(&rec, c_point))?;
        let (Some(&f), Some(&p)) = (frame_of.get(&frame_id), point_of.get(&point_id)) else {
            return Err(bad(path, line, "row", "the file changed while it was read"));
        };
        let (raw_u, raw_v) = (field(&rec, c_u), field(&rec, c_v));
        if raw_u.is_empty() && raw_v.is_empty() {
            continue; // the point exists but is not seen in this frame
        }
        let u = parse_float(path, line, "u", raw_u)?;
        let v = parse_float(path, line, "v", raw_v)?;
        if matrix.is_visible(f, p) {
            let first = first_sighting(path, frame_id, point_id).record;
            return Err(bad(
                path,
                line,
                "point",
                format!(
                    "duplicate sighting of point {point_id} in frame {frame_id} (first in record {first})"
                ),
            ));
        }
        matrix.set(f, p, [u, v]);
    }
    drop(reader);
    let point_idx: BTreeMap<u64, usize> =
        point_ids.iter().enumerate().map(|(i, p)| (*p, i)).collect();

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
        point_ids,
        source: format!("import:{}", tracks_path.display()),
    };

    let cameras_without_tracks = match &observations.cameras {
        Some(_) => (0..observations.frames())
            .filter(|&f| !observations.tracks.mask_row(f).iter().any(|v| *v))
            .count(),
        None => 0,
    };
    let (truth, labels_without_tracks) = match labels_path {
        Some(p) => {
            let (t, extra, repeated) = read_labels(p, &point_idx)?;
            repeated_rows += repeated;
            (Some(t), extra)
        }
        None => (None, 0),
    };
    Ok(CsvImport {
        observations,
        truth,
        labels_without_tracks,
        cameras_without_tracks,
        repeated_rows,
    })
}

/// The optional cameras.csv column of the attitude standard deviation, degrees per axis.
pub const PRIOR_ATTITUDE_COLUMN: &str = "sigma_att_deg";
/// The optional cameras.csv column of the position standard deviation, units per axis.
pub const PRIOR_POSITION_COLUMN: &str = "sigma_pos_units";
/// The optional cameras.csv column of the attitude drift's standard deviation at the frame
/// (a random walk from the first frame, shared by the later frames), degrees per axis.
pub const PRIOR_DRIFT_ATTITUDE_COLUMN: &str = "drift_att_deg";
/// The optional cameras.csv column of the position drift's standard deviation at the frame,
/// units per axis.
pub const PRIOR_DRIFT_POSITION_COLUMN: &str = "drift_pos_units";

/// The pose axes of the covariance side file, in [`PosePrior`]'s order: the attitude error
/// (radians, about w's axes) and the position error (units, along w's axes).
pub const POSE_AXES: [&str; 6] = ["att_x", "att_y", "att_z", "pos_x", "pos_y", "pos_z"];

/// The covariance side file's column of entry (`i`, `j`), `i ≤ j`: `cov_att_x_pos_y`.
pub fn pose_covariance_column(i: usize, j: usize) -> String {
    let (a, b) = (i.min(j), i.max(j));
    format!("cov_{}_{}", POSE_AXES[a], POSE_AXES[b])
}

/// Reads the side file of full pose covariances, `frame` and the 21 upper-triangle entries
/// `cov_<a>_<b>` of the 6 × 6 covariance over (att_x, att_y, att_z, pos_x, pos_y, pos_z) in
/// rad², rad·units and units² ([`PosePrior`]'s convention). Every entry is required; the
/// matrix must be symmetric positive semi-definite (it is symmetric by construction); a frame
/// may appear once, or again with the same matrix. By frame, with each row's place.
pub fn read_pose_covariances(
    path: &Path,
) -> Result<BTreeMap<u64, (Place, PosePrior)>, ImportError> {
    let mut names = vec!["frame".to_string()];
    for i in 0..6 {
        for j in i..6 {
            names.push(pose_covariance_column(i, j));
        }
    }
    let required: Vec<&str> = names.iter().map(String::as_str).collect();
    let t = Table::read(path, &required)?;
    let mut out: BTreeMap<u64, (Place, PosePrior)> = BTreeMap::new();
    for (line, rec) in &t.rows {
        let line = *line;
        let frame = t.integer(line, rec, "frame")?;
        let mut covariance = [[0.0; 6]; 6];
        for i in 0..6 {
            for j in i..6 {
                let v = t.float(line, rec, &pose_covariance_column(i, j))?;
                covariance[i][j] = v;
                covariance[j][i] = v;
            }
        }
        let prior = PosePrior::independent(covariance);
        if let Some(problem) = prior.problem() {
            return Err(bad(
                path,
                line,
                "row",
                format!("the covariance of frame {frame} {problem}"),
            ));
        }
        insert_once(&mut out, path, frame, line, prior, "covariances", "one")?;
    }
    Ok(out)
}

/// Adds `value` for `frame` at `at`, once: `Ok(true)` when an earlier record gave the same
/// value (a repeat, ignored), an error naming both records when it gave another.
fn insert_once<T: PartialEq>(
    out: &mut BTreeMap<u64, (Place, T)>,
    path: &Path,
    frame: u64,
    at: Place,
    value: T,
    what: &str,
    give: &str,
) -> Result<bool, ImportError> {
    match out.get(&frame) {
        Some((_, first)) if *first == value => Ok(true),
        Some((first, _)) => Err(bad(
            path,
            at,
            "frame",
            format!(
                "frame {frame} has two different {what} (the first in record {}); give {give} \
                 per frame",
                first.record
            ),
        )),
        None => {
            out.insert(frame, (at, value));
            Ok(false)
        }
    }
}

/// The cameras by frame, and the number of rows repeating an earlier row's camera exactly.
fn read_cameras(path: &Path) -> Result<(BTreeMap<u64, Camera>, usize), ImportError> {
    let cols = [
        "frame", "time_s", "px", "py", "pz", "qw", "qx", "qy", "qz", "fx", "fy", "cx", "cy",
        "width", "height",
    ];
    let t = Table::read(path, &cols)?;
    let has_sun = ["sx", "sy", "sz"].iter().all(|c| t.index(c).is_some());
    let prior_columns = [
        (
            PRIOR_ATTITUDE_COLUMN,
            PosePrior::DEFAULT_ATTITUDE_DEG,
            "degrees",
        ),
        (
            PRIOR_POSITION_COLUMN,
            PosePrior::DEFAULT_POSITION_UNITS,
            "units",
        ),
        (PRIOR_DRIFT_ATTITUDE_COLUMN, 0.0, "degrees"),
        (PRIOR_DRIFT_POSITION_COLUMN, 0.0, "units"),
    ];
    let has_prior = prior_columns.iter().any(|(c, ..)| t.index(c).is_some());
    let mut out: BTreeMap<u64, (Place, Camera)> = BTreeMap::new();
    let mut repeated = 0;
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
        // A quaternion already unit to rounding is kept bit for bit (export → import exact).
        let quat = nalgebra::Quaternion::new(qw, qx, qy, qz);
        let q = if (norm - 1.0).abs() <= 4.0 * f64::EPSILON {
            Rot3::new_unchecked(quat)
        } else {
            Rot3::from_quaternion(quat)
        };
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
            if (s.norm() - 1.0).abs() <= 4.0 * f64::EPSILON {
                Some(s)
            } else {
                Some(s.normalize())
            }
        } else {
            None
        };
        // The pose's standard deviations: a column that is absent or a cell that is empty
        // takes the documented default; a value must be a finite number ≥ 0.
        let mut sigma = [0.0; 4];
        for (k, (name, default, unit)) in prior_columns.iter().enumerate() {
            let raw = t.index(name).and_then(|i| rec.get(i)).unwrap_or("");
            sigma[k] = if raw.is_empty() {
                *default
            } else {
                match raw.parse::<f64>() {
                    Ok(v) if v.is_finite() && v >= 0.0 => v,
                    _ => {
                        return Err(bad(
                            path,
                            line,
                            name,
                            format!(
                                "`{raw}` is not a standard deviation (a finite number ≥ 0 {unit}); \
                                 frame {frame}; leave the cell empty \
                                 for the default {default} {unit}"
                            ),
                        ));
                    }
                }
            };
        }
        let camera = Camera {
            pose_prior: has_prior.then(|| {
                let drift = PosePrior::isotropic(sigma[2], sigma[3]).covariance;
                PosePrior {
                    drift,
                    ..PosePrior::isotropic(sigma[0], sigma[1])
                }
            }),
            time_s: f("time_s")?,
            w_from_cam: Iso3::from_parts(
                nalgebra::Translation3::new(f("px")?, f("py")?, f("pz")?),
                q,
            ),
            intrinsics,
            sun_in_w,
        };
        repeated += usize::from(insert_once(
            &mut out, path, frame, line, camera, "cameras", "one pose",
        )?);
    }
    Ok((
        out.into_iter().map(|(f, (_, c))| (f, c)).collect(),
        repeated,
    ))
}

/// The labels-only truth of the tracked points, the number of labelled points the tracks do
/// not have, and the number of rows repeating an earlier row exactly.
fn read_labels(
    path: &Path,
    point_idx: &BTreeMap<u64, usize>,
) -> Result<(GroundTruth, usize, usize), ImportError> {
    let t = Table::read(path, &["point", "part"])?;
    let mut labels: Vec<Option<(u64, Place)>> = vec![None; point_idx.len()];
    // Points absent from the tracks are still checked against themselves.
    let mut extra: HashMap<u64, (u64, Place)> = HashMap::new();
    let mut repeated = 0;
    for (line, rec) in &t.rows {
        let point = t.integer(*line, rec, "point")?;
        let part = t.integer(*line, rec, "part")?;
        let slot = match point_idx.get(&point) {
            Some(&p) => labels[p].as_mut(),
            None => extra.get_mut(&point),
        };
        match slot {
            Some((first, _)) if *first == part => repeated += 1,
            Some((first, first_line)) => {
                return Err(bad(
                    path,
                    *line,
                    "part",
                    format!(
                        "point {point} is labelled {part} here and {first} in record {}; \
                         give each point one part",
                        first_line.record
                    ),
                ));
            }
            None => match point_idx.get(&point) {
                Some(&p) => labels[p] = Some((part, *line)),
                None => {
                    extra.insert(point, (part, *line));
                }
            },
        }
    }
    if let Some(p) = labels.iter().position(|l| l.is_none()) {
        let id = point_idx
            .iter()
            .find(|(_, i)| **i == p)
            .map_or(0, |(id, _)| *id);
        return Err(bad(
            path,
            WHOLE_FILE,
            "point",
            format!("point {id} of the tracks has no label; label every point"),
        ));
    }
    let labels: Vec<u64> = labels.iter().map(|l| l.map_or(0, |(l, _)| l)).collect();
    Ok((labels_truth(&labels), extra.len(), repeated))
}

/// A labels-only truth: one part (and one component) per distinct label, in increasing label
/// order, named `part_<label>`; the root is the smallest label's part.
fn labels_truth(labels: &[u64]) -> GroundTruth {
    let parts: Vec<u64> = labels
        .iter()
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let part_idx: BTreeMap<u64, usize> = parts.iter().enumerate().map(|(i, p)| (*p, i)).collect();
    let point_part: Vec<usize> = labels.iter().map(|l| part_idx[l]).collect();
    GroundTruth {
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
        noise_px: None,
        w_from_cam: None,
        slides: vec![],
        drifting: vec![],
        redetected: vec![],
    }
}

/// What [`import_mat`] read from a Hopkins-style `.mat` file.
#[derive(Debug, Clone)]
pub struct MatImport {
    /// The tracks (affine / unknown cameras: `cameras` is `None`), frames `0..F` with
    /// `times_s` the frame index, point ids `0..P` (MATLAB column `p + 1`).
    pub observations: Observations,
    /// A labels-only truth from `s`, when the file has it.
    pub truth: Option<GroundTruth>,
    /// The variable the points came from (`y` or `x`).
    pub points_variable: String,
    /// What was read but not kept (`K`, other variables, skipped arrays), for the user.
    pub notes: Vec<String>,
}

/// Reads a Hopkins155-style MAT v5 file: `y` (or, without `y`, `x`) as 3 × P × F homogeneous
/// image points (or 2 × P × F, or 3 × P for one frame) become the tracks (each point divided by
/// its third coordinate; a NaN coordinate marks the point unseen in that frame), `s` (P
/// labels, any numeric class, non-negative integers) a labels-only truth. `K` cannot be kept
/// (observations hold intrinsics only inside camera poses, and these files have none): it is
/// reported in [`MatImport::notes`]; the tracks stay in the file's units.
pub fn import_mat(path: &Path) -> Result<MatImport, ImportError> {
    let file = crate::mat::read_mat(path)?;
    let var_err = |variable: &str, problem: String| {
        ImportError::Mat(MatError::Variable {
            path: path.to_path_buf(),
            variable: variable.to_string(),
            problem,
        })
    };
    let (name, pts): (&str, &MatVariable) = match (file.get("y"), file.get("x")) {
        (Some(y), _) => ("y", y),
        (None, Some(x)) => ("x", x),
        _ => {
            return Err(var_err(
                "y",
                format!(
                    "missing: a Hopkins-style file holds `y` or `x` (3 × P × F image points); this one holds [{}]",
                    file.names().join(", ")
                ),
            ));
        }
    };
    let (rows, points, frames) = match pts.dims.as_slice() {
        [r, p] => (*r, *p, 1),
        [r, p, f] => (*r, *p, *f),
        d => {
            return Err(var_err(
                name,
                format!("has dimensions {d:?}; expected 3 × P × F"),
            ));
        }
    };
    if !(rows == 2 || rows == 3) || points == 0 || frames == 0 {
        return Err(var_err(
            name,
            format!(
                "has dimensions {:?}; expected 3 × P × F (homogeneous points) with P, F > 0",
                pts.dims
            ),
        ));
    }
    let mut tracks = TrajectoryMatrix::new(frames, points);
    for f in 0..frames {
        for p in 0..points {
            let get = |r: usize| pts.values[r + rows * (p + points * f)];
            let (u, v, w) = (get(0), get(1), if rows == 3 { get(2) } else { 1.0 });
            if u.is_nan() || v.is_nan() || w.is_nan() {
                continue;
            }
            let at = format!("{name}(:,{},{})", p + 1, f + 1);
            if !(u.is_finite() && v.is_finite() && w.is_finite()) {
                return Err(var_err(
                    name,
                    format!("{at} is not finite ({u}, {v}, {w}); use NaN for an unseen point"),
                ));
            }
            if w == 0.0 {
                return Err(var_err(
                    name,
                    format!("{at} has third coordinate 0 (a point at infinity)"),
                ));
            }
            tracks.set(f, p, if w == 1.0 { [u, v] } else { [u / w, v / w] });
        }
    }
    let truth = match file.get("s") {
        Some(s) => {
            if s.len() != points {
                return Err(var_err(
                    "s",
                    format!(
                        "holds {} labels ({:?}) but `{name}` has {points} points",
                        s.len(),
                        s.dims
                    ),
                ));
            }
            let mut labels = Vec::with_capacity(points);
            for (i, l) in s.values.iter().enumerate() {
                if !(l.is_finite() && *l >= 0.0 && l.fract() == 0.0 && *l < 2f64.powi(53)) {
                    return Err(var_err(
                        "s",
                        format!("s({}) is {l}; labels must be non-negative integers", i + 1),
                    ));
                }
                labels.push(*l as u64);
            }
            Some(labels_truth(&labels))
        }
        None => None,
    };
    let mut notes = vec![];
    if let Some(k) = file.get("K") {
        notes.push(format!(
            "`K` ({:?}) is not kept: observations without camera poses hold no intrinsics; the tracks stay in the file's pixels",
            k.dims
        ));
    }
    let ignored: Vec<&str> = file
        .variables
        .iter()
        .map(|v| v.name.as_str())
        .filter(|n| ![name, "s", "K"].contains(n))
        .collect();
    if !ignored.is_empty() {
        notes.push(format!("ignored variables: {}", ignored.join(", ")));
    }
    for s in &file.skipped {
        notes.push(format!("skipped `{}`: {}", s.name, s.reason));
    }
    Ok(MatImport {
        observations: Observations {
            times_s: (0..frames).map(|f| f as f64).collect(),
            cameras: None,
            tracks,
            point_ids: (0..points as u64).collect(),
            source: format!("import:{} ({name})", path.display()),
        },
        truth,
        points_variable: name.to_string(),
        notes,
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
                WHOLE_FILE,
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
                Place {
                    record: i as u64 + 1,
                    line: i as u64 + 1,
                },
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
                        Place {
                            record: i as u64 + 1,
                            line: i as u64 + 1,
                        },
                        &format!("{}", j + 1),
                        format!("`{f}` is not a number"),
                    )
                })?;
                if !v.is_finite() {
                    return Err(bad(
                        path,
                        Place {
                            record: i as u64 + 1,
                            line: i as u64 + 1,
                        },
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
