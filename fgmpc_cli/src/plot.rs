//! PNG figures of closed-loop runs (plotters, bitmap backend).
//!
//! Text needs a TrueType font, loaded at run time from the Debian package `fonts-dejavu-core`
//! ([`FONT_PATH`]); without it the figure is drawn without any text (axes and curves only) and
//! [`Figure::render`] says so in its result.

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::OnceLock;

/// The font used for all text (Debian package `fonts-dejavu-core`).
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Registers the font once per process; `true` if text can be drawn.
fn font_available() -> bool {
    static LOADED: OnceLock<bool> = OnceLock::new();
    *LOADED.get_or_init(|| match std::fs::read(FONT_PATH) {
        Ok(bytes) => {
            // plotters keeps fonts for the process's lifetime; one leak of ~700 KB per process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        }
        Err(_) => false,
    })
}

/// How a curve is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stroke {
    /// Continuous line.
    Solid,
    /// Dashed line (e.g. the FGM run over the exact one, as in the paper's Fig. 3).
    Dashed,
}

/// One curve of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (t, value) points.
    pub points: Vec<(f64, f64)>,
    /// Line style.
    pub stroke: Stroke,
    /// Palette index.
    pub color: usize,
}

/// One panel (axes) of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Panel title (e.g. the signal's name and unit).
    pub title: String,
    /// Curves.
    pub series: Vec<Series>,
}

/// A grid of panels sharing the time axis label.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Figure caption.
    pub caption: String,
    /// x-axis label.
    pub x_label: String,
    /// Panels, row by row.
    pub panels: Vec<Panel>,
    /// Columns of the grid.
    pub columns: usize,
    /// Pixel size of one panel.
    pub panel_size: (u32, u32),
}

fn palette(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 8] = [
        RGBColor(0, 90, 180),
        RGBColor(210, 60, 20),
        RGBColor(20, 140, 60),
        RGBColor(140, 60, 170),
        RGBColor(200, 150, 0),
        RGBColor(90, 90, 90),
        RGBColor(0, 160, 170),
        RGBColor(220, 90, 150),
    ];
    COLORS[i % COLORS.len()]
}

impl Figure {
    /// Draws the figure to a PNG at `path`. Returns whether text was drawn.
    ///
    /// # Errors
    /// Drawing or file errors, with the path.
    pub fn render(&self, path: &Path) -> Result<bool> {
        let text = font_available();
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns).max(1);
        let header = if text { 40 } else { 10 };
        let size = (
            self.panel_size.0 * columns as u32,
            self.panel_size.1 * rows as u32 + header,
        );
        let root = BitMapBackend::new(path, size).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("plot {}: {e}", path.display());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (top, body) = root.split_vertically(header);
        if text {
            top.titled(&self.caption, ("sans-serif", 22))
                .map_err(|e| err(&e))?;
        }
        let areas = body.split_evenly((rows, columns));
        for (panel, area) in self.panels.iter().zip(areas) {
            draw_panel(panel, &area, &self.x_label, text).map_err(|e| err(&e))?;
        }
        root.present()
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(text)
    }
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, plotters::coord::Shift>,
    x_label: &str,
    text: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let all = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // A flat signal still gets a visible band; otherwise 5 % headroom.
    let pad = if y1 - y0 > 1e-12 {
        0.05 * (y1 - y0)
    } else {
        1e-3_f64.max(y0.abs() * 0.05)
    };
    let mut builder = ChartBuilder::on(area);
    builder.margin(8);
    if text {
        builder
            .caption(&panel.title, ("sans-serif", 16))
            .x_label_area_size(32)
            .y_label_area_size(56);
    } else {
        builder.x_label_area_size(4).y_label_area_size(4);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235));
    if text {
        mesh.x_desc(x_label).label_style(("sans-serif", 12));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw()?;
    for s in &panel.series {
        let style = ShapeStyle::from(&palette(s.color)).stroke_width(2);
        let drawn = match s.stroke {
            Stroke::Solid => chart.draw_series(LineSeries::new(s.points.iter().copied(), style))?,
            Stroke::Dashed => {
                chart.draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))?
            }
        };
        if text {
            let color = palette(s.color);
            drawn
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color));
        }
    }
    if text && panel.series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 11))
            .draw()?;
    }
    Ok(())
}
