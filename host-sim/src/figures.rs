//! Figures like the paper's, as PNG files (plotters, bitmap backend).
//!
//! Text uses DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`, its licence beside
//! it), so figures render the same on a machine without any system fonts.

use crate::body::Body;
use crate::plant::LinkPose;
use anyhow::{Context, Result, anyhow};
use plotters::coord::types::RangedCoordf64;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use plotters_bitmap::BitMapBackendError;
use std::path::Path;
use std::sync::Once;

/// Draws a PNG atomically, like [`crate::output::write_atomic`]: `draw` renders into a
/// sibling temporary file (`.NAME.partial.png`: the backend picks the format from the
/// extension), which replaces `path` only once it is complete; on failure it is removed and
/// `path` is untouched. A `path` that is not a regular file is refused.
pub fn atomic_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    crate::output::check_target(path)?;
    let (tmp, file) = crate::output::create_partial(path, Some("png"))?;
    drop(file);
    // Everything `draw` made (the backend retries its write when dropped unsaved) is gone
    // when it returns, so removing the temporary file afterwards is final.
    let result = draw(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} into place", path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// One readable line for a failed PNG write (plotters prints its backend errors as Rust
/// debug text): "cannot write PATH: No space left on device (os error 28)".
pub fn present_error(path: &Path, e: DrawingAreaErrorKind<BitMapBackendError>) -> anyhow::Error {
    use plotters_backend::DrawingErrorKind::{DrawingError, FontError};
    let why = match &e {
        DrawingAreaErrorKind::BackendError(DrawingError(BitMapBackendError::IOError(io))) => {
            io.to_string()
        }
        DrawingAreaErrorKind::BackendError(DrawingError(BitMapBackendError::ImageError(im))) => {
            im.to_string()
        }
        DrawingAreaErrorKind::BackendError(DrawingError(BitMapBackendError::InvalidBuffer)) => {
            "invalid pixel buffer".to_string()
        }
        DrawingAreaErrorKind::BackendError(FontError(f)) => format!("font error: {f}"),
        DrawingAreaErrorKind::SharingError => "the drawing area is in use".to_string(),
        DrawingAreaErrorKind::LayoutError => "bad layout".to_string(),
    };
    anyhow!("cannot write {}: {why}", path.display())
}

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

/// One series per labelled curve, in [`PALETTE`] order (cycling).
pub fn labelled_series(curves: &[(String, Vec<(f64, f64)>)]) -> Vec<Series<'_>> {
    curves
        .iter()
        .zip(PALETTE.iter().cycle())
        .map(|((label, points), &color)| Series { label, points, color })
        .collect()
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
    banded_chart(path, title, x_label, y_label, x_range, y_range, series, bands, true)
}

/// A line chart whose bands are y ranges (`Band::x` then holds the y edges): the stable
/// regions behind a head direction plotted over time (Fig. 15-16).
#[allow(clippy::too_many_arguments)]
pub fn line_chart_y_bands(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    series: &[Series<'_>],
    bands: &[Band<'_>],
) -> Result<()> {
    banded_chart(path, title, x_label, y_label, x_range, y_range, series, bands, false)
}

/// The white canvas, the caption and the labelled x-y axes every chart of this module draws
/// on (errors name the figure's `path`).
fn axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    Ok(chart)
}

#[allow(clippy::too_many_arguments)]
fn banded_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    series: &[Series<'_>],
    bands: &[Band<'_>],
    along_x: bool,
) -> Result<()> {
    atomic_png(path, |out| {
        init_fonts();
        let root = BitMapBackend::new(out, SIZE).into_drawing_area();
        let mut chart = axes(
            &root,
            path,
            title,
            (x_label, y_label),
            x_range.0..x_range.1,
            y_range.0..y_range.1,
        )?;
        let yellow = RGBColor(255, 236, 110).mix(0.55);
        let range = if along_x { x_range } else { y_range };
        for band in bands {
            let pieces: Vec<(f64, f64)> = if band.x.0 <= band.x.1 {
                vec![band.x]
            } else {
                vec![(band.x.0, range.1), (range.0, band.x.1)]
            };
            for (a, b) in &pieces {
                let corners = if along_x {
                    [(*a, y_range.0), (*b, y_range.1)]
                } else {
                    [(x_range.0, *a), (x_range.1, *b)]
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(corners, yellow.filled())))
                    .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
            }
            let (a, b) = pieces[0];
            let at = if along_x {
                ((a + b) / 2.0, y_range.1 - (y_range.1 - y_range.0) * 0.04)
            } else {
                (x_range.1 - (x_range.1 - x_range.0) * 0.03, (a + b) / 2.0)
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    band.label.to_string(),
                    at,
                    ("sans-serif", 18),
                )))
                .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        }
        let mut any_label = false;
        for s in series {
            let color = s.color;
            // Segment by segment: a 2-pixel polyline joins its segments with mitres, which at
            // a sharp turn (a command dropping to 0) stick out of the axes by many pixels.
            let segments = s
                .points
                .windows(2)
                .map(|w| PathElement::new(vec![w[0], w[1]], color.stroke_width(2)));
            let drawn = chart
                .draw_series(segments)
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
        root.present().map_err(|e| present_error(path, e))?;
        Ok(())
    })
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
    atomic_png(path, |out| {
        init_fonts();
        let top = bins.iter().copied().fold(0.0f64, f64::max).max(1e-12) * 1.08;
        let x1 = x0 + width * bins.len() as f64;
        let root = BitMapBackend::new(out, SIZE).into_drawing_area();
        let mut chart = axes(&root, path, title, (x_label, y_label), x0..x1, 0.0..top)?;
        chart
            .draw_series(bins.iter().enumerate().map(|(i, &h)| {
                let a = x0 + width * i as f64;
                Rectangle::new([(a, 0.0), (a + width, h)], BLUE.mix(0.7).filled())
            }))
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        root.present().map_err(|e| present_error(path, e))?;
        Ok(())
    })
}

/// Bars in named groups, side by side in the order given, each group in its own colour and
/// named under its bars (Fig. 12-13 by body part: a reader sees which parts carry weight).
pub fn grouped_bar_chart(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[(String, Vec<f64>)],
) -> Result<()> {
    atomic_png(path, |out| {
        init_fonts();
        let all = groups.iter().flat_map(|(_, v)| v.iter().copied());
        let top = all.fold(0.0f64, f64::max).max(1e-12) * 1.15;
        let n: usize = groups.iter().map(|(_, v)| v.len()).sum();
        let root = BitMapBackend::new(out, SIZE).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..n.max(1) as f64, 0.0..top)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .x_desc("muscles, grouped by body part")
            .y_desc(y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        let mut x = 0.0f64;
        for (k, (name, values)) in groups.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let start = x;
            chart
                .draw_series(values.iter().enumerate().map(|(i, &h)| {
                    let a = start + i as f64;
                    Rectangle::new([(a + 0.1, 0.0), (a + 0.9, h)], color.mix(0.8).filled())
                }))
                .map_err(|e| err(&e))?;
            x += values.len() as f64;
            // The group's name above its bars, alternating heights so neighbours never meet.
            let y = top * if k % 2 == 0 { 0.97 } else { 0.91 };
            chart
                .draw_series(std::iter::once(Text::new(
                    name.clone(),
                    (start + 0.3, y),
                    ("sans-serif", 13).into_font().color(&color),
                )))
                .map_err(|e| err(&e))?;
            if k + 1 < groups.len() {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, 0.0), (x, top)],
                        BLACK.mix(0.25).stroke_width(1),
                    )))
                    .map_err(|e| err(&e))?;
            }
        }
        root.present().map_err(|e| present_error(path, e))?;
        Ok(())
    })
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

/// A shape to draw in a [`posture_panels`] figure, world coordinates in m (y up, x cranial at
/// the build pose, z the infant's left).
#[derive(Clone, Copy, Debug)]
pub enum Solid {
    /// A sphere.
    Ball {
        /// Centre.
        center: [f32; 3],
        /// Radius.
        radius: f32,
        /// Fill colour.
        color: RGBColor,
    },
    /// A capsule.
    Capsule {
        /// One end.
        a: [f32; 3],
        /// Other end.
        b: [f32; 3],
        /// Radius.
        radius: f32,
        /// Fill colour.
        color: RGBColor,
    },
}

/// One posture: a label and its solids.
pub struct Posture<'a> {
    /// Label drawn above the panel.
    pub label: &'a str,
    /// The body's shapes.
    pub solids: &'a [Solid],
}

/// The solids of a posture for drawing: trunk grey, head skin, left limbs blue, right red.
/// The body is turned about the vertical so that its pelvis-to-chest heading points along +x
/// (the drawing's "from the feet" view then looks along the body whatever its yaw on the
/// floor).
pub fn posture_solids(body: &Body, poses: &[LinkPose]) -> Vec<Solid> {
    use crate::body::segments::{Shape, link};
    let (p, c) = match (poses.get(link::PELVIS), poses.get(link::CHEST)) {
        (Some(p), Some(c)) => (p.translation, c.translation),
        _ => ([0.0; 3], [1.0, 0.0, 0.0]),
    };
    let yaw = (c[2] - p[2]).atan2(c[0] - p[0]);
    let (s, co) = yaw.sin_cos();
    // Rotation taking the heading (cos yaw, sin yaw) in the x-z plane to +x.
    let turn = |v: rapier3d::prelude::Vector| -> [f32; 3] {
        let (x, z) = (v.x - p[0], v.z - p[2]);
        [x * co + z * s, v.y, -x * s + z * co]
    };
    body.placed_shapes(poses)
        .into_iter()
        .map(|p| {
            let color = if p.segment == "head" {
                RGBColor(240, 200, 160)
            } else if p.segment.starts_with("left") {
                RGBColor(90, 130, 220)
            } else if p.segment.starts_with("right") {
                RGBColor(220, 100, 90)
            } else {
                RGBColor(170, 170, 170)
            };
            match p.shape {
                Shape::Ball { center, radius } => {
                    Solid::Ball { center: turn(center), radius, color }
                }
                Shape::Capsule { a, b, radius } => {
                    Solid::Capsule { a: turn(a), b: turn(b), radius, color }
                }
            }
        })
        .collect()
}

/// Pixels per metre in posture drawings: a 62 cm infant spans about 280 px.
const POSTURE_PX_PER_M: f64 = 450.0;

/// Draws postures side by side, each as two orthographic views: from above (image up =
/// world +x, right = +z) and from the feet (image up = +y, right = +z, the floor drawn as a
/// line). Solids are painted back to front. Each view is centred on the solids' mean.
pub fn posture_panels(path: &Path, title: &str, postures: &[Posture<'_>]) -> Result<()> {
    atomic_png(path, |out| {
        init_fonts();
        let n = postures.len().max(1) as u32;
        let panel_w = 300u32;
        let (w, h) = ((panel_w * n).max(720), 760u32);
        let root = BitMapBackend::new(out, (w, h)).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(|e| err(&e))?;
        let panels = root.split_evenly((1, n as usize));
        for (area, posture) in panels.iter().zip(postures) {
            let (aw, ah) = area.dim_in_pixel();
            let top_h = ah / 2;
            area.draw(&Text::new(posture.label.to_string(), (8, 4), ("sans-serif", 18)))
                .map_err(|e| err(&e))?;
            area.draw(&Text::new("from above".to_string(), (8, 26), ("sans-serif", 13)))
                .map_err(|e| err(&e))?;
            area.draw(&Text::new(
                "from the feet".to_string(),
                (8, top_h as i32 + 4),
                ("sans-serif", 13),
            ))
            .map_err(|e| err(&e))?;
            let count = posture.solids.len().max(1) as f32;
            let mut mean = [0f32; 3];
            for s in posture.solids {
                let c = match *s {
                    Solid::Ball { center, .. } => center,
                    Solid::Capsule { a, b, .. } => {
                        [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
                    }
                };
                for k in 0..3 {
                    mean[k] += c[k] / count;
                }
            }
            // View 0: from above, (right, up) = (z, x), depth = y (higher drawn later).
            // View 1: from the feet, (right, up) = (z, y), depth = -x (nearer the feet later).
            for view in 0..2 {
                let (cx, cy) = (
                    aw as f64 / 2.0,
                    if view == 0 { top_h as f64 / 2.0 + 10.0 } else { top_h as f64 * 1.5 },
                );
                let project = |p: [f32; 3]| -> (i32, i32) {
                    let (u, v) = if view == 0 {
                        (p[2] - mean[2], p[0] - mean[0])
                    } else {
                        (p[2] - mean[2], p[1] - mean[1])
                    };
                    (
                        (cx + u as f64 * POSTURE_PX_PER_M) as i32,
                        (cy - v as f64 * POSTURE_PX_PER_M) as i32,
                    )
                };
                let depth = |p: [f32; 3]| if view == 0 { p[1] } else { -p[0] };
                let mut order: Vec<(f32, &Solid)> = posture
                    .solids
                    .iter()
                    .map(|s| {
                        let d = match *s {
                            Solid::Ball { center, .. } => depth(center),
                            Solid::Capsule { a, b, .. } => 0.5 * (depth(a) + depth(b)),
                        };
                        (d, s)
                    })
                    .collect();
                order.sort_by(|x, y| x.0.total_cmp(&y.0));
                if view == 1 {
                    let (_, fy) = project([0.0, 0.0, 0.0]);
                    area.draw(&PathElement::new(
                        vec![(10, fy), (aw as i32 - 10, fy)],
                        BLACK.stroke_width(2),
                    ))
                    .map_err(|e| err(&e))?;
                }
                for (_, s) in order {
                    match *s {
                        Solid::Ball { center, radius, color } => {
                            let r = (radius as f64 * POSTURE_PX_PER_M) as i32;
                            area.draw(&Circle::new(project(center), r, color.filled()))
                                .map_err(|e| err(&e))?;
                            area.draw(&Circle::new(project(center), r, BLACK.stroke_width(1)))
                                .map_err(|e| err(&e))?;
                        }
                        Solid::Capsule { a, b, radius, color } => {
                            let r = (radius as f64 * POSTURE_PX_PER_M).max(1.0);
                            let (pa, pb) = (project(a), project(b));
                            let (dx, dy) = ((pb.0 - pa.0) as f64, (pb.1 - pa.1) as f64);
                            let len = (dx * dx + dy * dy).sqrt().max(1e-9);
                            let (nx, ny) = (-dy / len * r, dx / len * r);
                            let quad = vec![
                                (pa.0 + nx as i32, pa.1 + ny as i32),
                                (pb.0 + nx as i32, pb.1 + ny as i32),
                                (pb.0 - nx as i32, pb.1 - ny as i32),
                                (pa.0 - nx as i32, pa.1 - ny as i32),
                            ];
                            area.draw(&Polygon::new(quad.clone(), color.filled()))
                                .map_err(|e| err(&e))?;
                            for p in [pa, pb] {
                                area.draw(&Circle::new(p, r as i32, color.filled()))
                                    .map_err(|e| err(&e))?;
                            }
                            let mut outline = quad;
                            outline.push(outline[0]);
                            area.draw(&PathElement::new(outline, BLACK.mix(0.35).stroke_width(1)))
                                .map_err(|e| err(&e))?;
                        }
                    }
                }
            }
        }
        root.present().map_err(|e| present_error(path, e))?;
        Ok(())
    })
}

/// One labelled set of points of a [`scatter_chart`].
pub struct PointSet<'a> {
    /// Legend label.
    pub label: &'a str,
    /// (x, y) points.
    pub points: &'a [(f64, f64)],
    /// Colour.
    pub color: RGBColor,
}

/// A scatter chart of labelled point sets, written as PNG.
pub fn scatter_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    sets: &[PointSet<'_>],
) -> Result<()> {
    atomic_png(path, |out| {
        init_fonts();
        let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
        let root = BitMapBackend::new(out, SIZE).into_drawing_area();
        let mut chart = axes(
            &root,
            path,
            title,
            (x_label, y_label),
            x_range.0..x_range.1,
            y_range.0..y_range.1,
        )?;
        for &PointSet { label, points, color } in sets {
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| present_error(path, e))?;
        Ok(())
    })
}
