//! `asfm import` and `asfm export`.

use anyhow::{Context, Result, bail};
use asfm_types::{ArticulatedModel, GroundTruth, Observations};
use std::path::{Path, PathBuf};

/// `asfm import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Tracks CSV: `frame,point,u,v` (pixels, one row per sighting, any order).
    #[arg(long, required_unless_present = "mat")]
    pub tracks: Option<PathBuf>,
    /// Cameras CSV: `frame,time_s,px,py,pz,qw,qx,qy,qz,fx,fy,cx,cy,width,height[,sx,sy,sz]`.
    /// Without it the tracks are affine (unknown cameras) and only camera-free stages run.
    #[arg(long, requires = "tracks")]
    pub cameras: Option<PathBuf>,
    /// Labels CSV: `point,part` (gives a labels-only truth for the segmentation metrics).
    #[arg(long, requires = "tracks")]
    pub labels: Option<PathBuf>,
    /// Pose covariances CSV: `frame` and the 21 upper-triangle entries `cov_<a>_<b>` of each
    /// frame's 6 × 6 pose covariance over att_x,att_y,att_z (rad) and pos_x,pos_y,pos_z
    /// (units); replaces the cameras file's σ columns for the frames it names.
    #[arg(long, requires = "cameras")]
    pub pose_covariance: Option<PathBuf>,
    /// A Hopkins155-style MAT v5 file instead of CSV: `y` (or `x`) 3 × P × F homogeneous
    /// image points become affine tracks, `s` the labels; `K` is not kept (see docs/FORMATS.md).
    #[arg(long, conflicts_with_all = ["tracks", "cameras", "labels"])]
    pub mat: Option<PathBuf>,
    /// The run folder to create.
    #[arg(long)]
    pub out: PathBuf,
}

/// What `asfm export` writes.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ExportFormat {
    /// tracks.csv, cameras.csv (and labels.csv) in the import format: a folder.
    Csv,
    /// trajectory.npy (F × P × 2, NaN unseen), points.npy (F × P × 3), angles.npy (J × F): a folder.
    Npy,
    /// The recovered points of one frame coloured by part: a file.
    Ply,
    /// The articulated model (links with convex-hull meshes, joints): a folder.
    Urdf,
    /// frame,joint,kind,angle,observed: a file.
    JointsCsv,
    /// The model as JSON: a file.
    Json,
    /// The articulated model as an animated glTF 2.0 binary (`.glb`): one node per part in the
    /// kinematic tree, its points and convex hull, the joint angles per frame as animation
    /// channels: a file.
    Gltf,
}

/// `asfm export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The run folder.
    #[arg(long)]
    pub run: PathBuf,
    /// The format.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// The file or folder to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The frame for `ply`.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
}

/// `asfm import`.
pub fn import(args: ImportArgs) -> Result<()> {
    let start = std::time::Instant::now();
    let (observations, truth, notes) = match (&args.mat, &args.tracks) {
        (Some(mat), _) => {
            let m = asfm_io::import_mat(mat)?;
            let mut notes = vec![format!("points from `{}`", m.points_variable)];
            notes.extend(m.notes);
            (m.observations, m.truth, notes)
        }
        (None, Some(tracks)) => {
            let i = asfm_io::import_csv_noted(
                tracks,
                args.cameras.as_deref(),
                args.labels.as_deref(),
                args.pose_covariance.as_deref(),
            )?;
            let notes = i.notes();
            (i.observations, i.truth, notes)
        }
        (None, None) => bail!("give --tracks FILE (CSV) or --mat FILE"),
    };
    let mut summary = format!(
        "imported {} frames × {} points, {} sightings, cameras {}, labels {}",
        observations.frames(),
        observations.points(),
        observations.tracks.visible_count(),
        if observations.has_cameras() {
            "known"
        } else {
            "none (affine tracks)"
        },
        if truth.is_some() { "given" } else { "none" }
    );
    for n in &notes {
        summary.push_str(&format!("\nnote: {n}"));
    }
    asfm_pipeline::import(
        &args.out,
        observations,
        truth,
        start.elapsed().as_secs_f64(),
    )?;
    println!(
        "{summary}\nrun folder: {} (next: asfm run --out {})",
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

fn load<A: asfm_types::Artifact>(run: &Path, name: &str) -> Result<A> {
    let path = asfm_pipeline::artifact_path(run, name);
    if !path.exists() {
        bail!(
            "{}: missing; run the pipeline first (`asfm run --out {}`)",
            path.display(),
            run.display()
        );
    }
    Ok(asfm_io::read_artifact::<A>(&path)?.1)
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{}: cannot create the folder", parent.display()))?;
    }
    asfm_io::atomic_write(path, bytes)?;
    Ok(())
}

/// `asfm export`.
pub fn export(args: ExportArgs) -> Result<()> {
    let run = &args.run;
    let out = &args.out;
    let mut written = vec![];
    let mut put = |path: PathBuf, bytes: &[u8]| -> Result<()> {
        write(&path, bytes)?;
        written.push(path);
        Ok(())
    };
    match args.format {
        ExportFormat::Csv => {
            let obs: Observations = load(run, "observations")?;
            put(
                out.join("tracks.csv"),
                asfm_io::export::tracks_csv(&obs).as_bytes(),
            )?;
            if let Some(c) = asfm_io::export::cameras_csv(&obs) {
                put(out.join("cameras.csv"), c.as_bytes())?;
            }
            if let Some(c) = asfm_io::export::pose_covariance_csv(&obs) {
                put(out.join("pose_covariance.csv"), c.as_bytes())?;
            }
            if asfm_pipeline::artifact_path(run, "truth").exists() {
                let truth: GroundTruth = load(run, "truth")?;
                put(
                    out.join("labels.csv"),
                    asfm_io::export::labels_csv(&obs, &truth).as_bytes(),
                )?;
            }
        }
        ExportFormat::Npy => {
            let obs: Observations = load(run, "observations")?;
            put(
                out.join("trajectory.npy"),
                &asfm_io::export::trajectory_npy(&obs).map_err(anyhow::Error::msg)?,
            )?;
            if asfm_pipeline::artifact_path(run, "model").exists() {
                let model: ArticulatedModel = load(run, "model")?;
                put(
                    out.join("points.npy"),
                    &asfm_io::export::points_npy(&model, obs.points())
                        .map_err(anyhow::Error::msg)?,
                )?;
                put(
                    out.join("angles.npy"),
                    &asfm_io::export::angles_npy(&model).map_err(anyhow::Error::msg)?,
                )?;
            }
        }
        ExportFormat::Ply => {
            let model: ArticulatedModel = load(run, "model")?;
            let text = asfm_io::export::ply(&model, args.frame)
                .map_err(|e| anyhow::anyhow!("--frame: {e}"))?;
            put(out.clone(), text.as_bytes())?;
        }
        ExportFormat::Urdf => {
            let model: ArticulatedModel = load(run, "model")?;
            let urdf = asfm_io::export::urdf(&model, "asfm_model").map_err(anyhow::Error::msg)?;
            put(out.join("model.urdf"), urdf.urdf.as_bytes())?;
            for (name, mesh) in &urdf.meshes {
                put(out.join(name), mesh.as_bytes())?;
            }
        }
        ExportFormat::JointsCsv => {
            let model: ArticulatedModel = load(run, "model")?;
            put(out.clone(), asfm_io::export::joints_csv(&model).as_bytes())?;
        }
        ExportFormat::Gltf => {
            let model: ArticulatedModel = load(run, "model")?;
            let options = asfm_io::glb::GlbOptions::default();
            put(
                out.clone(),
                &asfm_io::glb::glb(&model, &options).map_err(anyhow::Error::msg)?,
            )?;
        }
        ExportFormat::Json => {
            let model: ArticulatedModel = load(run, "model")?;
            put(
                out.clone(),
                asfm_io::export::model_json(&model)
                    .map_err(anyhow::Error::msg)?
                    .as_bytes(),
            )?;
        }
    }
    for p in written {
        println!("wrote {}", p.display());
    }
    Ok(())
}
