//! Unit tests of the charts: the SVG parses back (usvg) at the panel size and shows what
//! the chart holds (title escaped, every decade labelled, one marker per plottable point,
//! lines broken at gaps, dashed fits, error bars), the axis ranges, the tick labels, and a
//! PNG of the right size that is neither blank nor solid.

use super::draw::{axes, colours, tick_label, PANEL_H, PANEL_W};
use super::*;
use resvg::usvg;

fn allan_like() -> Chart {
    let taus: Vec<f64> = (0..12).map(|k| 0.01 * 2f64.powi(k)).collect();
    let adev: Vec<f64> = taus.iter().map(|t| 1e-3 / t.sqrt()).collect();
    let mut y = adev.clone();
    y[3] = f64::NAN;
    y[5] = -1.0;
    Chart {
        title: "Allan deviation <test> & more".into(),
        x_label: "tau [s]".into(),
        y_label: "sigma [rad/s]".into(),
        log_x: true,
        log_y: true,
        series: vec![
            Series {
                label: "gyro 0 x".into(),
                x: taus.clone(),
                y,
                y_low: Some(adev.iter().map(|v| v * 0.8).collect()),
                y_high: Some(adev.iter().map(|v| v * 1.25).collect()),
                style: Style::LineMarkers,
            },
            Series {
                label: "ARW fit".into(),
                x: taus.clone(),
                y: adev,
                y_low: None,
                y_high: None,
                style: Style::Dashed,
            },
        ],
    }
}

fn svg(chart: &Chart) -> String {
    to_svg(chart).unwrap_or_else(|e| panic!("{e}"))
}

fn parse(svg: &str) -> usvg::Tree {
    match usvg::Tree::from_str(svg, &usvg::Options::default()) {
        Ok(t) => t,
        Err(e) => panic!("generated SVG does not parse: {e}\n{svg}"),
    }
}

/// The text of every `<text>` element.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

/// The elements of one kind drawn in `colour` (`#1F77B4`).
fn elements<'a>(svg: &'a str, tag: &str, colour: &str) -> Vec<&'a str> {
    svg.split(&format!("<{tag} "))
        .skip(1)
        .filter(|e| e.split('>').next().is_some_and(|a| a.contains(colour)))
        .collect()
}

const BLUE: &str = "#1F77B4";
const ORANGE: &str = "#FF7F0E";

#[test]
fn svg_is_well_formed_sized_and_escaped() {
    let s = svg(&allan_like());
    let tree = parse(&s);
    assert_eq!(tree.size().width(), PANEL_W as f32);
    assert_eq!(tree.size().height(), PANEL_H as f32);
    // The title is escaped, not raw markup.
    assert!(s.contains("Allan deviation &lt;test&gt; &amp; more"), "{s}");
    let t = texts(&s);
    for label in ["tau [s]", "sigma [rad/s]", "gyro 0 x", "ARW fit"] {
        assert!(t.iter().any(|x| x == label), "no text {label:?} in {t:?}");
    }
}

#[test]
fn log_axes_cover_data_in_whole_decades_and_label_each() {
    let chart = allan_like();
    let ((x0, x1), (y0, y1)) = axes(&chart);
    let near = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-6;
    // taus 0.01 .. 20.48 s -> decades 1e-2 .. 1e2.
    assert!(near(x0, 1e-2) && near(x1, 1e2), "{x0} {x1}");
    // y from 0.8e-3/sqrt(20.48) = 1.77e-4 to 1.25e-3/sqrt(0.01) = 1.25e-2.
    assert!(near(y0, 1e-4) && near(y1, 1e-1), "{y0} {y1}");
    let t = texts(&svg(&chart));
    for label in ["10⁻⁴", "10⁻³", "10⁻²", "10⁻¹", "1", "10", "10²"] {
        assert!(t.iter().any(|x| x == label), "no tick {label} in {t:?}");
    }
    // Only decades are labelled on a log axis.
    assert!(
        !t.iter().any(|x| x.starts_with('2') || x.contains("e-")),
        "{t:?}"
    );
}

#[test]
fn tick_labels() {
    assert_eq!(tick_label(1e-3, true), "10⁻³");
    assert_eq!(tick_label(1.0, true), "1");
    assert_eq!(tick_label(10.0, true), "10");
    assert_eq!(tick_label(1e12, true), "10¹²");
    assert_eq!(tick_label(0.1 + 0.2, false), "0.3");
    assert_eq!(tick_label(-0.0, false), "0");
    assert_eq!(tick_label(250.0, false), "250");
    assert_eq!(tick_label(2.5e-5, false), "2.5e-5");
    assert_eq!(tick_label(3e7, false), "3e7");
}

#[test]
fn nan_and_non_positive_points_are_skipped_and_break_the_line() {
    let s = svg(&allan_like());
    assert!(!s.contains("NaN") && !s.contains("inf"));
    // 12 points, 2 unplottable -> 10 filled markers (+1 in the legend swatch); the
    // error bars keep all 12 (their ends are plottable), each with an open circle at
    // its middle.
    let circles = elements(&s, "circle", BLUE);
    let filled = circles
        .iter()
        .filter(|c| c.contains("fill=\"#1F77B4\""))
        .count();
    assert_eq!(filled, 10 + 1);
    assert_eq!(circles.len() - filled, 12);
    // Solid pieces: 0..=2 and 6..=11 (the lone point 4 has no segment), plus the
    // legend swatch, all 2 px wide.
    let solid: Vec<&str> = elements(&s, "polyline", BLUE)
        .into_iter()
        .filter(|p| p.contains("stroke-width=\"2\""))
        .collect();
    assert_eq!(solid.len(), 3, "{solid:?}");
    let points = |p: &str| {
        p.split("points=\"").nth(1).map_or(0, |q| {
            q.split('"').next().unwrap_or("").split_whitespace().count()
        })
    };
    let mut sizes: Vec<usize> = solid.iter().map(|p| points(p)).collect();
    sizes.sort();
    assert_eq!(sizes, [2, 3, 6]);
    // The dashed fit is many short segments; its legend swatch two.
    assert!(elements(&s, "polyline", ORANGE).len() > 20);
    // Twelve error bars, three lines each (the bar and its two ends).
    assert_eq!(elements(&s, "line", BLUE).len(), 12 * 3);
}

#[test]
fn linear_axes_and_empty_chart_render() {
    let chart = Chart {
        title: "linear".into(),
        x_label: "t [s]".into(),
        y_label: "w [deg/s]".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series {
                label: String::new(),
                x: vec![0.0, 1.0, 2.0],
                y: vec![-0.5, f64::INFINITY, 0.25],
                y_low: None,
                y_high: None,
                style: Style::Line,
            },
            Series {
                label: "nothing".into(),
                x: vec![],
                y: vec![],
                y_low: None,
                y_high: None,
                style: Style::Markers,
            },
        ],
    };
    let ((x0, x1), (y0, y1)) = axes(&chart);
    assert!(x0 < 0.0 && x0 > -0.2 && x1 > 2.0 && x1 < 2.2, "{x0} {x1}");
    assert!(y0 < -0.5 && y1 > 0.25 && y1 < 1.0, "{y0} {y1}");
    let s = svg(&chart);
    parse(&s);
    let t = texts(&s);
    assert!(
        t.iter().any(|x| x == "0") && t.iter().any(|x| x == "2"),
        "{t:?}"
    );
    let empty = Chart {
        series: Vec::new(),
        ..chart
    };
    parse(&svg(&empty));
}

#[test]
fn png_is_written_at_the_panel_size_and_not_blank() {
    let dir = std::env::temp_dir().join(format!("vgyro-plot-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let png = dir.join("allan.png");
    let chart = allan_like();
    write(&chart, &png).unwrap_or_else(|e| panic!("{e}"));
    let bytes = std::fs::read(&png).unwrap_or_else(|e| panic!("{e}"));
    assert!(bytes.len() > 5_000, "PNG only {} bytes", bytes.len());
    let img = resvg::tiny_skia::Pixmap::decode_png(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((img.width(), img.height()), (PANEL_W, PANEL_H));
    let non_white = img
        .pixels()
        .iter()
        .filter(|p| p.red() < 200 || p.green() < 200 || p.blue() < 200)
        .count();
    let frac = non_white as f64 / (img.width() * img.height()) as f64;
    assert!(frac > 0.005 && frac < 0.5, "non-white fraction {frac}");

    let grid = dir.join("grid.svg");
    write_grid(&[chart.clone(), chart.clone(), chart], 2, &grid).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(&grid).unwrap_or_else(|e| panic!("{e}"));
    let tree = parse(&text);
    assert_eq!(tree.size().width(), 2.0 * PANEL_W as f32);
    assert_eq!(tree.size().height(), 2.0 * PANEL_H as f32);
    assert_eq!(
        texts(&text).iter().filter(|t| t.contains("Allan")).count(),
        3
    );
    assert!(matches!(
        write(&allan_like(), &dir.join("x.jpg")),
        Err(PlotError::Extension { .. })
    ));
    assert!(matches!(
        write_grid(&[], 2, &dir.join("none.svg")),
        Err(PlotError::Empty { .. })
    ));
    if std::env::var_os("VGYRO_KEEP_PLOT").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn unlabelled_series_share_the_previous_colour() {
    let s = |label: &str| Series {
        label: label.into(),
        x: vec![1.0],
        y: vec![1.0],
        y_low: None,
        y_high: None,
        style: Style::Line,
    };
    let c = colours(&[s(""), s("a"), s(""), s("b"), s(""), s("")]);
    assert_eq!(c[1], c[2]);
    assert_eq!(c[3], c[4]);
    assert_eq!(c[4], c[5]);
    assert_ne!(c[1], c[3]);
    assert_eq!(c[0], c[1]);
}

#[test]
fn zero_length_polylines_are_dropped() {
    assert!(super::zero_length_polyline(
        r##"<polyline fill="none" stroke="#D62728" points="655,258 655,258 "/>"##
    ));
    assert!(!super::zero_length_polyline(
        r##"<polyline fill="none" stroke="#D62728" points="655,258 656,258 "/>"##
    ));
    assert!(!super::zero_length_polyline(
        r##"<line x1="1" y1="1" x2="1" y2="1"/>"##
    ));
}
