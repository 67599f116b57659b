//! The 2D figures: trajectory mask, route, joint angles, line plot, contour plot.

use crate::draw::{Draw, colour, de, render, span, text, viridis};
use crate::{Error, Figure};
use asfm_types::{Camera, TrajectoryMatrix};
use plotters::coord::Shift;
use plotters::prelude::*;

// ---------------------------------------------------------------- trajectory mask (Fig. 3)

struct Mask<'a> {
    tracks: &'a TrajectoryMatrix,
    labels: Option<&'a [usize]>,
    names: &'a [String],
    title: &'a str,
}

impl Draw for Mask<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (nf, np) = (self.tracks.frames(), self.tracks.points());
        // Column order: by label then index, or by the first frame a point is seen (the
        // staircase of tracks that start and end).
        let mut order: Vec<usize> = (0..np).collect();
        let first = |p: usize| {
            (0..nf)
                .find(|&f| self.tracks.is_visible(f, p))
                .unwrap_or(nf)
        };
        match self.labels {
            Some(l) => {
                order.sort_by_key(|&p| (l.get(p).copied().unwrap_or(usize::MAX), first(p), p))
            }
            None => order.sort_by_key(|&p| (first(p), p)),
        }
        let cols = np.clamp(1, 400);
        let rows = nf.clamp(1, 200);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, text(26))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(65)
            .build_cartesian_2d(0f64..np.max(1) as f64, 0f64..nf.max(1) as f64)
            .map_err(de)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(if self.labels.is_some() {
                "point (trajectory-matrix column, grouped by true component)"
            } else {
                "point (trajectory-matrix column, by first sighting)"
            })
            .y_desc("frame")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(text(16))
            .axis_desc_style(text(18))
            .draw()
            .map_err(de)?;
        let mut cells = Vec::with_capacity(cols * rows);
        for c in 0..cols {
            let (p0, p1) = (c * np / cols, ((c + 1) * np / cols).max(c * np / cols + 1));
            for r in 0..rows {
                let (f0, f1) = (r * nf / rows, ((r + 1) * nf / rows).max(r * nf / rows + 1));
                let mut seen = 0usize;
                let mut votes = std::collections::BTreeMap::<usize, usize>::new();
                for &p in &order[p0.min(np)..p1.min(np)] {
                    for f in f0..f1.min(nf) {
                        if self.tracks.is_visible(f, p) {
                            seen += 1;
                            if let Some(l) = self.labels.and_then(|l| l.get(p)) {
                                *votes.entry(*l).or_default() += 1;
                            }
                        }
                    }
                }
                if seen == 0 {
                    continue;
                }
                let frac = seen as f64 / ((p1 - p0) * (f1 - f0)) as f64;
                let base = votes
                    .iter()
                    .max_by_key(|(_, n)| **n)
                    .map_or(RGBColor(0, 0, 0), |(l, _)| colour(*l));
                let mix = |c: u8| (255.0 - frac * (255.0 - c as f64)) as u8;
                let col = RGBColor(mix(base.0), mix(base.1), mix(base.2));
                cells.push(Rectangle::new(
                    [(p0 as f64, f0 as f64), (p1 as f64, f1 as f64)],
                    col.filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(de)?;
        if let Some(l) = self.labels {
            let mut present: Vec<usize> = l.to_vec();
            present.sort_unstable();
            present.dedup();
            for lab in present {
                let name = self
                    .names
                    .get(lab)
                    .cloned()
                    .unwrap_or(format!("component {lab}"));
                let c = colour(lab);
                chart
                    .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                    .map_err(de)?
                    .label(name)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 6), (x + 12, y + 6)], c.filled())
                    });
            }
            chart
                .configure_series_labels()
                .label_font(text(15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(de)?;
        }
        Ok(())
    }
}

/// The trajectory matrix's visibility (seed 001 Fig. 3): frames up, points across, a cell dark
/// where the point is seen. With `point_labels` (the true component of every point) the
/// columns are grouped by component and coloured, with `names` in the legend; without, they
/// are ordered by first sighting. Large matrices are binned (at most 400 × 200 cells; a
/// cell's shade is the fraction of sightings in it).
pub fn trajectory_mask(
    tracks: &TrajectoryMatrix,
    point_labels: Option<&[usize]>,
    names: &[String],
    title: &str,
) -> Result<Figure, Error> {
    if tracks.frames() == 0 || tracks.points() == 0 {
        return Err(Error::BadInput("empty trajectory matrix".into()));
    }
    if let Some(l) = point_labels
        && l.len() != tracks.points()
    {
        return Err(Error::BadInput(format!(
            "{} labels for {} points",
            l.len(),
            tracks.points()
        )));
    }
    render(&Mask {
        tracks,
        labels: point_labels,
        names,
        title,
    })
}

// ---------------------------------------------------------------- route with the Sun

struct Route<'a> {
    cameras: &'a [Camera],
    title: &'a str,
}

impl Draw for Route<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        // In-track y across, radial x up (the usual NMC picture).
        let pos: Vec<(f64, f64)> = self
            .cameras
            .iter()
            .map(|c| {
                let p = c.center_in_w();
                (p.y, p.x)
            })
            .collect();
        let (xl, xh) = span(pos.iter().map(|p| p.0).chain([0.0]));
        let (yl, yh) = span(pos.iter().map(|p| p.1).chain([0.0]));
        // Equal scales: grow the narrower span.
        let half = 0.5 * (xh - xl).max(yh - yl) * 1.1;
        let (cx, cy) = (0.5 * (xl + xh), 0.5 * (yl + yh));
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, text(26))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(65)
            .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("y, in-track (model units)")
            .y_desc("x, radial (model units)")
            .label_style(text(16))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(de)?;
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(LineSeries::new(pos.iter().copied(), blue.stroke_width(2)))
            .map_err(de)?
            .label("camera route")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], blue.stroke_width(2)));
        chart
            .draw_series(pos.iter().map(|&p| Circle::new(p, 3, blue.filled())))
            .map_err(de)?;
        if let (Some(&a), Some(&b)) = (pos.first(), pos.last()) {
            chart
                .draw_series([
                    EmptyElement::at(a)
                        + Circle::new((0, 0), 7, GREEN.filled())
                        + Text::new("start", (10, -8), text(16)),
                    EmptyElement::at(b)
                        + Circle::new((0, 0), 7, RED.filled())
                        + Text::new("end", (10, -8), text(16)),
                ])
                .map_err(de)?;
        }
        // The Sun direction at about ten frames, as arrows from the camera.
        let sun = RGBColor(230, 150, 0);
        let len = 0.15 * half;
        let n = self.cameras.len();
        let every = (n / 10).max(1);
        let mut arrows = Vec::new();
        for (i, c) in self.cameras.iter().enumerate().step_by(every) {
            let Some(s) = c.sun_in_w else { continue };
            let d = (s.y, s.x);
            let norm = (d.0 * d.0 + d.1 * d.1).sqrt();
            if norm < 1e-9 {
                continue;
            }
            let (ux, uy) = (d.0 / norm, d.1 / norm);
            let (px, py) = pos[i];
            let tip = (px + len * ux, py + len * uy);
            let back = 0.3 * len;
            let (lx, ly) = (-uy, ux);
            arrows.push(PathElement::new(vec![(px, py), tip], sun.stroke_width(3)));
            arrows.push(PathElement::new(
                vec![
                    (
                        tip.0 - back * ux + 0.5 * back * lx,
                        tip.1 - back * uy + 0.5 * back * ly,
                    ),
                    tip,
                    (
                        tip.0 - back * ux - 0.5 * back * lx,
                        tip.1 - back * uy - 0.5 * back * ly,
                    ),
                ],
                sun.stroke_width(3),
            ));
        }
        chart
            .draw_series(arrows)
            .map_err(de)?
            .label("direction to the Sun")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], sun.stroke_width(3)));
        chart
            .draw_series([Rectangle::new(
                [(-0.02 * half, -0.02 * half), (0.02 * half, 0.02 * half)],
                BLACK.filled(),
            )])
            .map_err(de)?
            .label("primary (origin of w)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], BLACK.filled()));
        chart
            .configure_series_labels()
            .label_font(text(16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(de)?;
        Ok(())
    }
}

/// The camera route in the Hill frame seen from +z (in-track across, radial up, equal
/// scales), start and end marked, with the direction to the Sun drawn as arrows at about ten
/// frames and the primary at the origin.
pub fn route(cameras: &[Camera], title: &str) -> Result<Figure, Error> {
    if cameras.is_empty() {
        return Err(Error::BadInput("no cameras".into()));
    }
    render(&Route { cameras, title })
}

// ---------------------------------------------------------------- joint angles over time

/// One joint's angles over the frames, radians.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSeries {
    /// Panel title (the true joint's name and the model joint).
    pub name: String,
    /// The true angle per frame (empty when unknown).
    pub truth: Vec<f64>,
    /// The recovered angle per frame, `None` where it was not observed.
    pub recovered: Vec<Option<f64>>,
}

struct Angles<'a> {
    joints: &'a [JointSeries],
    title: &'a str,
}

impl Draw for Angles<'_> {
    fn size(&self) -> (u32, u32) {
        let n = self.joints.len().max(1);
        let cols = if n <= 1 { 1 } else { 2 };
        let rows = n.div_ceil(cols);
        (if cols == 1 { 800 } else { 1300 }, 90 + 330 * rows as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let n = self.joints.len().max(1);
        let cols = if n <= 1 { 1 } else { 2 };
        let rows = n.div_ceil(cols);
        let root = root.titled(self.title, text(28)).map_err(de)?;
        let panels = root.split_evenly((rows, cols));
        for (j, area) in self.joints.iter().zip(panels.iter()) {
            let frames = j.truth.len().max(j.recovered.len()).max(2);
            let (lo, hi) = span(
                j.truth
                    .iter()
                    .copied()
                    .chain(j.recovered.iter().flatten().copied())
                    .map(f64::to_degrees),
            );
            let mut chart = ChartBuilder::on(area)
                .caption(&j.name, text(20))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..(frames - 1) as f64, lo..hi)
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("frame")
                .y_desc("joint angle (deg)")
                .x_label_formatter(&|v| format!("{v:.0}"))
                .label_style(text(14))
                .axis_desc_style(text(16))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(de)?;
            let blue = RGBColor(31, 119, 180);
            let red = RGBColor(214, 39, 40);
            chart
                .draw_series(LineSeries::new(
                    j.truth
                        .iter()
                        .enumerate()
                        .map(|(f, a)| (f as f64, a.to_degrees())),
                    blue.stroke_width(3),
                ))
                .map_err(de)?
                .label("true")
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], blue.stroke_width(3))
                });
            chart
                .draw_series(j.recovered.iter().enumerate().filter_map(|(f, a)| {
                    a.map(|a| Cross::new((f as f64, a.to_degrees()), 4, red.stroke_width(2)))
                }))
                .map_err(de)?
                .label("recovered")
                .legend(move |(x, y)| Cross::new((x + 10, y), 4, red.stroke_width(2)));
            chart
                .configure_series_labels()
                .label_font(text(14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(de)?;
        }
        Ok(())
    }
}

/// True (line) and recovered (crosses) joint angles over the frames in degrees, one panel per
/// joint, two panels per row.
pub fn joint_angles(joints: &[JointSeries], title: &str) -> Result<Figure, Error> {
    if joints.is_empty() {
        return Err(Error::BadInput("no joints to plot".into()));
    }
    render(&Angles { joints, title })
}

// ---------------------------------------------------------------- metric against a parameter

/// One named line of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
}

struct Lines<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: &'a [Series],
}

impl Draw for Lines<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let all = || self.series.iter().flat_map(|s| s.points.iter());
        let (xl, xh) = span(all().map(|p| p.0));
        let (yl, yh) = span(all().map(|p| p.1));
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, text(26))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(75)
            .build_cartesian_2d(xl..xh, yl..yh)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .label_style(text(16))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(de)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = colour(i);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(de)?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(de)?;
        }
        chart
            .configure_series_labels()
            .label_font(text(16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(de)?;
        Ok(())
    }
}

/// A metric against a swept parameter: one line with markers per series, a legend, and the
/// given axis labels (put the units in them, e.g. `"illumination offset θ (deg)"`).
pub fn line_plot(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<Figure, Error> {
    if series.iter().all(|s| s.points.is_empty()) {
        return Err(Error::BadInput("no points to plot".into()));
    }
    render(&Lines {
        title,
        x_label,
        y_label,
        series,
    })
}

// ---------------------------------------------------------------- contour plot (Fig. 9)

struct Contour<'a> {
    title: &'a str,
    labels: [&'a str; 3],
    xs: &'a [f64],
    ys: &'a [f64],
    z: &'a [Vec<f64>],
    samples: &'a [(f64, f64, f64)],
    levels: usize,
}

/// The segments of the `level` isoline over a grid (marching squares, no disambiguation of
/// saddles: both diagonals' segments are drawn).
fn isoline(xs: &[f64], ys: &[f64], z: &[Vec<f64>], level: f64) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    for iy in 0..ys.len().saturating_sub(1) {
        for ix in 0..xs.len().saturating_sub(1) {
            let c = [
                (xs[ix], ys[iy], z[iy][ix]),
                (xs[ix + 1], ys[iy], z[iy][ix + 1]),
                (xs[ix + 1], ys[iy + 1], z[iy + 1][ix + 1]),
                (xs[ix], ys[iy + 1], z[iy + 1][ix]),
            ];
            if c.iter().any(|p| !p.2.is_finite()) {
                continue;
            }
            let mut cuts = Vec::new();
            for k in 0..4 {
                let (a, b) = (c[k], c[(k + 1) % 4]);
                if (a.2 < level) != (b.2 < level) {
                    let t = (level - a.2) / (b.2 - a.2);
                    cuts.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                }
            }
            if cuts.len() >= 2 {
                out.push([cuts[0], cuts[1]]);
            }
            if cuts.len() == 4 {
                out.push([cuts[2], cuts[3]]);
            }
        }
    }
    out
}

impl Draw for Contour<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (main, bar) = root.split_horizontally(960);
        let (zl, zh) = span(
            self.z
                .iter()
                .flatten()
                .copied()
                .chain(self.samples.iter().map(|s| s.2)),
        );
        let norm = |v: f64| (v - zl) / (zh - zl);
        let (xl, xh) = span(self.xs.iter().copied());
        let (yl, yh) = span(self.ys.iter().copied());
        let xl = self.xs.first().copied().unwrap_or(xl).min(xl + 0.0);
        // A long title (a sweep's contour names its axes and the other axes' values) gets a
        // smaller font so that it fits the plot's width instead of running off both edges.
        let chars = self.title.chars().count() as u32;
        let title_px = if chars <= 64 {
            26
        } else {
            (26 * 64 / chars).max(14)
        };
        let mut chart = ChartBuilder::on(&main)
            .caption(self.title, text(title_px))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(75)
            .build_cartesian_2d(xl..xh, yl..yh)
            .map_err(de)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.labels[0])
            .y_desc(self.labels[1])
            .label_style(text(16))
            .axis_desc_style(text(18))
            .draw()
            .map_err(de)?;
        // Filled cells centred on the grid nodes.
        let edges = |v: &[f64], i: usize| {
            let lo = if i == 0 {
                v[0] - 0.5 * (v.get(1).unwrap_or(&v[0]) - v[0])
            } else {
                0.5 * (v[i - 1] + v[i])
            };
            let hi = if i + 1 == v.len() {
                v[i] + 0.5 * (v[i] - v[i.saturating_sub(1)])
            } else {
                0.5 * (v[i] + v[i + 1])
            };
            (lo, hi)
        };
        let mut cells = Vec::new();
        for (iy, row) in self.z.iter().enumerate() {
            for (ix, &v) in row.iter().enumerate() {
                if !v.is_finite() {
                    continue;
                }
                let (x0, x1) = edges(self.xs, ix);
                let (y0, y1) = edges(self.ys, iy);
                cells.push(Rectangle::new(
                    [(x0, y0), (x1, y1)],
                    viridis(norm(v)).filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(de)?;
        for k in 1..=self.levels {
            let level = zl + (zh - zl) * k as f64 / (self.levels + 1) as f64;
            chart
                .draw_series(
                    isoline(self.xs, self.ys, self.z, level)
                        .into_iter()
                        .map(|s| PathElement::new(s.to_vec(), BLACK.mix(0.7).stroke_width(1))),
                )
                .map_err(de)?;
        }
        chart
            .draw_series(self.samples.iter().map(|&(x, y, v)| {
                EmptyElement::at((x, y))
                    + Circle::new((0, 0), 6, viridis(norm(v)).filled())
                    + Circle::new((0, 0), 6, BLACK.stroke_width(1))
            }))
            .map_err(de)?;
        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(60)
            .margin_bottom(65)
            .margin_right(10)
            .y_label_area_size(0)
            .right_y_label_area_size(70)
            .build_cartesian_2d(0f64..1f64, zl..zh)
            .map_err(de)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(self.labels[2])
            .label_style(text(14))
            .axis_desc_style(text(16))
            .draw()
            .map_err(de)?;
        let n = 100;
        cb.draw_series((0..n).map(|i| {
            let a = zl + (zh - zl) * i as f64 / n as f64;
            let b = zl + (zh - zl) * (i + 1) as f64 / n as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                viridis(i as f64 / (n - 1) as f64).filled(),
            )
        }))
        .map_err(de)?;
        Ok(())
    }
}

/// A metric over two swept parameters (seed 001 Fig. 9): `z[iy][ix]` at `(xs[ix], ys[iy])`
/// as filled cells with `levels` isolines, a colour bar labelled `z_label`, and the individual
/// trials `samples` (x, y, value) as dots coloured by value. NaN cells are left blank.
pub fn contour(
    title: &str,
    x_label: &str,
    y_label: &str,
    z_label: &str,
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<f64>],
    samples: &[(f64, f64, f64)],
    levels: usize,
) -> Result<Figure, Error> {
    if xs.is_empty() || ys.is_empty() {
        return Err(Error::BadInput("empty contour grid".into()));
    }
    if z.len() != ys.len() || z.iter().any(|r| r.len() != xs.len()) {
        return Err(Error::BadInput(format!(
            "z must be {} rows of {} values",
            ys.len(),
            xs.len()
        )));
    }
    render(&Contour {
        title,
        labels: [x_label, y_label, z_label],
        xs,
        ys,
        z,
        samples,
        levels,
    })
}
