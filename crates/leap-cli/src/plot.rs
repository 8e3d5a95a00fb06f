//! PNG plots of the reports: characterization trends, the per-cut improvement grid
//! (paper Fig. 2C) and prediction error over time (paper appendix figure).
//!
//! Fonts come from the DejaVu Sans file embedded in the binary, registered with
//! plotters' ab_glyph backend, so plotting needs no system font libraries. Every PNG
//! is drawn into a temporary file in the target folder and renamed into place, so a
//! failed plot never leaves half a picture behind.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Font family name used by all plots.
const FAMILY: &str = "sans-serif";

fn register_fonts() {
    REGISTER.call_once(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            // The embedded file is a valid TrueType font; failure here would be a build defect,
            // and plots then come out without text rather than crashing the command.
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

/// Draws into a temporary PNG beside `path` and renames it into place.
fn atomic_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
where
    F: FnOnce(DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<()>,
{
    register_fonts();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".leap-plot-")
        .suffix(".png")
        .tempfile_in(dir)
        .with_context(|| format!("creating a temporary plot file in {}", dir.display()))?;
    {
        let root = BitMapBackend::new(tmp.path(), size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw(root.clone())?;
        root.present()
            .map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    }
    tmp.persist(path)
        .map_err(|e| anyhow!("renaming plot into {}: {}", path.display(), e.error))?;
    Ok(())
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e}")
}

/// One named line of a line plot.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

/// One panel of a multi-panel line plot.
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xmin = f64::INFINITY;
    let mut xmax = f64::NEG_INFINITY;
    let mut ymin = f64::INFINITY;
    let mut ymax = f64::NEG_INFINITY;
    for s in &panel.series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xmin = xmin.min(x);
                xmax = xmax.max(x);
                ymin = ymin.min(y);
                ymax = ymax.max(y);
            }
        }
    }
    if !xmin.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if xmax - xmin < 1e-12 {
        xmax = xmin + 1.0;
    }
    let pad = ((ymax - ymin) * 0.08).max(1e-9);
    ((xmin, xmax), (ymin - pad, ymax + pad))
}

/// Panels stacked in `rows` x `cols`, each a line plot with a legend.
pub fn line_panels(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<()> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (520 * cols as u32, 300 * rows as u32 + 40);
    atomic_png(path, size, |root| {
        let root = root.titled(title, (FAMILY, 22).into_font()).map_err(err)?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let ((x0, x1), (y0, y1)) = bounds(panel);
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, (FAMILY, 16).into_font())
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style((FAMILY, 12).into_font())
                .axis_desc_style((FAMILY, 13).into_font())
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(err)?;
            for s in &panel.series {
                let color = s.color;
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                let drawn = chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                    .map_err(err)?;
                // A series without a label (the second edge of a band) stays out of the legend.
                if !s.label.is_empty() {
                    drawn.label(s.label.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                    });
                }
            }
            chart
                .configure_series_labels()
                .label_font((FAMILY, 12).into_font())
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(err)?;
        }
        Ok(())
    })
}

/// Colour of an improvement (MSE reduction) between -100% (red) and +100% (green).
fn improvement_color(r: f64) -> RGBColor {
    if !r.is_finite() {
        return RGBColor(200, 200, 200);
    }
    let r = r.clamp(-1.0, 1.0);
    if r >= 0.0 {
        let t = r;
        RGBColor(
            (255.0 * (1.0 - t) + 26.0 * t) as u8,
            (255.0 * (1.0 - t) + 150.0 * t) as u8,
            (255.0 * (1.0 - t) + 65.0 * t) as u8,
        )
    } else {
        let t = -r;
        RGBColor(
            (255.0 * (1.0 - t) + 215.0 * t) as u8,
            (255.0 * (1.0 - t) + 48.0 * t) as u8,
            (255.0 * (1.0 - t) + 39.0 * t) as u8,
        )
    }
}

/// Grid of MSE reduction per cut coordinate: rows are struts, columns heights
/// (paper Fig. 2C). `cells[row][col]` is `None` where no cut was evaluated.
pub fn improvement_grid(
    path: &Path,
    title: &str,
    row_labels: &[&str],
    cells: &[Vec<Option<f64>>],
) -> Result<()> {
    let rows = cells.len();
    let cols = cells.iter().map(|r| r.len()).max().unwrap_or(0);
    let cell = 80i32;
    let left = 60i32;
    let top = 70i32;
    let w = (left + cell * cols as i32 + 30) as u32;
    let h = (top + cell * rows as i32 + 60) as u32;
    atomic_png(path, (w.max(400), h), |root| {
        let title_style = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK);
        root.draw(&Text::new(title.to_string(), (10, 12), title_style.clone()))
            .map_err(err)?;
        let label = TextStyle::from((FAMILY, 15).into_font()).color(&BLACK);
        let small = TextStyle::from((FAMILY, 13).into_font()).color(&BLACK);
        for c in 0..cols {
            root.draw(&Text::new(
                format!("{c}"),
                (left + c as i32 * cell + cell / 2 - 5, top - 22),
                label.clone(),
            ))
            .map_err(err)?;
        }
        for (r, row) in cells.iter().enumerate() {
            let y = top + r as i32 * cell;
            let name = row_labels.get(r).copied().unwrap_or("?");
            root.draw(&Text::new(
                name.to_string(),
                (left - 35, y + cell / 2 - 8),
                label.clone(),
            ))
            .map_err(err)?;
            for (c, v) in row.iter().enumerate() {
                let x = left + c as i32 * cell;
                let color = v.map(improvement_color).unwrap_or(RGBColor(230, 230, 230));
                root.draw(&Rectangle::new(
                    [(x + 2, y + 2), (x + cell - 2, y + cell - 2)],
                    color.filled(),
                ))
                .map_err(err)?;
                let text = match v {
                    Some(v) if v.is_finite() => format!("{:.0}%", v * 100.0),
                    Some(_) => "n/a".to_string(),
                    None => "-".to_string(),
                };
                root.draw(&Text::new(
                    text,
                    (x + cell / 2 - 18, y + cell / 2 - 8),
                    small.clone(),
                ))
                .map_err(err)?;
            }
        }
        root.draw(&Text::new(
            "height (link level 0 = base)".to_string(),
            (left, top + rows as i32 * cell + 12),
            small.clone(),
        ))
        .map_err(err)?;
        root.draw(&Text::new(
            "cell: mean MSE reduction after adaptation (green better, red worse)".to_string(),
            (left, top + rows as i32 * cell + 32),
            small,
        ))
        .map_err(err)?;
        Ok(())
    })
}

/// A labelled matrix of non-negative values as a heatmap (white = 0, dark blue = the
/// largest value), each cell with its value printed: the wrist study's error matrix
/// (rows: configuration adapted on, columns: configuration evaluated on).
pub fn value_heatmap(
    path: &Path,
    title: &str,
    row_labels: &[String],
    col_labels: &[String],
    cells: &[Vec<f64>],
    footer: &str,
) -> Result<()> {
    let rows = cells.len();
    let cols = cells.iter().map(|r| r.len()).max().unwrap_or(0);
    let cell = 90i32;
    let left = 190i32;
    let top = 90i32;
    let w = (left + cell * cols as i32 + 30) as u32;
    let h = (top + cell * rows as i32 + 70) as u32;
    let vmax = cells
        .iter()
        .flatten()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-12);
    atomic_png(path, (w.max(500), h), |root| {
        let title_style = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK);
        root.draw(&Text::new(title.to_string(), (10, 12), title_style))
            .map_err(err)?;
        let label = TextStyle::from((FAMILY, 13).into_font()).color(&BLACK);
        for (c, name) in col_labels.iter().enumerate().take(cols) {
            root.draw(&Text::new(
                name.clone(),
                (left + c as i32 * cell + 4, top - 22),
                label.clone(),
            ))
            .map_err(err)?;
        }
        for (r, row) in cells.iter().enumerate() {
            let y = top + r as i32 * cell;
            let name = row_labels.get(r).cloned().unwrap_or_default();
            root.draw(&Text::new(name, (10, y + cell / 2 - 8), label.clone()))
                .map_err(err)?;
            for (c, v) in row.iter().enumerate() {
                let x = left + c as i32 * cell;
                let t = if v.is_finite() {
                    (v / vmax).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let color = RGBColor(
                    (255.0 * (1.0 - t) + 8.0 * t) as u8,
                    (255.0 * (1.0 - t) + 48.0 * t) as u8,
                    (255.0 * (1.0 - t) + 107.0 * t) as u8,
                );
                root.draw(&Rectangle::new(
                    [(x + 2, y + 2), (x + cell - 2, y + cell - 2)],
                    color.filled(),
                ))
                .map_err(err)?;
                if r == c {
                    root.draw(&Rectangle::new(
                        [(x + 2, y + 2), (x + cell - 2, y + cell - 2)],
                        ShapeStyle::from(&RGBColor(215, 48, 39)).stroke_width(3),
                    ))
                    .map_err(err)?;
                }
                let ink = if t > 0.55 { WHITE } else { BLACK };
                let text = if v.is_finite() {
                    format!("{v:.3}")
                } else {
                    "n/a".into()
                };
                root.draw(&Text::new(
                    text,
                    (x + cell / 2 - 20, y + cell / 2 - 8),
                    TextStyle::from((FAMILY, 14).into_font()).color(&ink),
                ))
                .map_err(err)?;
            }
        }
        root.draw(&Text::new(
            footer.to_string(),
            (10, top + rows as i32 * cell + 14),
            label.clone(),
        ))
        .map_err(err)?;
        root.draw(&Text::new(
            "rows: adapted on; columns: evaluated on; red frame: diagonal (adapted)".to_string(),
            (10, top + rows as i32 * cell + 36),
            label,
        ))
        .map_err(err)?;
        Ok(())
    })
}

/// Colours used consistently across plots.
pub mod colors {
    use plotters::style::RGBColor;
    pub const BEFORE: RGBColor = RGBColor(215, 48, 39);
    pub const AFTER: RGBColor = RGBColor(26, 110, 190);
    pub const REFERENCE: RGBColor = RGBColor(90, 90, 90);
    /// Uncertainty bands (a light tint of AFTER).
    pub const BAND: RGBColor = RGBColor(120, 200, 120);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_files_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("lines.png");
        let panels = vec![Panel {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series {
                label: "a".into(),
                points: (0..10).map(|i| (i as f64, (i * i) as f64)).collect(),
                color: colors::AFTER,
            }],
        }];
        line_panels(&p, "title", &panels, 1).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let g = dir.path().join("grid.png");
        improvement_grid(
            &g,
            "grid",
            &["A", "B"],
            &[vec![Some(0.5), None], vec![Some(-0.2), Some(f64::NAN)]],
        )
        .unwrap();
        assert_eq!(&std::fs::read(&g).unwrap()[1..4], b"PNG");
        // No temporary files left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }
}
