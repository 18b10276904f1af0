//! Figures as SVG, written by hand: backbones in orthogonal projections with equal axis
//! scales, millimetre axes, a legend. SVG text is drawn by the viewer, so no font has to be
//! installed where phshape runs.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::fmt::Write;

/// One polyline of a figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Points, mm.
    pub points: Vec<Vector3<f64>>,
    /// SVG color.
    pub color: &'static str,
    /// Stroke width, px.
    pub width: f64,
    /// Stroke opacity.
    pub opacity: f64,
    /// Dashed stroke.
    pub dashed: bool,
    /// Draw a dot at every point (knots).
    pub markers: bool,
    /// Draw the points as separate segments `(p0, p1), (p2, p3), ...` (tangent arrows).
    pub segments: bool,
    /// Legend entry.
    pub label: Option<String>,
    /// Position covariance of each point, mm^2, for a shaded 1-sigma band around the line
    /// (empty: no band).
    pub band: Vec<Matrix3<f64>>,
}

impl Series {
    /// A solid line.
    pub fn line(points: Vec<Vector3<f64>>, color: &'static str, width: f64) -> Self {
        Self {
            points,
            color,
            width,
            opacity: 1.0,
            dashed: false,
            markers: false,
            segments: false,
            label: None,
            band: Vec::new(),
        }
    }

    /// With a legend entry.
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
}

/// A figure: one panel (x-y) for planar data, two (x-y and x-z) for spatial data.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Title above the panels.
    pub title: String,
    /// The curves, drawn in order.
    pub series: Vec<Series>,
    /// Whether to add the x-z projection.
    pub spatial: bool,
}

const PANEL_W: f64 = 520.0;
const PANEL_H: f64 = 400.0;
const MARGIN_L: f64 = 70.0;
const MARGIN_B: f64 = 50.0;
const MARGIN_T: f64 = 50.0;
const MARGIN_R: f64 = 20.0;

/// The outline of a series' 1-sigma band in the projection on `axes`: each point moved by
/// `+-sqrt(n^T C n) n`, with `n` the unit normal of the projected line and `C` the point's
/// projected covariance, one side forward and the other back.
fn band_outline(series: &Series, axes: (usize, usize)) -> Option<Vec<(f64, f64)>> {
    let count = series.points.len();
    if series.band.len() != count || count < 2 {
        return None;
    }
    let pick = |p: &Vector3<f64>| Vector2::new(p[axes.0], p[axes.1]);
    let mut upper = Vec::with_capacity(count);
    let mut lower = Vec::with_capacity(count);
    for (i, (p, c)) in series.points.iter().zip(&series.band).enumerate() {
        let (before, after) = (
            &series.points[i.saturating_sub(1)],
            &series.points[(i + 1).min(count - 1)],
        );
        let direction = pick(after) - pick(before);
        let normal = Vector2::new(-direction.y, direction.x).try_normalize(1e-12)?;
        let projected = Matrix2::new(
            c[(axes.0, axes.0)],
            c[(axes.0, axes.1)],
            c[(axes.1, axes.0)],
            c[(axes.1, axes.1)],
        );
        let sigma = normal.dot(&(projected * normal)).max(0.0).sqrt();
        let (a, b) = (pick(p) + sigma * normal, pick(p) - sigma * normal);
        upper.push((a.x, a.y));
        lower.push((b.x, b.y));
    }
    upper.extend(lower.into_iter().rev());
    Some(upper)
}

/// A "nice" tick step (1, 2 or 5 times a power of ten) for a range.
fn tick_step(range: f64) -> f64 {
    let raw = (range / 6.0).max(1e-9);
    let power = 10f64.powf(raw.log10().floor());
    let mantissa = raw / power;
    power
        * if mantissa <= 1.0 {
            1.0
        } else if mantissa <= 2.0 {
            2.0
        } else if mantissa <= 5.0 {
            5.0
        } else {
            10.0
        }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn panel(out: &mut String, figure: &Figure, x0: f64, axes: (usize, usize), names: (&str, &str)) {
    let pick = |p: &Vector3<f64>| (p[axes.0], p[axes.1]);
    let points = figure.series.iter().flat_map(|s| s.points.iter().map(pick));
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        min_x = min_x.min(x);
        max_x = max_x.max(x);
        min_y = min_y.min(y);
        max_y = max_y.max(y);
    }
    if !min_x.is_finite() {
        (min_x, max_x, min_y, max_y) = (0.0, 1.0, 0.0, 1.0);
    }
    // Equal scales on both axes, 6 % padding.
    let span = (max_x - min_x).max(max_y - min_y).max(1.0) * 1.06;
    let (cx, cy) = (0.5 * (min_x + max_x), 0.5 * (min_y + max_y));
    let (plot_w, plot_h) = (PANEL_W - MARGIN_L - MARGIN_R, PANEL_H - MARGIN_T - MARGIN_B);
    let scale = (plot_w / span).min(plot_h / span);
    let (half_w, half_h) = (0.5 * plot_w / scale, 0.5 * plot_h / scale);
    let (lo_x, hi_x, lo_y, hi_y) = (cx - half_w, cx + half_w, cy - half_h, cy + half_h);
    let to_px = |x: f64, y: f64| {
        (
            x0 + MARGIN_L + (x - lo_x) * scale,
            MARGIN_T + (hi_y - y) * scale,
        )
    };
    let left = x0 + MARGIN_L;
    let _ = write!(
        out,
        r##"<rect x="{left:.1}" y="{MARGIN_T:.1}" width="{plot_w:.1}" height="{plot_h:.1}" fill="white" stroke="#444"/>"##
    );
    let step = tick_step(hi_x - lo_x);
    let mut tick = (lo_x / step).ceil() * step;
    while tick <= hi_x {
        let (px, _) = to_px(tick, lo_y);
        let _ = write!(
            out,
            r##"<line x1="{px:.1}" y1="{MARGIN_T:.1}" x2="{px:.1}" y2="{:.1}" stroke="#e4e4e4"/><text x="{px:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"##,
            MARGIN_T + plot_h,
            MARGIN_T + plot_h + 16.0,
            tick.round() + 0.0
        );
        tick += step;
    }
    let mut tick = (lo_y / step).ceil() * step;
    while tick <= hi_y {
        let (_, py) = to_px(lo_x, tick);
        let _ = write!(
            out,
            r##"<line x1="{left:.1}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" font-size="12" text-anchor="end">{}</text>"##,
            left + plot_w,
            left - 6.0,
            py + 4.0,
            tick.round() + 0.0
        );
        tick += step;
    }
    let _ = write!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle">{} (mm)</text><text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle" transform="rotate(-90 {:.1} {:.1})">{} (mm)</text>"##,
        left + 0.5 * plot_w,
        PANEL_H - 12.0,
        names.0,
        x0 + 18.0,
        MARGIN_T + 0.5 * plot_h,
        x0 + 18.0,
        MARGIN_T + 0.5 * plot_h,
        names.1
    );
    for s in &figure.series {
        if s.points.is_empty() {
            continue;
        }
        if let Some(outline) = band_outline(s, axes) {
            let outline: Vec<String> = outline
                .iter()
                .map(|&(x, y)| {
                    let (px, py) = to_px(x, y);
                    format!("{px:.2},{py:.2}")
                })
                .collect();
            let _ = write!(
                out,
                r#"<polygon points="{}" fill="{}" fill-opacity="0.22" stroke="none"/>"#,
                outline.join(" "),
                s.color
            );
        }
        let path: Vec<String> = s
            .points
            .iter()
            .map(|p| {
                let (x, y) = pick(p);
                let (px, py) = to_px(x, y);
                format!("{px:.2},{py:.2}")
            })
            .collect();
        let dash = if s.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        if s.markers {
            for p in &s.points {
                let (x, y) = pick(p);
                let (px, py) = to_px(x, y);
                let _ = write!(
                    out,
                    r#"<circle cx="{px:.2}" cy="{py:.2}" r="3.5" fill="{}" fill-opacity="{}"/>"#,
                    s.color, s.opacity
                );
            }
        } else {
            let _ = write!(
                out,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="{}" stroke-opacity="{}"{dash}/>"#,
                path.join(" "),
                s.color,
                s.width,
                s.opacity
            );
        }
    }
}

/// The figure as an SVG document.
pub fn render_svg(figure: &Figure) -> String {
    let panels = if figure.spatial { 2 } else { 1 };
    // Wide enough for the title (about 7.5 px per character at 14 px).
    let width = (PANEL_W * panels as f64).max(7.5 * figure.title.chars().count() as f64 + 40.0);
    let height =
        PANEL_H + 24.0 * figure.series.iter().filter(|s| s.label.is_some()).count() as f64 + 10.0;
    let mut out = String::new();
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{:.1}" y="26" font-size="14" text-anchor="middle">{}</text>"#,
        width / 2.0,
        escape(&figure.title)
    );
    panel(&mut out, figure, 0.0, (0, 1), ("x", "y"));
    if figure.spatial {
        panel(&mut out, figure, PANEL_W, (0, 2), ("x", "z"));
    }
    let mut y = PANEL_H + 14.0;
    for s in figure.series.iter().filter(|s| s.label.is_some()) {
        let dash = if s.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        if s.markers {
            let _ = write!(
                out,
                r#"<circle cx="{:.1}" cy="{y:.1}" r="3.5" fill="{}"/><text x="{:.1}" y="{:.1}" font-size="13">{}</text>"#,
                MARGIN_L + 15.0,
                s.color,
                MARGIN_L + 38.0,
                y + 4.0,
                escape(s.label.as_deref().unwrap_or_default())
            );
            y += 24.0;
            continue;
        }
        let _ = write!(
            out,
            r#"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{}" stroke-width="{}" stroke-opacity="{}"{dash}/><text x="{:.1}" y="{:.1}" font-size="13">{}</text>"#,
            MARGIN_L,
            MARGIN_L + 30.0,
            s.color,
            s.width.max(2.0),
            s.opacity.max(0.6),
            MARGIN_L + 38.0,
            y + 4.0,
            escape(s.label.as_deref().unwrap_or_default())
        );
        y += 24.0;
    }
    out.push_str("</svg>\n");
    out
}

/// Several figures in rows of at most `columns`, each at its own size, as one SVG document.
pub fn render_grid(figures: &[Figure], columns: usize) -> String {
    let columns = columns.max(1);
    let rendered: Vec<String> = figures.iter().map(render_svg).collect();
    let size = |svg: &str, key: &str| -> f64 {
        let start = svg
            .find(&format!("{key}=\""))
            .map(|i| i + key.len() + 2)
            .unwrap_or(0);
        svg[start..]
            .split('"')
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0)
    };
    let mut placed = Vec::with_capacity(rendered.len());
    let (mut width, mut height) = (0.0f64, 0.0f64);
    for row in rendered.chunks(columns) {
        let mut x = 0.0;
        let row_height = row
            .iter()
            .map(|svg| size(svg, "height"))
            .fold(0.0, f64::max);
        for svg in row {
            placed.push(svg.trim_end().replacen(
                "<svg ",
                &format!(r#"<svg x="{x:.0}" y="{height:.0}" "#),
                1,
            ));
            x += size(svg, "width");
        }
        width = width.max(x);
        height += row_height;
    }
    let mut out = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>"#
    );
    for svg in placed {
        out.push_str(&svg);
    }
    out.push_str("</svg>\n");
    out
}

/// The DejaVu Sans font (Bitstream Vera license, `assets/fonts/DejaVu-LICENSE.txt`), built in so
/// that PNG figures have the same text on every machine.
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Rasterizes an SVG document of [`render_svg`] to PNG bytes.
pub fn render_png(svg: &str) -> anyhow::Result<Vec<u8>> {
    let mut options = resvg::usvg::Options::default();
    {
        let fonts = std::sync::Arc::make_mut(&mut options.fontdb);
        fonts.load_font_data(FONT.to_vec());
        fonts.set_sans_serif_family("DejaVu Sans");
    }
    options.font_family = "DejaVu Sans".into();
    let tree = resvg::usvg::Tree::from_str(svg, &options)?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| anyhow::anyhow!("empty figure"))?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap.encode_png()?)
}

/// Writes `svg` to `path` as SVG or PNG, by the path's extension.
pub fn write_figure(path: &std::path::Path, svg: &str) -> anyhow::Result<()> {
    use anyhow::Context;
    let bytes = match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("svg") => svg.as_bytes().to_vec(),
        Some("png") => render_png(svg)?,
        _ => anyhow::bail!("{}: a figure must end in .svg or .png", path.display()),
    };
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_band_lies_one_sigma_normal_to_the_line() {
        // A line along x in the x-y panel; covariance 4 mm^2 along y, 100 along x (which a
        // band normal to the line must ignore) and a large z that the x-y panel does not see.
        let points: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        let c = Matrix3::from_diagonal(&Vector3::new(100.0, 4.0, 900.0));
        let series = Series {
            band: vec![c; 5],
            ..Series::line(points, "red", 1.0)
        };
        let outline = band_outline(&series, (0, 1)).unwrap();
        assert_eq!(outline.len(), 10);
        for (i, &(x, y)) in outline.iter().enumerate() {
            let expected_x = if i < 5 { i } else { 9 - i } as f64;
            assert!((x - expected_x).abs() < 1e-12);
            assert!((y.abs() - 2.0).abs() < 1e-12, "{y}");
        }
        assert!(render_svg(&Figure {
            title: String::new(),
            series: vec![series.clone()],
            spatial: false
        })
        .contains("<polygon"));
        // In the x-z panel the normal is z: sigma 30.
        let outline = band_outline(&series, (0, 2)).unwrap();
        assert!((outline[0].1.abs() - 30.0).abs() < 1e-12);
        // Without one covariance per point there is no band.
        let bare = Series {
            band: vec![c; 4],
            ..series
        };
        assert!(band_outline(&bare, (0, 1)).is_none());
    }

    #[test]
    fn renders_panels_series_and_legend() {
        let curve: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(i as f64 * 50.0, (i * i) as f64, i as f64))
            .collect();
        let figure = Figure {
            title: "a <test>".into(),
            series: vec![
                Series::line(curve.clone(), "black", 2.0).labelled("truth"),
                Series {
                    markers: true,
                    ..Series::line(curve, "red", 1.0)
                },
            ],
            spatial: true,
        };
        let svg = render_svg(&figure);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert!(svg.contains("a &lt;test&gt;"));
        assert_eq!(
            svg.matches("<polyline").count(),
            2,
            "one curve in each of two panels"
        );
        assert_eq!(svg.matches("<circle").count(), 20);
        assert!(svg.contains("x (mm)") && svg.contains("z (mm)") && svg.contains(">truth<"));
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn png_figures_have_pixels_and_text() {
        let curve: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(i as f64 * 50.0, (i * i) as f64, 0.0))
            .collect();
        let figure = Figure {
            title: "PNG".into(),
            series: vec![Series::line(curve, "black", 2.0).labelled("truth")],
            spatial: false,
        };
        let png = render_png(&render_svg(&figure)).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(png.len() > 5_000, "{} bytes", png.len());
        let grid = render_grid(&[figure.clone(), figure], 2);
        assert!(render_png(&grid).unwrap().len() > 5_000);
    }

    #[test]
    fn tick_steps_are_nice() {
        assert_eq!(tick_step(525.0), 100.0);
        assert_eq!(tick_step(60.0), 10.0);
        assert_eq!(tick_step(9.0), 2.0);
    }
}
