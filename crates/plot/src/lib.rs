//! # asfm-plot: every figure of the project, as PNG and SVG in memory
//!
//! **Takes** plain data (point lists, labels, series) or, through [`artifacts`], the project's
//! artifacts; **gives** a [`Figure`]: the PNG bytes and the SVG text of the same drawing. The
//! crate writes no file: the pipeline and the CLI decide where figures go (`figures/` of a run
//! folder).
//!
//! The figures (seed 001 numbering where it has one):
//! - [`trajectory_mask`]: the F × P visibility of the trajectory matrix (Fig. 3);
//! - [`point_cloud`]: a 3D point cloud coloured by component;
//! - [`route`]: the camera route in the Hill frame with the Sun direction along it;
//! - [`truth_vs_recovered`]: true and recovered 3D points for one frame (Fig. 5a);
//! - [`parts_and_joints`]: recovered parts, kinematic chain, joint locations and axes (5b);
//! - [`workspace_grid`]: grid points in both / only the true / only the recovered workspace
//!   (5c);
//! - [`joint_angles`]: true and recovered joint angles over the frames, one panel per joint;
//! - [`line_plot`] and [`contour`]: a metric against a swept parameter, and a metric over two
//!   (Fig. 9).
//!
//! The run's sets: [`sim_figures`] (after sim) and [`model_figures`] (after evaluate) return
//! `(name, Result<Figure>)` pairs for `figures/<name>.png|svg`, one result per figure so that
//! one that cannot be drawn does not stop the others.
//!
//! **Choices**: plotters 0.3.7 with the `ab_glyph` font backend and DejaVu Sans embedded from
//! the `dejavu` crate, registered once per process, so no system font or fontconfig is needed.
//! The PNG is drawn into an RGB buffer (`BitMapBackend::with_buffer`) and encoded with the
//! `image` crate (the version plotters itself uses); the SVG comes from
//! `SVGBackend::with_string`. 3D views are plotters' own 3D projection, with w's z (the arm,
//! cross-track) up, y (in-track) across and x (radial) in depth, on equal axis scales.
//!
//! ```
//! use asfm_plot::{line_plot, Series};
//! let s = Series { name: "E3D".into(), points: vec![(0.0, 0.1), (45.0, 0.12), (90.0, 0.3)] };
//! let fig = line_plot("E3D against θ", "illumination offset θ (deg)", "E3D", &[s]).unwrap();
//! assert!(fig.png.starts_with(b"\x89PNG"));
//! assert!(fig.svg.contains("<svg"));
//! ```
#![deny(missing_docs)]

pub mod artifacts;
pub use artifacts::{NamedFigure, model_figures, sim_figures};
mod draw;
mod plots2d;
mod plots3d;
mod sweep_plots;

pub use plots2d::{JointSeries, Series, contour, joint_angles, line_plot, route, trajectory_mask};
pub use plots3d::{
    JointGlyph, Labelled, parts_and_joints, point_cloud, truth_vs_recovered, workspace_grid,
};
pub use sweep_plots::{Panel, Surface, metric_panels, polynomial_surface};

/// One figure: the same drawing as PNG bytes and as SVG text.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// PNG file contents.
    pub png: Vec<u8>,
    /// SVG document.
    pub svg: String,
}

/// Errors of the figures.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The data cannot make this figure (empty, mismatched lengths, not finite).
    #[error("plot: bad input: {0}")]
    BadInput(String),
    /// The drawing backend or the PNG encoder failed.
    #[error("plot: drawing failed: {0}")]
    Draw(String),
}
