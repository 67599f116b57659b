//! Shared machinery: fonts, rendering one drawing to both backends, colours.

use crate::{Error, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::OnceLock;

/// The font family every text uses; registered once from the embedded DejaVu Sans.
pub(crate) const FONT: &str = "sans-serif";

static FONTS: OnceLock<Result<(), String>> = OnceLock::new();

/// Registers DejaVu Sans (regular, bold, oblique) under [`FONT`] once per process.
fn fonts() -> Result<(), Error> {
    FONTS
        .get_or_init(|| {
            let reg = |style, bytes| {
                plotters::style::register_font(FONT, style, bytes)
                    .map_err(|_| "the embedded DejaVu font did not load".to_string())
            };
            reg(FontStyle::Normal, dejavu::sans::regular())?;
            reg(FontStyle::Bold, dejavu::sans::bold())?;
            reg(FontStyle::Oblique, dejavu::sans::oblique())?;
            reg(FontStyle::Italic, dejavu::sans::oblique())
        })
        .clone()
        .map_err(Error::Draw)
}

/// A drawing that can be rendered on any plotters backend.
pub(crate) trait Draw {
    /// Pixel size (width, height).
    fn size(&self) -> (u32, u32) {
        (1000, 750)
    }
    /// Draws on a white root area.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Maps any plotters error to text.
pub(crate) fn de<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Renders `d` to PNG bytes and SVG text.
pub(crate) fn render(d: &impl Draw) -> Result<Figure, Error> {
    fonts()?;
    let (w, h) = d.size();
    let mut buf = vec![0u8; (w as usize) * (h as usize) * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| Error::Draw(de(e)))?;
        d.draw(&root).map_err(Error::Draw)?;
        root.present().map_err(|e| Error::Draw(de(e)))?;
    }
    let mut png = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&buf, w, h, image::ColorType::Rgb8)
            .map_err(|e| Error::Draw(e.to_string()))?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| Error::Draw(de(e)))?;
        d.draw(&root).map_err(Error::Draw)?;
        root.present().map_err(|e| Error::Draw(de(e)))?;
    }
    Ok(Figure { png, svg })
}

/// A qualitative palette (Tableau 10, then darker variants), cycled.
pub(crate) fn colour(i: usize) -> RGBColor {
    const P: [(u8, u8, u8); 12] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
        (0, 0, 128),
        (128, 64, 0),
    ];
    let (r, g, b) = P[i % P.len()];
    if i < P.len() {
        RGBColor(r, g, b)
    } else {
        // Second round: darker, so neighbours stay distinguishable.
        RGBColor(r / 2 + 20, g / 2 + 20, b / 2 + 20)
    }
}

/// A sequential colour map (viridis-like) for t in [0, 1].
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(
        (a.0 + f * (b.0 - a.0)) as u8,
        (a.1 + f * (b.1 - a.1)) as u8,
        (a.2 + f * (b.2 - a.2)) as u8,
    )
}

/// `[lo, hi]` of finite values, widened when empty or flat.
pub(crate) fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let pad = lo.abs().max(1.0) * 0.05;
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Text style helper.
pub(crate) fn text(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}
