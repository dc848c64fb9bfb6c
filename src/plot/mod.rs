//! Charts for `vgyro eval --plots` and `vgyro allan --plot`: log-log and linear plots
//! (Allan deviations with confidence error bars and fitted lines, angle error growth,
//! tracking), drawn with [`plotters`] (feature `plots`; the daemon's build leaves it out).
//!
//! A [`Chart`] is a title, axis labels, log or linear axes and [`Series`] (lines, dashed
//! fits, markers, error bars from `y_low`/`y_high`). Decades of a log axis are labelled
//! `10³`, `10⁻²`; values an axis cannot show (non-finite, `<= 0` on a log axis) are
//! skipped. Each labelled series gets the next palette colour; a series with an empty
//! label is left out of the legend and drawn in the colour of the labelled series before
//! it (a fit or marked points beside their data). [`write`] picks the format from the
//! file extension, [`write_grid`] lays several charts out as panels of one image. Units
//! are whatever the caller's data are in; the chart does not convert.
//!
//! Every chart is drawn once, by plotters' SVG back end; `.svg` writes that text, `.png`
//! rasterises it with `resvg` (`raster.rs`, system fonts, DejaVu Sans for `sans-serif`),
//! so the two files of a chart are the same picture. Why not plotters' own bitmap back
//! end: it needs a font rasteriser of its own (`ab_glyph` with a font file the caller
//! finds and registers, or `font-kit` with FreeType and fontconfig) and an encoder
//! (`image`), beside text laid out with different metrics than the SVG's; resvg is
//! already the one pure-Rust renderer of the SVG here. Measured, 2026-12-18, 2-core VM,
//! `cargo build --release`: see the README's "Plots" paragraph for what the feature
//! costs the binary and the build.

mod draw;
mod raster;

use plotters::prelude::{IntoDrawingArea, SVGBackend};
use std::path::{Path, PathBuf};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Solid line through the points.
    Line,
    /// Dashed line (e.g. a fitted model term).
    Dashed,
    /// Markers only.
    Markers,
    /// Solid line with markers.
    LineMarkers,
}

/// One data series. `x` and `y` pair up to the shorter length; `y_low`/`y_high`, when
/// both are present, draw a vertical error bar at each `x`.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text (empty: not listed in the legend).
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// Lower ends of the error bars.
    pub y_low: Option<Vec<f64>>,
    /// Upper ends of the error bars.
    pub y_high: Option<Vec<f64>>,
    /// Drawing style.
    pub style: Style,
}

/// One chart panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// Label under the x axis (state the unit).
    pub x_label: String,
    /// Label beside the y axis (state the unit).
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The series, drawn in order (later on top).
    pub series: Vec<Series>,
}

/// Errors writing a chart, each naming the output path.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Writing the file failed.
    #[error("cannot write plot {path}: {source}")]
    Io {
        /// Output path.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The extension is neither `.svg` nor `.png`.
    #[error("plot {path}: unsupported file extension (use .svg or .png)")]
    Extension {
        /// Output path.
        path: PathBuf,
    },
    /// Drawing the chart failed (a bug in this module).
    #[error("plot {path}: cannot draw: {message}")]
    Draw {
        /// Output path.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The generated SVG did not parse (a bug in this module).
    #[error("plot {path}: generated SVG did not parse: {message}")]
    Svg {
        /// Output path.
        path: PathBuf,
        /// Parser message.
        message: String,
    },
    /// Rasterising or encoding the PNG failed.
    #[error("plot {path}: cannot render PNG: {message}")]
    Png {
        /// Output path.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Nothing to draw.
    #[error("plot {path}: no charts to draw")]
    Empty {
        /// Output path.
        path: PathBuf,
    },
}

/// The chart as a standalone SVG document; an error is plotters' (a bug here).
pub fn to_svg(chart: &Chart) -> Result<String, String> {
    document(std::slice::from_ref(chart), 1)
}

/// Panels in a grid of `columns`, as one SVG document.
fn document(charts: &[Chart], columns: usize) -> Result<String, String> {
    let columns = columns.clamp(1, charts.len().max(1));
    let rows = charts.len().div_ceil(columns).max(1);
    let size = (draw::PANEL_W * columns as u32, draw::PANEL_H * rows as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let panels = root.split_evenly((rows, columns));
        for (chart, area) in charts.iter().zip(&panels) {
            draw::panel(chart, area).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    // plotters' dashed series can end in a dash shorter than a pixel, written as a
    // polyline whose points are all one pixel: invisible everywhere, and resvg's stroker
    // logs a warning for each. plotters writes one element per line.
    let mut out = String::with_capacity(svg.len());
    for line in svg.lines().filter(|l| !zero_length_polyline(l)) {
        out.push_str(line);
        out.push('\n');
    }
    Ok(out)
}

/// `<polyline ... points="x,y x,y "/>` with every point the same.
fn zero_length_polyline(line: &str) -> bool {
    let Some(points) = line
        .strip_prefix("<polyline ")
        .and_then(|l| l.split("points=\"").nth(1))
        .and_then(|p| p.split('"').next())
    else {
        return false;
    };
    let mut it = points.split_whitespace();
    let first = it.next();
    first.is_some() && it.all(|p| Some(p) == first)
}

/// Writes `chart` to `path`: `.svg` as SVG text, `.png` rasterised.
pub fn write(chart: &Chart, path: &Path) -> Result<(), PlotError> {
    write_grid(std::slice::from_ref(chart), 1, path)
}

/// Writes several charts as panels of one image, `columns` per row, by extension.
pub fn write_grid(charts: &[Chart], columns: usize, path: &Path) -> Result<(), PlotError> {
    if charts.is_empty() {
        return Err(PlotError::Empty { path: path.into() });
    }
    let doc = document(charts, columns).map_err(|message| PlotError::Draw {
        path: path.into(),
        message,
    })?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let bytes = match ext.as_deref() {
        Some("svg") => doc.into_bytes(),
        Some("png") => raster::png(&doc, path)?,
        _ => return Err(PlotError::Extension { path: path.into() }),
    };
    std::fs::write(path, bytes).map_err(|source| PlotError::Io {
        path: path.into(),
        source,
    })
}

#[cfg(test)]
mod tests;
