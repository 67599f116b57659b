//! The 3D figures: point cloud by component, truth vs recovered (Fig. 5a), parts with chain,
//! joints and axes (5b), workspace grid (5c). All use one view: w's z up, y across, x in
//! depth, equal scales on the three axes.

use crate::draw::{Draw, colour, de, render, text};
use crate::{Error, Figure};
use plotters::coord::Shift;
use plotters::coord::ranged3d::Cartesian3d;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

type Chart3<'a, DB> =
    ChartContext<'a, DB, Cartesian3d<RangedCoordf64, RangedCoordf64, RangedCoordf64>>;

/// A point of w in chart coordinates: (y across, z up, x in depth).
fn c(p: &[f64; 3]) -> (f64, f64, f64) {
    (p[1], p[2], p[0])
}

/// A 3D chart whose cube holds every point of `pts` (equal scales), with the axis names.
fn chart3d<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    pts: &mut dyn Iterator<Item = [f64; 3]>,
) -> Result<Chart3<'a, DB>, String> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        if p.iter().all(|x| x.is_finite()) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        lo = [-1.0; 3];
        hi = [1.0; 3];
    }
    let half = (0..3).map(|k| hi[k] - lo[k]).fold(1e-6, f64::max) * 0.55;
    let mid: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let r = |k: usize| mid[k] - half..mid[k] + half;
    let mut chart = ChartBuilder::on(root)
        .caption(title, text(26))
        .margin(20)
        .build_cartesian_3d(r(1), r(2), r(0))
        .map_err(de)?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.65;
        pb.pitch = 0.3;
        pb.scale = 0.8;
        pb.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(RGBColor(225, 225, 225))
        .max_light_lines(2)
        .label_style(text(13))
        .draw()
        .map_err(de)?;
    let (y0, z0, x0) = (mid[1] - half, mid[2] - half, mid[0] - half);
    let (y1, z1, x1) = (mid[1] + half, mid[2] + half, mid[0] + half);
    chart
        .draw_series(
            [
                ("y, in-track (units)", (0.5 * (y0 + y1), z0, x1), (-60, 28)),
                ("z, cross-track (units)", (y0, z1, x1), (-20, -30)),
                ("x, radial (units)", (y1, z0, 0.5 * (x0 + x1)), (25, 22)),
            ]
            .map(|(s, at, off)| EmptyElement::at(at) + Text::new(s.to_string(), off, text(17))),
        )
        .map_err(de)?;
    Ok(chart)
}

fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart3<'a, DB>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font(text(16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(de)
}

// ---------------------------------------------------------------- point cloud by component

struct Cloud<'a> {
    points: &'a [[f64; 3]],
    labels: &'a [usize],
    names: &'a [String],
    title: &'a str,
}

impl Draw for Cloud<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let mut chart = chart3d(root, self.title, &mut self.points.iter().copied())?;
        let mut present: Vec<usize> = self.labels.to_vec();
        present.sort_unstable();
        present.dedup();
        for lab in present {
            let col = colour(lab);
            let name = self
                .names
                .get(lab)
                .cloned()
                .unwrap_or(format!("component {lab}"));
            chart
                .draw_series(
                    self.points
                        .iter()
                        .zip(self.labels)
                        .filter(|(_, l)| **l == lab)
                        .map(|(p, _)| Circle::new(c(p), 2, col.filled())),
                )
                .map_err(de)?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 6, y), 5, col.filled()));
        }
        legend(&mut chart)
    }
}

/// A 3D point cloud (points in w) coloured by `labels` (one per point), with `names[label]`
/// in the legend.
pub fn point_cloud(
    points: &[[f64; 3]],
    labels: &[usize],
    names: &[String],
    title: &str,
) -> Result<Figure, Error> {
    if points.is_empty() || labels.len() != points.len() {
        return Err(Error::BadInput(format!(
            "{} points with {} labels",
            points.len(),
            labels.len()
        )));
    }
    render(&Cloud {
        points,
        labels,
        names,
        title,
    })
}

// ---------------------------------------------------------------- Fig. 5a

struct TruthVsRecovered<'a> {
    truth: &'a [[f64; 3]],
    recovered: &'a [[f64; 3]],
    title: &'a str,
}

impl Draw for TruthVsRecovered<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let mut chart = chart3d(
            root,
            self.title,
            &mut self.truth.iter().chain(self.recovered).copied(),
        )?;
        let blue = RGBColor(31, 119, 180);
        let red = RGBColor(214, 39, 40);
        chart
            .draw_series(
                self.truth
                    .iter()
                    .map(|p| Circle::new(c(p), 3, blue.filled())),
            )
            .map_err(de)?
            .label("true position")
            .legend(move |(x, y)| Circle::new((x + 6, y), 4, blue.filled()));
        chart
            .draw_series(
                self.recovered
                    .iter()
                    .map(|p| Cross::new(c(p), 3, red.stroke_width(1))),
            )
            .map_err(de)?
            .label("recovered position")
            .legend(move |(x, y)| Cross::new((x + 6, y), 4, red.stroke_width(2)));
        legend(&mut chart)
    }
}

/// True (blue dots) and recovered (red crosses) 3D positions of the points of one frame, in
/// w (seed 001 Fig. 5a).
pub fn truth_vs_recovered(
    truth: &[[f64; 3]],
    recovered: &[[f64; 3]],
    title: &str,
) -> Result<Figure, Error> {
    if truth.is_empty() && recovered.is_empty() {
        return Err(Error::BadInput("no points".into()));
    }
    render(&TruthVsRecovered {
        truth,
        recovered,
        title,
    })
}

// ---------------------------------------------------------------- Fig. 5b

/// A named group of points in w (one recovered part).
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// Legend entry.
    pub name: String,
    /// Its points in w.
    pub points: Vec<[f64; 3]>,
}

/// One joint to draw: where it is, its axis, and which parts it links.
#[derive(Debug, Clone, PartialEq)]
pub struct JointGlyph {
    /// Parent part (index into the parts).
    pub parent: usize,
    /// Child part.
    pub child: usize,
    /// Joint location in w.
    pub location: [f64; 3],
    /// Unit axis in w.
    pub axis: [f64; 3],
}

struct PartsAndJoints<'a> {
    parts: &'a [Labelled],
    joints: &'a [JointGlyph],
    title: &'a str,
}

fn centroid(p: &[[f64; 3]]) -> Option<[f64; 3]> {
    if p.is_empty() {
        return None;
    }
    let n = p.len() as f64;
    Some([0, 1, 2].map(|k| p.iter().map(|q| q[k]).sum::<f64>() / n))
}

impl Draw for PartsAndJoints<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let mut all: Vec<[f64; 3]> = self
            .parts
            .iter()
            .flat_map(|p| p.points.iter().copied())
            .collect();
        all.extend(self.joints.iter().map(|j| j.location));
        let mut chart = chart3d(root, self.title, &mut all.iter().copied())?;
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in &all {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let len = 0.12 * (0..3).map(|k| hi[k] - lo[k]).fold(1e-6, f64::max);
        for (i, part) in self.parts.iter().enumerate() {
            let col = colour(i);
            chart
                .draw_series(
                    part.points
                        .iter()
                        .map(|p| Circle::new(c(p), 2, col.filled())),
                )
                .map_err(de)?
                .label(part.name.clone())
                .legend(move |(x, y)| Circle::new((x + 6, y), 5, col.filled()));
        }
        let cents: Vec<Option<[f64; 3]>> = self.parts.iter().map(|p| centroid(&p.points)).collect();
        let grey = RGBColor(60, 60, 60);
        let mut links = Vec::new();
        for j in self.joints {
            for part in [j.parent, j.child] {
                if let Some(Some(cp)) = cents.get(part) {
                    links.push(PathElement::new(
                        vec![c(cp), c(&j.location)],
                        grey.stroke_width(2),
                    ));
                }
            }
        }
        chart
            .draw_series(links)
            .map_err(de)?
            .label("kinematic chain")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2)));
        let black = BLACK;
        chart
            .draw_series(
                self.joints
                    .iter()
                    .map(|j| Circle::new(c(&j.location), 6, black.filled())),
            )
            .map_err(de)?
            .label("joint location")
            .legend(move |(x, y)| Circle::new((x + 6, y), 5, black.filled()));
        let magenta = RGBColor(200, 0, 160);
        chart
            .draw_series(self.joints.iter().map(|j| {
                let a = [0, 1, 2].map(|k| j.location[k] - len * j.axis[k]);
                let b = [0, 1, 2].map(|k| j.location[k] + len * j.axis[k]);
                PathElement::new(vec![c(&a), c(&b)], magenta.stroke_width(4))
            }))
            .map_err(de)?
            .label("joint axis")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], magenta.stroke_width(4)));
        chart
            .draw_series(self.joints.iter().enumerate().map(|(i, j)| {
                EmptyElement::at(c(&j.location))
                    + Text::new(format!("J{}", i + 1), (9, -20), text(16).color(&BLACK))
            }))
            .map_err(de)?;
        legend(&mut chart)
    }
}

/// Recovered parts (points in w, one colour each), the kinematic chain (part centroid to joint
/// to child centroid), joint locations and axes for one frame (seed 001 Fig. 5b). Joints are
/// labelled J1, J2, ... in the given order.
pub fn parts_and_joints(
    parts: &[Labelled],
    joints: &[JointGlyph],
    title: &str,
) -> Result<Figure, Error> {
    if parts.iter().all(|p| p.points.is_empty()) {
        return Err(Error::BadInput("no part has points".into()));
    }
    render(&PartsAndJoints {
        parts,
        joints,
        title,
    })
}

// ---------------------------------------------------------------- Fig. 5c

/// A grid class test on (in truth, in recovered).
type Class = fn(bool, bool) -> bool;

struct WorkspaceGrid<'a> {
    points: &'a [[f64; 3]],
    truth: &'a [bool],
    calc: &'a [bool],
    title: &'a str,
}

impl Draw for WorkspaceGrid<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let covered = |i: usize| self.truth[i] || self.calc[i];
        let mut chart = chart3d(
            root,
            self.title,
            &mut (0..self.points.len())
                .filter(|&i| covered(i))
                .map(|i| self.points[i]),
        )?;
        let classes: [(&str, RGBColor, Class); 3] = [
            ("in both workspaces", RGBColor(31, 119, 180), |t, c| t && c),
            (
                "only in the true workspace",
                RGBColor(214, 39, 40),
                |t, c| t && !c,
            ),
            (
                "only in the recovered workspace",
                RGBColor(44, 160, 44),
                |t, c| !t && c,
            ),
        ];
        for (k, (name, col, test)) in classes.into_iter().enumerate() {
            let style = if k == 0 {
                col.mix(0.35).filled()
            } else {
                col.filled()
            };
            let n = (0..self.points.len())
                .filter(|&i| test(self.truth[i], self.calc[i]))
                .count();
            chart
                .draw_series(
                    (0..self.points.len())
                        .filter(|&i| test(self.truth[i], self.calc[i]))
                        .map(|i| Circle::new(c(&self.points[i]), 2, style)),
                )
                .map_err(de)?
                .label(format!("{name} ({n} grid points)"))
                .legend(move |(x, y)| Circle::new((x + 6, y), 5, col.filled()));
        }
        legend(&mut chart)
    }
}

/// The workspace grid (seed 001 Fig. 5c): grid points (in w) in both workspaces (blue, pale),
/// only in the true one (red), only in the recovered one (green); uncovered points are not
/// drawn. `truth` and `calc` have one flag per grid point.
pub fn workspace_grid(
    points: &[[f64; 3]],
    truth: &[bool],
    calc: &[bool],
    title: &str,
) -> Result<Figure, Error> {
    if points.len() != truth.len() || points.len() != calc.len() {
        return Err(Error::BadInput(format!(
            "{} grid points, {} truth flags, {} recovered flags",
            points.len(),
            truth.len(),
            calc.len()
        )));
    }
    if !truth.iter().chain(calc).any(|x| *x) {
        return Err(Error::BadInput(
            "neither workspace covers a grid point".into(),
        ));
    }
    render(&WorkspaceGrid {
        points,
        truth,
        calc,
        title,
    })
}
