//! Line charts rendered with plotters into an RGB buffer and written as
//! PNG. The font (DejaVu Sans, see `assets/fonts/DejaVuSans-LICENSE.txt`)
//! is compiled in, so plots look the same on every machine and need no
//! system fonts.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::EvalError;
use crate::io::image::write_rgb8_bytes;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled in; a failure would
        // only drop the labels, so it is not fatal.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// One curve: a name for the legend, a colour and points; a non-finite
/// coordinate breaks the line (e.g. a frame without an estimate).
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Line colour.
    pub color: RGBColor,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
}

/// What a chart shows.
pub struct Chart<'a> {
    /// Caption.
    pub title: &'a str,
    /// Axis labels.
    pub x_label: &'a str,
    /// Axis labels.
    pub y_label: &'a str,
    /// Fixed x range, or `None` to fit the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range, or `None` to fit the data.
    pub y_range: Option<(f64, f64)>,
    /// Same scale on both axes (trajectories).
    pub equal_aspect: bool,
    /// Label the x axis with integers (frame numbers).
    pub integer_x: bool,
}

/// Colours of the report: ground truth, estimate, a second estimate.
pub const GT: RGBColor = RGBColor(40, 40, 40);
/// Estimate colour.
pub const EST: RGBColor = RGBColor(214, 39, 40);
/// Second series colour.
pub const ALT: RGBColor = RGBColor(31, 119, 180);

fn data_range(series: &[Series], axis: usize) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for p in &s.points {
            let v = if axis == 0 { p.0 } else { p.1 };
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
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
    out.retain(|s| !s.is_empty());
    out
}

/// Draws `series` into a `width` x `height` PNG at `path`.
pub fn line_chart(
    path: &Path,
    chart: &Chart,
    series: &[Series],
    (width, height): (u32, u32),
) -> Result<(), EvalError> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| {
        EvalError::Invalid(format!("{}: cannot draw the plot: {e}", path.display()))
    };
    let (mut x, mut y) = (
        chart.x_range.unwrap_or_else(|| data_range(series, 0)),
        chart.y_range.unwrap_or_else(|| data_range(series, 1)),
    );
    if chart.equal_aspect {
        // The plotting area is roughly the image less the label areas.
        let (pw, ph) = (f64::from(width) - 80.0, f64::from(height) - 90.0);
        let scale = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
        let (cx, cy) = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1));
        x = (cx - 0.5 * scale * pw, cx + 0.5 * scale * pw);
        y = (cy - 0.5 * scale * ph, cy + 0.5 * scale * ph);
    }
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut ctx = ChartBuilder::on(&root)
            .caption(chart.title, (FAMILY, 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(|e| fail(&e))?;
        let integer = |v: &f64| format!("{v:.0}");
        let mut mesh = ctx.configure_mesh();
        mesh.x_desc(chart.x_label)
            .y_desc(chart.y_label)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .light_line_style(RGBColor(235, 235, 235));
        if chart.integer_x {
            mesh.x_label_formatter(&integer);
        }
        mesh.draw().map_err(|e| fail(&e))?;
        for s in series {
            let color = s.color;
            for (k, seg) in segments(&s.points).into_iter().enumerate() {
                let line = if seg.len() == 1 {
                    // A lone point between gaps: a short mark so it shows.
                    let (px, py) = seg[0];
                    vec![(px, py), (px + (x.1 - x.0) * 1e-3, py)]
                } else {
                    seg
                };
                let drawn = ctx
                    .draw_series(LineSeries::new(line, color.stroke_width(2)))
                    .map_err(|e| fail(&e))?;
                if k == 0 {
                    drawn.label(s.name.clone()).legend(move |(lx, ly)| {
                        PathElement::new(vec![(lx, ly), (lx + 18, ly)], color.stroke_width(2))
                    });
                }
            }
        }
        ctx.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FAMILY, 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_rgb8_bytes(path, width as usize, height as usize, &buf)
}
