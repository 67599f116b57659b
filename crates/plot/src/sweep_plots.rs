//! Figures of a parameter sweep: metrics against a swept parameter in panels, with the
//! acceptance threshold drawn in each panel.

use crate::draw::{Draw, colour, de, render, span, text};
use crate::plots2d::Series;
use crate::{Error, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One panel of [`metric_panels`]: one metric against the swept parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// The panel's title (the metric's name).
    pub title: String,
    /// The y axis label (put the unit in it).
    pub y_label: String,
    /// One line per value of the other swept parameters; a NaN y breaks the line (a run
    /// without that metric).
    pub series: Vec<Series>,
    /// The acceptance threshold (or the true count), drawn as a dashed red horizontal line.
    pub threshold: Option<f64>,
    /// Whether the metric is a count or a yes/no: integer ticks, and the y range covers at
    /// least one unit around the values.
    pub integer: bool,
    /// The y values the panel covers whatever its values (`Some((0.0, 1.0))` for a score, so
    /// that panels side by side share a scale); `None`: the values' and the threshold's span.
    pub y_range: Option<(f64, f64)>,
}

struct Panels<'a> {
    title: &'a str,
    x_label: &'a str,
    panels: &'a [Panel],
    columns: usize,
}

impl Panels<'_> {
    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns)
    }
}

/// The runs of finite points of a series (a NaN breaks the line).
fn runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for &p in points {
        if p.0.is_finite() && p.1.is_finite() {
            if let Some(last) = out.last_mut() {
                last.push(p);
            }
        } else if out.last().is_some_and(|l| !l.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// Tick labels with as few digits as the range needs.
fn tick(v: f64, range: f64) -> String {
    let digits = if range >= 20.0 {
        0
    } else if range >= 2.0 {
        1
    } else if range >= 0.2 {
        2
    } else if range >= 0.02 {
        3
    } else {
        4
    };
    format!("{v:.digits$}")
}

/// The colour of the i-th series: the palette without its red, which is the threshold's.
fn series_colour(i: usize) -> RGBColor {
    colour(if i >= 3 { i + 1 } else { i })
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x_label: &str,
    legend: bool,
    big: bool,
) -> Result<(), String> {
    let all = || panel.series.iter().flat_map(|s| s.points.iter());
    let (xl, xh) = span(all().map(|p| p.0));
    let (mut yl, mut yh) = match panel.y_range {
        Some((l, h)) => span([l, h].into_iter()),
        None => span(all().map(|p| p.1).chain(panel.threshold)),
    };
    if panel.integer {
        yl = yl.min(yl.ceil() - 0.5);
        yh = yh.max(yh.floor() + 0.5);
    }
    if legend || panel.y_range.is_some() {
        // Headroom for the legend box, so that it does not hide the top points (in every
        // panel of a fixed range, so that they keep one scale).
        let entries = panel.series.len() + usize::from(panel.threshold.is_some());
        yh += (yh - yl) * (0.06 * entries as f64).min(0.5);
    }
    let (title_px, label_px, desc_px) = if big { (26, 16, 18) } else { (20, 13, 14) };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, text(title_px))
        .margin(10)
        .x_label_area_size(if big { 50 } else { 40 })
        .y_label_area_size(if big { 80 } else { 65 })
        .build_cartesian_2d(xl..xh, yl..yh)
        .map_err(de)?;
    let (xr, yr) = (xh - xl, yh - yl);
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(panel.y_label.as_str())
        .x_label_formatter(&|v| tick(*v, xr))
        .y_label_formatter(&|v| {
            if panel.integer {
                format!("{v:.0}")
            } else {
                tick(*v, yr)
            }
        })
        .x_labels(12)
        .y_labels(if panel.integer {
            (yr.round() as usize + 1).clamp(2, 8)
        } else {
            6
        })
        .label_style(text(label_px))
        .axis_desc_style(text(desc_px))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(de)?;
    if let Some(t) = panel.threshold {
        let red = RGBColor(200, 30, 30);
        chart
            .draw_series(DashedLineSeries::new(
                [(xl, t), (xh, t)],
                10,
                6,
                red.stroke_width(2),
            ))
            .map_err(de)?
            .label("threshold")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red.stroke_width(2)));
    }
    for (i, s) in panel.series.iter().enumerate() {
        let c = series_colour(i);
        let pieces = runs(&s.points);
        for (k, piece) in pieces.iter().enumerate() {
            let line = chart
                .draw_series(LineSeries::new(piece.iter().copied(), c.stroke_width(2)))
                .map_err(de)?;
            if k == 0 {
                line.label(s.name.clone()).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
            chart
                .draw_series(piece.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(de)?;
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .label_font(text(label_px))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(de)?;
    }
    Ok(())
}

impl Draw for Panels<'_> {
    fn size(&self) -> (u32, u32) {
        if self.panels.len() == 1 {
            (1000, 650)
        } else {
            (self.columns as u32 * 560, self.rows() as u32 * 400 + 50)
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let big = self.panels.len() == 1;
        if big {
            return draw_panel(root, &self.panels[0], self.x_label, true, true);
        }
        let root = root.titled(self.title, text(28)).map_err(de)?;
        let areas = root.split_evenly((self.rows(), self.columns));
        for (i, (area, panel)) in areas.iter().zip(self.panels).enumerate() {
            draw_panel(area, panel, self.x_label, i == 0, false)?;
        }
        Ok(())
    }
}

/// Metrics against one swept parameter (the illumination offset θ, say), one panel per
/// metric in a grid of `columns`, every series in every panel in the same colour order, the
/// threshold dashed in red, the legend in the first panel. With one panel the figure is a
/// single large plot titled by the panel (`title` is then unused).
pub fn metric_panels(
    title: &str,
    x_label: &str,
    panels: &[Panel],
    columns: usize,
) -> Result<Figure, Error> {
    if panels.is_empty() {
        return Err(Error::BadInput("no panels to plot".into()));
    }
    if columns == 0 {
        return Err(Error::BadInput("columns must be at least 1".into()));
    }
    render(&Panels {
        title,
        x_label,
        panels,
        columns: columns.min(panels.len()),
    })
}

/// A fitted surface on a grid, for [`crate::contour`].
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// The total degree of the polynomial actually fitted.
    pub degree: usize,
    /// Grid x values.
    pub xs: Vec<f64>,
    /// Grid y values.
    pub ys: Vec<f64>,
    /// `z[iy][ix]` at `(xs[ix], ys[iy])`.
    pub z: Vec<Vec<f64>>,
}

/// A smooth surface through scattered samples (x, y, z): the least-squares polynomial in x and
/// y of total degree at most `degree` (seed 001 Fig. 9 fits a 4th-order one), evaluated on an
/// `n` × `n` grid over the samples' extent. x and y are scaled to [−1, 1] before the fit. The
/// degree is lowered until each variable has more distinct values than the degree and there
/// are at least twice as many samples as terms; `None` when not even degree 1 fits.
pub fn polynomial_surface(samples: &[(f64, f64, f64)], degree: usize, n: usize) -> Option<Surface> {
    let samples: Vec<(f64, f64, f64)> = samples
        .iter()
        .copied()
        .filter(|s| s.0.is_finite() && s.1.is_finite() && s.2.is_finite())
        .collect();
    let distinct = |f: &dyn Fn(&(f64, f64, f64)) -> f64| {
        let mut v: Vec<f64> = samples.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    let (nx, ny) = (distinct(&|s| s.0), distinct(&|s| s.1));
    let terms = |d: usize| (d + 1) * (d + 2) / 2;
    let degree = (1..=degree)
        .rev()
        .find(|&d| nx > d && ny > d && samples.len() >= 2 * terms(d))?;
    let range = |f: &dyn Fn(&(f64, f64, f64)) -> f64| {
        samples
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            })
    };
    let ((xl, xh), (yl, yh)) = (range(&|s| s.0), range(&|s| s.1));
    let scale = |v: f64, l: f64, h: f64| 2.0 * (v - l) / (h - l) - 1.0;
    let row = |x: f64, y: f64| -> Vec<f64> {
        let (u, v) = (scale(x, xl, xh), scale(y, yl, yh));
        let mut r = Vec::with_capacity(terms(degree));
        for total in 0..=degree {
            for j in 0..=total {
                r.push(u.powi((total - j) as i32) * v.powi(j as i32));
            }
        }
        r
    };
    let a = nalgebra::DMatrix::from_fn(samples.len(), terms(degree), |i, j| {
        row(samples[i].0, samples[i].1)[j]
    });
    let b = nalgebra::DVector::from_iterator(samples.len(), samples.iter().map(|s| s.2));
    let coef = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let n = n.max(2);
    let xs: Vec<f64> = (0..n)
        .map(|i| xl + (xh - xl) * i as f64 / (n - 1) as f64)
        .collect();
    let ys: Vec<f64> = (0..n)
        .map(|i| yl + (yh - yl) * i as f64 / (n - 1) as f64)
        .collect();
    let z = ys
        .iter()
        .map(|&y| {
            xs.iter()
                .map(|&x| row(x, y).iter().zip(coef.iter()).map(|(r, c)| r * c).sum())
                .collect()
        })
        .collect();
    Some(Surface { degree, xs, ys, z })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(name: &str, threshold: Option<f64>) -> Panel {
        Panel {
            title: name.into(),
            y_label: "value".into(),
            series: vec![
                Series {
                    name: "nmc".into(),
                    points: vec![(-90.0, 0.5), (0.0, f64::NAN), (90.0, 0.2)],
                },
                Series {
                    name: "flyby".into(),
                    points: vec![(-90.0, 0.1), (0.0, 0.3), (90.0, 0.4)],
                },
            ],
            threshold,
            integer: false,
            y_range: None,
        }
    }

    #[test]
    fn polynomial_surface_reproduces_a_quadratic_and_refuses_too_few_samples() {
        let f = |x: f64, y: f64| 0.3 + 0.01 * x - 0.2 * y * y + 0.001 * x * y;
        let mut samples = Vec::new();
        for i in 0..7 {
            for j in 0..5 {
                let (x, y) = (-90.0 + 30.0 * i as f64, 0.25 + 0.1875 * j as f64);
                samples.push((x, y, f(x, y)));
            }
        }
        let Surface { degree, xs, ys, z } = polynomial_surface(&samples, 4, 11).unwrap();
        assert_eq!(degree, 4);
        assert_eq!((xs.len(), ys.len(), z.len()), (11, 11, 11));
        assert_eq!((xs[0], xs[10], ys[0], ys[10]), (-90.0, 90.0, 0.25, 1.0));
        for (iy, row) in z.iter().enumerate() {
            for (ix, v) in row.iter().enumerate() {
                let want = f(xs[ix], ys[iy]);
                assert!(
                    (v - want).abs() < 1e-9,
                    "({}, {}): {v} vs {want}",
                    xs[ix],
                    ys[iy]
                );
            }
        }
        assert!(polynomial_surface(&samples[..3], 4, 11).is_none());
    }

    #[test]
    fn nan_breaks_a_line_into_runs() {
        let r = runs(&[(0.0, 1.0), (1.0, f64::NAN), (2.0, 2.0), (3.0, 3.0)]);
        assert_eq!(r, vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
        assert!(runs(&[(0.0, f64::NAN)]).is_empty());
    }

    #[test]
    fn panels_render_to_png_and_svg() {
        let one = metric_panels("t", "θ (deg)", &[panel("E3D", Some(0.02))], 3).unwrap();
        assert!(one.png.starts_with(b"\x89PNG") && one.svg.contains("<svg"));
        let many: Vec<Panel> = (0..5).map(|i| panel(&format!("m{i}"), None)).collect();
        let grid = metric_panels("grid", "θ (deg)", &many, 3).unwrap();
        assert!(grid.svg.contains("m4"));
        assert!(metric_panels("t", "x", &[], 3).is_err());
    }
}
