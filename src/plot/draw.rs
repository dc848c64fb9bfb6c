//! One chart panel drawn with `plotters` on its SVG back end: the plot area (grid, axes
//! with tick labels, series, error bars) on the left, the legend column on the right.
//!
//! Geometry: a panel is [`PANEL_W`] x [`PANEL_H`] pixels; the legend takes [`LEGEND_W`]
//! when a series has a label. Ranges come from every plottable value (error-bar ends
//! included): whole decades on a log axis, the data plus 5 % on a linear one. Points an
//! axis cannot show (non-finite, `<= 0` on a log axis) are skipped and break a line.

use super::{Chart, Series, Style};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Panel width (SVG user units, PNG pixels).
pub(crate) const PANEL_W: u32 = 960;
/// Panel height.
pub(crate) const PANEL_H: u32 = 600;
/// Width of the legend column.
const LEGEND_W: u32 = 230;
/// Every text element's family; the rasteriser maps it to DejaVu Sans.
const FONT: FontFamily = FontFamily::SansSerif;

/// Distinct colours (Tableau 10), cycled.
const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Colour of each series: every labelled series takes the next palette colour; a series
/// with an empty label shares the colour of the nearest labelled series before it (so a
/// fitted curve or marked points are drawn in their data's colour).
pub(crate) fn colours(series: &[Series]) -> Vec<RGBColor> {
    let mut next = 0usize;
    let mut last: Option<usize> = None;
    series
        .iter()
        .map(|s| {
            let k = if s.label.is_empty() {
                last.unwrap_or(next)
            } else {
                next += 1;
                last = Some(next - 1);
                next - 1
            };
            PALETTE[k % PALETTE.len()]
        })
        .collect()
}

/// Whether an axis can show `v`.
pub(crate) fn plottable(v: f64, log: bool) -> bool {
    v.is_finite() && (!log || v > 0.0)
}

/// The range an axis shows for these values.
pub(crate) fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|&v| plottable(v, log))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    match (lo <= hi, log) {
        (false, true) => (1.0, 10.0),
        (false, false) => (0.0, 1.0),
        (true, true) => {
            let (a, b) = (lo.log10().floor(), hi.log10().ceil());
            let b = if b > a { b } else { a + 1.0 };
            // A hair beyond the decades, so that plotters' key points (the first power of
            // ten at or above the start, in floating point) include both ends.
            (10f64.powf(a) * (1.0 - 1e-9), 10f64.powf(b) * (1.0 + 1e-9))
        }
        (true, false) => {
            let pad = if hi > lo {
                0.05 * (hi - lo)
            } else {
                (0.1 * lo.abs()).max(0.5)
            };
            (lo - pad, hi + pad)
        }
    }
}

/// The (x, y) ranges of a chart.
pub(crate) fn axes(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let x = range(
        chart.series.iter().flat_map(|s| s.x.iter().copied()),
        chart.log_x,
    );
    let ys = chart.series.iter().flat_map(|s| {
        let n = s.x.len().min(s.y.len());
        (0..n)
            .filter(|&i| plottable(s.x[i], chart.log_x))
            .flat_map(move |i| {
                let lo = s.y_low.as_ref().and_then(|v| v.get(i).copied());
                let hi = s.y_high.as_ref().and_then(|v| v.get(i).copied());
                [Some(s.y[i]), lo, hi].into_iter().flatten()
            })
    });
    (x, range(ys, chart.log_y))
}

/// A tick label: `1`, `10`, `10²`, `10⁻³` at the decades of a log axis; a short decimal
/// (or `1.5e-5`) elsewhere.
pub(crate) fn tick_label(v: f64, log: bool) -> String {
    if log && v > 0.0 {
        let k = v.log10().round();
        if (v / 10f64.powf(k) - 1.0).abs() < 1e-9 {
            return match k as i32 {
                0 => "1".into(),
                1 => "10".into(),
                k => format!("10{}", superscript(k)),
            };
        }
    }
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let a = v.abs();
    let s = if a != 0.0 && !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        }
    } else {
        trim(format!("{v:.6}"))
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

fn superscript(k: i32) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut out = String::new();
    if k < 0 {
        out.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        out.push(DIGITS[c as usize - '0' as usize]);
    }
    out
}

type Failed<DB> = DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>;

/// Draws `chart` into `area`, one panel.
pub(crate) fn panel<DB: DrawingBackend>(
    chart: &Chart,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), Failed<DB>> {
    area.fill(&WHITE)?;
    let with_legend = chart.series.iter().any(|s| !s.label.is_empty());
    let (plot, legend_area) = if with_legend {
        let (p, l) = area.split_horizontally(PANEL_W - LEGEND_W);
        (p, Some(l))
    } else {
        (area.clone(), None)
    };
    let ((x0, x1), (y0, y1)) = axes(chart);
    match (chart.log_x, chart.log_y) {
        (true, true) => plot_area(chart, &plot, (x0..x1).log_scale(), (y0..y1).log_scale())?,
        (true, false) => plot_area(chart, &plot, (x0..x1).log_scale(), y0..y1)?,
        (false, true) => plot_area(chart, &plot, x0..x1, (y0..y1).log_scale())?,
        (false, false) => plot_area(chart, &plot, x0..x1, y0..y1)?,
    }
    if let Some(l) = legend_area {
        legend(chart, &l)?;
    }
    Ok(())
}

/// The plot area on coordinates `x` and `y` (log or linear).
fn plot_area<DB, X, Y>(
    chart: &Chart,
    area: &DrawingArea<DB, Shift>,
    x: X,
    y: Y,
) -> Result<(), Failed<DB>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut ctx = ChartBuilder::on(area)
        .caption(&chart.title, (FONT, 22).into_font().style(FontStyle::Bold))
        .margin_top(8)
        .margin_left(12)
        .margin_right(16)
        .x_label_area_size(58)
        .y_label_area_size(84)
        .build_cartesian_2d(x, y)?;
    let (log_x, log_y) = (chart.log_x, chart.log_y);
    let fx = move |v: &f64| tick_label(*v, log_x);
    let fy = move |v: &f64| tick_label(*v, log_y);
    ctx.configure_mesh()
        .bold_line_style(RGBColor(200, 200, 200))
        .light_line_style(RGBColor(235, 235, 235))
        .axis_style(RGBColor(51, 51, 51))
        .label_style((FONT, 17).into_font().color(&RGBColor(34, 34, 34)))
        .axis_desc_style((FONT, 18).into_font().color(&RGBColor(17, 17, 17)))
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .draw()?;
    let colours = colours(&chart.series);
    for (s, &c) in chart.series.iter().zip(&colours) {
        series(&mut ctx, s, c, chart)?;
    }
    // A frame around the plot area (the mesh draws only the left and bottom axes).
    let (xr, yr) = (ctx.x_range(), ctx.y_range());
    ctx.plotting_area().draw(&Rectangle::new(
        [(xr.start, yr.start), (xr.end, yr.end)],
        ShapeStyle::from(RGBColor(51, 51, 51)).stroke_width(1),
    ))?;
    Ok(())
}

/// One series: error bars, line pieces between gaps, markers.
fn series<DB, X, Y>(
    ctx: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    s: &Series,
    colour: RGBColor,
    chart: &Chart,
) -> Result<(), Failed<DB>>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let n = s.x.len().min(s.y.len());
    let ok = |i: usize| plottable(s.x[i], chart.log_x) && plottable(s.y[i], chart.log_y);
    if let (Some(lo), Some(hi)) = (&s.y_low, &s.y_high) {
        let bars: Vec<_> = (0..n.min(lo.len()).min(hi.len()))
            .filter(|&i| {
                plottable(s.x[i], chart.log_x)
                    && plottable(lo[i], chart.log_y)
                    && plottable(hi[i], chart.log_y)
                    // A bar shorter than a pixel is not drawn (the rasteriser cannot
                    // stroke a zero-length line).
                    && ctx.backend_coord(&(s.x[i], lo[i])) != ctx.backend_coord(&(s.x[i], hi[i]))
            })
            .map(|i| {
                let mid = if ok(i) { s.y[i] } else { lo[i] };
                ErrorBar::new_vertical(
                    s.x[i],
                    lo[i],
                    mid,
                    hi[i],
                    colour.mix(0.8).stroke_width(1),
                    6,
                )
            })
            .collect();
        ctx.draw_series(bars)?;
    }
    if matches!(s.style, Style::Line | Style::Dashed | Style::LineMarkers) {
        let style = colour.stroke_width(2);
        let mut piece: Vec<(f64, f64)> = Vec::new();
        for i in 0..=n {
            if i < n && ok(i) {
                piece.push((s.x[i], s.y[i]));
                continue;
            }
            // A piece needs two distinct pixels (the same reason as the bars).
            let first = piece.first().map(|p| ctx.backend_coord(p));
            if piece.iter().any(|p| Some(ctx.backend_coord(p)) != first) {
                let points = std::mem::take(&mut piece);
                if s.style == Style::Dashed {
                    ctx.draw_series(DashedLineSeries::new(points, 8, 5, style))?;
                } else {
                    ctx.draw_series(LineSeries::new(points, style))?;
                }
            }
            piece.clear();
        }
    }
    if matches!(s.style, Style::Markers | Style::LineMarkers) {
        ctx.draw_series(
            (0..n)
                .filter(|&i| ok(i))
                .map(|i| Circle::new((s.x[i], s.y[i]), 3, colour.filled())),
        )?;
    }
    Ok(())
}

/// The legend column: a swatch in each labelled series' style and its label (at most 30
/// characters; rows that do not fit are counted as "+N more").
fn legend<DB: DrawingBackend>(
    chart: &Chart,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), Failed<DB>> {
    let colours = colours(&chart.series);
    let labelled: Vec<(&Series, RGBColor)> = chart
        .series
        .iter()
        .zip(colours)
        .filter(|(s, _)| !s.label.is_empty())
        .collect();
    let (row, size) = if labelled.len() > 24 {
        (14, 13)
    } else {
        (20, 16)
    };
    let (top, x0) = (54, 4);
    let max_rows = ((PANEL_H as i32 - top - 62) / row).max(1) as usize;
    let text = |size: i32, c: RGBColor| {
        (FONT, size)
            .into_font()
            .color(&c)
            .pos(Pos::new(HPos::Left, VPos::Center))
    };
    for (k, (s, c)) in labelled.iter().enumerate().take(max_rows) {
        let y = top + k as i32 * row;
        let style = c.stroke_width(2);
        match s.style {
            Style::Markers => area.draw(&Circle::new((x0 + 12, y), 3, c.filled()))?,
            Style::Dashed => {
                for (a, b) in [(0, 8), (13, 21)] {
                    area.draw(&PathElement::new(vec![(x0 + a, y), (x0 + b, y)], style))?;
                }
            }
            Style::Line | Style::LineMarkers => {
                area.draw(&PathElement::new(vec![(x0, y), (x0 + 24, y)], style))?;
                if s.style == Style::LineMarkers {
                    area.draw(&Circle::new((x0 + 12, y), 3, c.filled()))?;
                }
            }
        }
        let label: String = if s.label.chars().count() > 30 {
            let mut t: String = s.label.chars().take(29).collect();
            t.push('…');
            t
        } else {
            s.label.clone()
        };
        area.draw(&Text::new(
            label,
            (x0 + 30, y),
            text(size, RGBColor(34, 34, 34)),
        ))?;
    }
    if labelled.len() > max_rows {
        area.draw(&Text::new(
            format!("+{} more", labelled.len() - max_rows),
            (x0, top + max_rows as i32 * row),
            text(size, RGBColor(85, 85, 85)),
        ))?;
    }
    Ok(())
}
