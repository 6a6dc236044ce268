//! Figures like the paper's, as PNG files (plotters, bitmap backend).
//!
//! Text uses DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`, its licence beside
//! it), so figures render the same on a machine without any system fonts.

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (900, 560);

static FONT: Once = Once::new();

/// Registers the embedded font as "sans-serif" (once per process).
pub fn init_fonts() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // The font is compiled in and known to parse; a failure would only lose text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// One line of a [`line_chart`].
pub struct Series<'a> {
    /// Legend label (empty for none).
    pub label: &'a str,
    /// (x, y) points.
    pub points: &'a [(f64, f64)],
    /// Colour.
    pub color: RGBColor,
}

/// Shaded vertical bands (x ranges) drawn behind the series, with a label at the top.
pub struct Band<'a> {
    /// Left and right edge in x units (left > right wraps: drawn as two pieces).
    pub x: (f64, f64),
    /// Label drawn at the top of the band.
    pub label: &'a str,
}

/// A line chart with optional bands (the paper's yellow stable regions), written as PNG.
#[allow(clippy::too_many_arguments)]
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    series: &[Series<'_>],
    bands: &[Band<'_>],
) -> Result<()> {
    init_fonts();
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    let yellow = RGBColor(255, 236, 110).mix(0.55);
    for band in bands {
        let pieces: Vec<(f64, f64)> = if band.x.0 <= band.x.1 {
            vec![band.x]
        } else {
            vec![(band.x.0, x_range.1), (x_range.0, band.x.1)]
        };
        for (a, b) in &pieces {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(*a, y_range.0), (*b, y_range.1)],
                    yellow.filled(),
                )))
                .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        }
        let (a, b) = pieces[0];
        chart
            .draw_series(std::iter::once(Text::new(
                band.label.to_string(),
                ((a + b) / 2.0, y_range.1 - (y_range.1 - y_range.0) * 0.04),
                ("sans-serif", 18),
            )))
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    }
    let mut any_label = false;
    for s in series {
        let color = s.color;
        let drawn = chart
            .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        if !s.label.is_empty() {
            any_label = true;
            drawn.label(s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    }
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    Ok(())
}

/// A bar histogram of pre-binned values: `bins[i]` is the height of [x0 + i w, x0 + (i+1) w).
pub fn bar_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x0: f64,
    width: f64,
    bins: &[f64],
) -> Result<()> {
    init_fonts();
    let top = bins.iter().copied().fold(0.0f64, f64::max).max(1e-12) * 1.08;
    let x1 = x0 + width * bins.len() as f64;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, 0.0..top)
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    chart
        .draw_series(bins.iter().enumerate().map(|(i, &h)| {
            let a = x0 + width * i as f64;
            Rectangle::new([(a, 0.0), (a + width, h)], BLUE.mix(0.7).filled())
        }))
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    Ok(())
}

/// Distinct colours for several series.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];
