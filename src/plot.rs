//! PNG figures: line plots with optional bands (mean ± std), several panels side by side.
//! Rendered with plotters into memory (embedded DejaVu font, so no system font libraries), then
//! encoded with `png` and written atomically.

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::rundir::write_atomic;
use crate::{Error, Result};

pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Lower and upper edge of a shaded band per point.
    pub band: Option<Vec<(f64, f64)>>,
}

pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Twenty colours, matplotlib's ten (`tab10`) then ten more, so that up to twenty lines or
/// frontier methods each get their own: ten runs' training curves with their stateless lines, or
/// the smoothing grid's thirteen arms, two deployment rows and MPC, and four arms of other grids
/// beside them (docs/results/smoothing.md's weight front).
const PALETTE: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(0, 0, 0),
    RGBColor(128, 0, 0),
    RGBColor(0, 128, 128),
    RGBColor(230, 190, 0),
    RGBColor(0, 100, 0),
    RGBColor(255, 0, 255),
    RGBColor(128, 128, 0),
    RGBColor(0, 0, 255),
    RGBColor(255, 140, 140),
];

fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; registration cannot fail for a valid TTF.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = lo.abs().max(1.0) * 0.05;
        return (lo - d, hi + d);
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

/// A tick label short enough that a 1M-step axis stays readable: 250000 → "250k", 1500000 →
/// "1.5M", 0.00125 → "0.00125" (three significant digits below 1), no trailing zeros.
pub fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    let (x, suffix) = if a >= 1e6 {
        (v / 1e6, "M")
    } else if a >= 1e4 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let decimals = if a > 0.0 && a < 1.0 {
        (2 - a.log10().floor() as i32).clamp(0, 12) as usize
    } else {
        3
    };
    let mut s = format!("{x:.decimals$}");
    if s.contains('.') {
        s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if s == "-0" {
        s = "0".into();
    }
    s + suffix
}

/// Whether a figure may be written to `path`, asked before any work: a `.png` file in an
/// existing directory, and where a file is there already, a PNG (a figure drawn before),
/// so a mistyped path never overwrites a run's config, CSV or checkpoint with an image.
pub fn check_png_target(path: &std::path::Path) -> Result<()> {
    let shown = path.display();
    if path.is_dir() {
        return Err(Error::config(format!(
            "{shown} is a directory; give a .png file path"
        )));
    }
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        return Err(Error::config(format!(
            "{shown}: figures are PNG files; give a path ending in .png"
        )));
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        let why = match parent.exists() {
            true => "is a file, not a directory",
            false => "does not exist",
        };
        return Err(Error::config(format!(
            "{shown}: {} {why}; create the directory or give another path",
            parent.display()
        )));
    }
    if path.exists() {
        let mut head = [0u8; 8];
        let is_png = std::fs::File::open(path)
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
            .is_ok()
            && head == *b"\x89PNG\r\n\x1a\n";
        if !is_png {
            return Err(Error::config(format!(
                "{shown} exists and is not a PNG image; a figure would overwrite it: give another path"
            )));
        }
    }
    Ok(())
}

/// Draw `panels` side by side, each `panel_w` × `h` pixels, and write the PNG to `path`.
pub fn save_png(path: &std::path::Path, panels: &[Panel], panel_w: u32, h: u32) -> Result<()> {
    fonts();
    let w = panel_w * panels.len().max(1) as u32;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let perr = |e: String| Error::config(format!("cannot draw {}: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(e.to_string()))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let xr = range(panel.series.iter().flat_map(|s| s.x.iter().copied()));
            let yr = range(panel.series.iter().flat_map(|s| {
                s.y.iter().copied().chain(
                    s.band
                        .iter()
                        .flat_map(|b| b.iter().flat_map(|(l, u)| [*l, *u])),
                )
            }));
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(95)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
                .map_err(|e| perr(e.to_string()))?;
            chart
                .configure_mesh()
                .x_desc(&panel.x_label)
                .y_desc(&panel.y_label)
                .x_labels(8)
                .x_label_formatter(&|v| tick_label(*v))
                .y_label_formatter(&|v| tick_label(*v))
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 16))
                .draw()
                .map_err(|e| perr(e.to_string()))?;
            for (i, s) in panel.series.iter().enumerate() {
                let c = PALETTE[i % PALETTE.len()];
                if let Some(band) = &s.band {
                    let mut poly: Vec<(f64, f64)> =
                        s.x.iter().zip(band).map(|(x, (_, u))| (*x, *u)).collect();
                    poly.extend(s.x.iter().zip(band).rev().map(|(x, (l, _))| (*x, *l)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
                        .map_err(|e| perr(e.to_string()))?;
                }
                let pts: Vec<(f64, f64)> = s.x.iter().copied().zip(s.y.iter().copied()).collect();
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(|e| perr(e.to_string()))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
                if pts.len() <= 40 {
                    chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
                        .map_err(|e| perr(e.to_string()))?;
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| perr(e.to_string()))?;
        }
        root.present().map_err(|e| perr(e.to_string()))?;
    }
    let png_bytes = encode_png(&buf, w, h).map_err(|e| perr(e.to_string()))?;
    write_atomic(path, &png_bytes)
}

/// One marker of a scatter panel: a method's mean with its spread (± std) on both axes.
pub struct Point {
    pub label: String,
    pub x: f64,
    pub y: f64,
    pub x_err: f64,
    pub y_err: f64,
}

/// A scatter panel: markers with error bars, and a polyline through `front` (drawn first,
/// under the markers).
pub struct ScatterPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub points: Vec<Point>,
    pub front: Vec<(f64, f64)>,
    pub front_label: String,
    /// Axis ranges ((x0, x1), (y0, y1)); None: all markers with their bars. Bars reaching past
    /// a given range are cut at its edge.
    pub range: Option<((f64, f64), (f64, f64))>,
}

/// Draw scatter `panels` in a grid two wide, each `panel_w` × `h`, one colour per distinct
/// label across all panels (so a method keeps its colour), and write the PNG to `path`.
pub fn save_scatter_png(
    path: &std::path::Path,
    panels: &[ScatterPanel],
    panel_w: u32,
    h: u32,
) -> Result<()> {
    fonts();
    let cols = panels.len().clamp(1, 2);
    let rows = panels.len().max(1).div_ceil(cols);
    let (w, ht) = (panel_w * cols as u32, h * rows as u32);
    let mut labels: Vec<&str> = Vec::new();
    for p in panels.iter().flat_map(|p| &p.points) {
        if !labels.contains(&p.label.as_str()) {
            labels.push(&p.label);
        }
    }
    let colour = |l: &str| {
        let i = labels.iter().position(|x| *x == l).unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    };
    let mut buf = vec![0u8; (w * ht * 3) as usize];
    let perr = |e: String| Error::config(format!("cannot draw {}: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, ht)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(e.to_string()))?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_scatter_panel(panel, area, &colour).map_err(perr)?;
        }
        root.present().map_err(|e| perr(e.to_string()))?;
    }
    let png_bytes = encode_png(&buf, w, ht).map_err(|e| perr(e.to_string()))?;
    write_atomic(path, &png_bytes)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// One scatter panel into `area`, each point in its label's colour.
fn draw_scatter_panel(
    panel: &ScatterPanel,
    area: &Area,
    colour: &dyn Fn(&str) -> RGBColor,
) -> std::result::Result<(), String> {
    let perr = |e: String| e;
    let xs = panel
        .points
        .iter()
        .flat_map(|p| [p.x - p.x_err, p.x + p.x_err]);
    let ys = panel
        .points
        .iter()
        .flat_map(|p| [p.y - p.y_err, p.y + p.y_err]);
    let (xr, yr) = panel.range.unwrap_or_else(|| (range(xs), range(ys)));
    let clip = |(x, y): (f64, f64)| (x.clamp(xr.0, xr.1), y.clamp(yr.0, yr.1));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(80)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(|e| perr(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_labels(6)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| perr(e.to_string()))?;
    if panel.front.len() > 1 {
        let grey = RGBColor(60, 60, 60);
        chart
            .draw_series(LineSeries::new(panel.front.clone(), grey.stroke_width(2)))
            .map_err(|e| perr(e.to_string()))?
            .label(panel.front_label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2))
            });
    }
    let inside = |p: &&Point| (xr.0..=xr.1).contains(&p.x) && (yr.0..=yr.1).contains(&p.y);
    for p in panel.points.iter().filter(inside) {
        let c = colour(&p.label);
        let bars = [
            vec![clip((p.x - p.x_err, p.y)), clip((p.x + p.x_err, p.y))],
            vec![clip((p.x, p.y - p.y_err)), clip((p.x, p.y + p.y_err))],
        ];
        chart
            .draw_series(
                bars.into_iter()
                    .map(|b| PathElement::new(b, c.stroke_width(1))),
            )
            .map_err(|e| perr(e.to_string()))?;
        chart
            .draw_series(std::iter::once(Circle::new((p.x, p.y), 6, c.filled())))
            .map_err(|e| perr(e.to_string()))?
            .label(p.label.clone())
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(emptiest_corner(&panel.points, xr, yr))
        .draw()
        .map_err(|e| perr(e.to_string()))?;
    Ok(())
}

/// The corner of the chart with the fewest markers near it, for the legend.
fn emptiest_corner(points: &[Point], xr: (f64, f64), yr: (f64, f64)) -> SeriesLabelPosition {
    let (xm, ym) = ((xr.0 + xr.1) / 2.0, (yr.0 + yr.1) / 2.0);
    let count = |right: bool, upper: bool| {
        points
            .iter()
            .filter(|p| (p.x > xm) == right && (p.y > ym) == upper)
            .count()
    };
    [
        (count(true, false), SeriesLabelPosition::LowerRight),
        (count(true, true), SeriesLabelPosition::UpperRight),
        (count(false, false), SeriesLabelPosition::LowerLeft),
        (count(false, true), SeriesLabelPosition::UpperLeft),
    ]
    .into_iter()
    .min_by_key(|(n, _)| *n)
    .map(|(_, pos)| pos)
    .unwrap_or(SeriesLabelPosition::LowerRight)
}

/// Indices of the points no other point beats on both axes (lower x and higher y, one of them
/// strictly): the Pareto front of minimising x while maximising y, ordered by x.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let beats = |q: (f64, f64), p: (f64, f64)| q.0 <= p.0 && q.1 >= p.1 && (q.0 < p.0 || q.1 > p.1);
    let mut front: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .filter(|&i| {
            !points
                .iter()
                .any(|&q| q.0.is_finite() && q.1.is_finite() && beats(q, points[i]))
        })
        .collect();
    front.sort_by(|&a, &b| points[a].0.total_cmp(&points[b].0));
    front
}

/// An 8-bit RGB buffer of `w` × `h` pixels as PNG bytes.
fn encode_png(buf: &[u8], w: u32, h: u32) -> std::result::Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(buf)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::{PALETTE, pareto_front, tick_label};

    /// Every line of a figure of up to twenty gets a colour no other line has.
    #[test]
    fn the_palette_has_twenty_distinct_colours() {
        for (i, a) in PALETTE.iter().enumerate() {
            for b in &PALETTE[i + 1..] {
                assert_ne!((a.0, a.1, a.2), (b.0, b.1, b.2));
            }
        }
    }

    #[test]
    fn pareto_front_keeps_the_undominated_points() {
        // (fluctuation, TAR): b beats d (smoother and better), a and c trade one for the other.
        let pts = [
            (0.10, -2.0),
            (0.05, -3.0),
            (0.20, -1.0),
            (0.12, -3.5),
            (f64::NAN, 0.0),
        ];
        assert_eq!(pareto_front(&pts), vec![1, 0, 2]);
        // A tie on both axes keeps both.
        assert_eq!(pareto_front(&[(0.1, -1.0), (0.1, -1.0)]), vec![0, 1]);
    }

    #[test]
    fn tick_labels_are_short() {
        let cases = [
            (0.0, "0"),
            (-0.0, "0"),
            (250_000.0, "250k"),
            (1_000_000.0, "1M"),
            (1_500_000.0, "1.5M"),
            (12_500.0, "12.5k"),
            (2_500.0, "2500"),
            (-500.0, "-500"),
            (0.25, "0.25"),
            (0.00125, "0.00125"),
            (0.30000000000000004, "0.3"),
            (1.125, "1.125"),
        ];
        for (v, want) in cases {
            assert_eq!(tick_label(v), want, "{v}");
        }
    }
}
