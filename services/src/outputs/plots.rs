//! Draws the figures of [`sinscal::calibration::figures`] with plotters: an SVG (for the report and
//! for print) and a PNG (to look at) of each. The font is embedded (DejaVu Sans, see
//! `assets/DejaVuSans.LICENSE`), so a plot looks the same on every machine.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use plotters::coord::combinators::WithKeyPoints;
use plotters::coord::Shift;
use plotters::prelude::*;
use sinscal::calibration::figures::{Figure, Panel, PRESET_COLOR};
use sinscal::output_file::{write_output, OutputFile};

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FONT_FAMILY: &str = "sans-serif";

/// Width of every figure, px.
const WIDTH_PX: u32 = 1200;
/// Height of one panel, px.
const PANEL_HEIGHT_PX: u32 = 230;
/// Title and legend rows above the panels, px.
const HEADER_PX: u32 = 80;
/// The x axis label under the last panel, px.
const FOOTER_PX: u32 = 30;

const TITLE_PT: u32 = 28;
const LABEL_PT: u32 = 20;
const TICK_PT: u32 = 17;

/// Pass and axis colours (colour-blind safe: Okabe-Ito), then black for a preset.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(240, 228, 66),
];

fn color(index: usize) -> RGBColor {
    match index {
        PRESET_COLOR => BLACK,
        i => PALETTE[i % PALETTE.len()],
    }
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; a failure would only lose the text.
        let _ = plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT);
    });
}

/// Size of a figure, px.
fn size(figure: &Figure) -> (u32, u32) {
    (WIDTH_PX, HEADER_PX + FOOTER_PX + PANEL_HEIGHT_PX * figure.panels.len().max(1) as u32)
}

/// The figure as an SVG document.
pub fn svg(figure: &Figure) -> Result<String> {
    register_font();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size(figure)).into_drawing_area();
        draw(&root, figure).with_context(|| format!("cannot draw {}", figure.name))?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    Ok(text)
}

/// (caption, SVG document) of each figure, for the report.
pub type Svgs = Vec<(String, String)>;

/// Draws `target` whole or not at all: `draw` writes the temporary file of an [`OutputFile`]
/// by its path (plotters' backends open the file themselves), which then replaces `target`.
fn render(target: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let file = OutputFile::create(target).with_context(|| format!("cannot write {}", target.display()))?;
    draw(file.temporary_path())?;
    file.commit().with_context(|| format!("cannot write {}", target.display()))
}

/// Writes `DIR/<name>.svg` and `DIR/<name>.png` of every figure; returns the SVG texts
/// (for the report) with the files written.
pub fn write_all(dir: &Path, figures: &[Figure]) -> Result<(Svgs, Vec<PathBuf>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("--plots {}: cannot create the directory", dir.display()))?;
    register_font();
    let mut svgs = Vec::new();
    let mut written = Vec::new();
    for figure in figures {
        let text = svg(figure)?;
        let svg_path = dir.join(format!("{}.svg", figure.name));
        write_output(&svg_path, &text).with_context(|| format!("cannot write {}", svg_path.display()))?;
        let png_path = dir.join(format!("{}.png", figure.name));
        render(&png_path, |path| {
            let root = BitMapBackend::new(path, size(figure)).into_drawing_area();
            draw(&root, figure).with_context(|| format!("cannot draw {}", png_path.display()))?;
            root.present().map_err(|e| anyhow!("cannot write {}: {e}", png_path.display()))
        })?;
        svgs.push((figure.title.clone(), text));
        written.extend([svg_path, png_path]);
    }
    Ok((svgs, written))
}

/// Tick labels that fit the range: fixed decimals for ordinary magnitudes, exponents
/// for tiny or huge ones.
fn tick_format(low: f64, high: f64) -> impl Fn(&f64) -> String {
    let span = (high - low).abs();
    let magnitude = low.abs().max(high.abs());
    move |v: &f64| {
        if magnitude >= 1e5 || (span < 1e-3 && magnitude < 1e-2) || span == 0.0 {
            format!("{v:.1e}")
        } else {
            let decimals = (2.0 - span.log10().floor()).clamp(0.0, 8.0) as usize;
            format!("{v:.decimals$}")
        }
    }
}

/// The x range of every panel, and each panel's y range.
fn ranges(figure: &Figure) -> ((f64, f64), Vec<(f64, f64)>) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let y = figure
        .panels
        .iter()
        .map(|panel| {
            let mut y = (f64::INFINITY, f64::NEG_INFINITY);
            let points = panel.lines.iter().flat_map(|l| l.points.iter()).chain(panel.bands.iter().flat_map(|b| b.lower.iter().chain(b.upper.iter())));
            for &(px, py) in points {
                if px.is_finite() {
                    x = (x.0.min(px), x.1.max(px));
                }
                if py.is_finite() {
                    y = (y.0.min(py), y.1.max(py));
                }
            }
            let y = panel.y_range.unwrap_or(y);
            if !(y.0.is_finite() && y.1.is_finite()) {
                return (-1.0, 1.0);
            }
            let pad = ((y.1 - y.0) * 0.05).max(1e-9 * y.0.abs().max(y.1.abs())).max(1e-300);
            match panel.y_range {
                Some(_) => y,
                None => (y.0 - pad, y.1 + pad),
            }
        })
        .collect();
    if !(x.0.is_finite() && x.1.is_finite() && x.1 > x.0) {
        x = (0.0, 1.0);
    }
    (x, y)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(fail)?;
    let (width, height) = root.dim_in_pixel();
    let (header, rest) = root.split_vertically(HEADER_PX);
    let (body, footer) = rest.split_vertically(height - HEADER_PX - FOOTER_PX);
    header.draw(&Text::new(figure.title.clone(), (20, 8), (FONT_FAMILY, TITLE_PT).into_font())).map_err(fail)?;
    draw_legend(&header, figure.panels.first()).map_err(fail)?;
    let x_label_style = TextStyle::from((FONT_FAMILY, LABEL_PT).into_font())
        .pos(plotters::style::text_anchor::Pos::new(plotters::style::text_anchor::HPos::Center, plotters::style::text_anchor::VPos::Top));
    footer.draw(&Text::new(figure.x_label.clone(), (width as i32 / 2, 2), x_label_style)).map_err(fail)?;
    let ((x0, x1), y_ranges) = ranges(figure);
    let areas = body.split_evenly((figure.panels.len().max(1), 1));
    for ((area, panel), &(y0, y1)) in areas.iter().zip(&figure.panels).zip(&y_ranges) {
        let mut chart = ChartBuilder::on(area)
            .margin_left(10)
            .margin_right(30)
            .margin_top(8)
            .margin_bottom(4)
            .x_label_area_size(28)
            .y_label_area_size(120)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(fail)?;
        let y_format = tick_format(y0, y1);
        let x_format = tick_format(x0, x1);
        chart
            .configure_mesh()
            .y_desc(panel.y_label.clone())
            .label_style((FONT_FAMILY, TICK_PT))
            .axis_desc_style((FONT_FAMILY, LABEL_PT))
            .y_label_formatter(&y_format)
            .x_label_formatter(&x_format)
            .x_labels(10)
            .y_labels(5)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(210, 210, 210))
            .draw()
            .map_err(fail)?;
        let clamp = |points: &[(f64, f64)]| -> Vec<(f64, f64)> {
            points.iter().map(|&(x, y)| (x.clamp(x0, x1), y.clamp(y0, y1))).filter(|(x, y)| x.is_finite() && y.is_finite()).collect()
        };
        for band in &panel.bands {
            let mut outline = clamp(&band.upper);
            outline.extend(clamp(&band.lower).into_iter().rev());
            chart.draw_series(std::iter::once(Polygon::new(outline, color(band.color).mix(0.18).filled()))).map_err(fail)?;
        }
        for line in &panel.lines {
            // Summarised series zigzag between each bucket's minimum and maximum: a thick
            // polyline would draw a miter spike at every reversal (the bitmap backend has no
            // miter limit), so those are one pixel wide.
            let style = color(line.color).stroke_width(if line.points.len() > 2 { 1 } else { 2 });
            let points = clamp(&line.points);
            if line.dashed {
                chart.draw_series(DashedLineSeries::new(points, 10, 6, style)).map_err(fail)?;
            } else {
                chart.draw_series(LineSeries::new(points, style)).map_err(fail)?;
            }
        }
        for (x, label) in &figure.markers {
            chart.draw_series(LineSeries::new([(*x, y0), (*x, y1)], BLACK.mix(0.5).stroke_width(1))).map_err(fail)?;
            let at = chart.backend_coord(&(*x, y1));
            area.draw(&Text::new(label.clone(), (at.0 + 8 - area.get_base_pixel().0, at.1 + 4 - area.get_base_pixel().1), (FONT_FAMILY, TICK_PT).into_font()))
                .map_err(fail)?;
        }
    }
    Ok(())
}

/// One legend row under the title: the first panel's bands and lines (every panel of a
/// figure has the same series).
fn draw_legend<DB: DrawingBackend>(header: &DrawingArea<DB, Shift>, panel: Option<&Panel>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // A panel of one line names it on its y axis: no legend.
    let Some(panel) = panel.filter(|p| p.lines.len() > 1) else { return Ok(()) };
    let mut x = 20;
    let y = 50;
    let font = (FONT_FAMILY, TICK_PT).into_font();
    for line in &panel.lines {
        let style = color(line.color).stroke_width(2);
        // A band of the line's colour is drawn behind its legend entry.
        if panel.bands.iter().any(|b| b.color == line.color) {
            header.draw(&Rectangle::new([(x, y - 7), (x + 30, y + 7)], color(line.color).mix(0.18).filled()))?;
        }
        if line.dashed {
            header.draw(&PathElement::new([(x, y), (x + 10, y)], style))?;
            header.draw(&PathElement::new([(x + 18, y), (x + 30, y)], style))?;
        } else {
            header.draw(&PathElement::new([(x, y), (x + 30, y)], style))?;
        }
        x += 36;
        header.draw(&Text::new(line.label.clone(), (x, y - 8), font.clone()))?;
        x += header.estimate_text_size(&line.label, &TextStyle::from(font.clone()))?.0 as i32 + 24;
    }
    Ok(())
}

/// Height of an Allan deviation figure, px.
const ALLAN_HEIGHT_PX: u32 = 700;

/// Writes `DIR/allan_gyros.{svg,png}` and `DIR/allan_accels.{svg,png}`: each axis's
/// overlapping Allan deviation on log-log axes, in deg/h and ug, its floor (the bias
/// instability's point) marked; returns the files written.
pub fn write_allan(dir: &Path, sensors: &[sinscal::calibration::allan::SensorNoise]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("--plot {}: cannot create the directory", dir.display()))?;
    register_font();
    let mut written = Vec::new();
    for (name, title, unit, group) in [
        ("allan_gyros", "Gyros: overlapping Allan deviation", "deg/h", &sensors[..3]),
        ("allan_accels", "Accelerometers: overlapping Allan deviation", "ug", &sensors[3..]),
    ] {
        let scale = crate::outputs::noise_units::units(group[0].sensor).rate.0;
        let svg_path = dir.join(format!("{name}.svg"));
        render(&svg_path, |path| {
            let root = SVGBackend::new(path, (WIDTH_PX, ALLAN_HEIGHT_PX)).into_drawing_area();
            draw_allan(&root, title, unit, scale, group).with_context(|| format!("cannot draw {}", svg_path.display()))?;
            root.present().map_err(|e| anyhow!("cannot write {}: {e}", svg_path.display()))
        })?;
        let png_path = dir.join(format!("{name}.png"));
        render(&png_path, |path| {
            let root = BitMapBackend::new(path, (WIDTH_PX, ALLAN_HEIGHT_PX)).into_drawing_area();
            draw_allan(&root, title, unit, scale, group).with_context(|| format!("cannot draw {}", png_path.display()))?;
            root.present().map_err(|e| anyhow!("cannot write {}: {e}", png_path.display()))
        })?;
        written.extend([svg_path, png_path]);
    }
    Ok(written)
}

/// A log axis's tick: plain digits (3 significant) within 1e-3..1e5, else an exponent.
fn log_tick(v: &f64) -> String {
    let magnitude = v.abs();
    if (1e-3..1e5).contains(&magnitude) {
        let decimals = (2.0 - magnitude.log10().floor()).max(0.0) as usize;
        let text = format!("{v:.decimals$}");
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    } else {
        format!("{v:.0e}")
    }
}

/// Decades a log axis may span and still be ticked at 1, 2 and 5 of each.
const FINE_TICK_DECADES: f64 = 4.0;

/// A log axis over `low..high` ticked at 1, 2 and 5 times each power of ten within it (only
/// the powers of ten over more than [`FINE_TICK_DECADES`]): an axis within one decade still
/// gets ticks, where plotters' own log axis ticks only the powers of ten.
fn log_axis(low: f64, high: f64) -> WithKeyPoints<LogCoord<f64>> {
    let decades = (high / low).log10();
    let mantissas: &[f64] = if decades > FINE_TICK_DECADES { &[1.0] } else { &[1.0, 2.0, 5.0] };
    let (first, last) = (low.log10().floor() as i32, high.log10().ceil() as i32);
    let ticks = (first..=last).flat_map(|power| mantissas.iter().map(move |m| m * 10f64.powi(power))).filter(|v| (low..=high).contains(v)).collect();
    (low..high).log_scale().with_key_points(ticks)
}

fn draw_allan<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, unit: &str, scale: f64, group: &[sinscal::calibration::allan::SensorNoise]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(fail)?;
    let points = group.iter().flat_map(|s| s.curve.iter()).filter(|p| p.adev > 0.0);
    let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    for p in points {
        x = (x.0.min(p.tau_s), x.1.max(p.tau_s));
        y = (y.0.min(p.adev * scale), y.1.max(p.adev * scale));
    }
    if !(x.0 < x.1 && y.0 < y.1) {
        anyhow::bail!("an empty or flat Allan deviation curve");
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT_FAMILY, TITLE_PT))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(log_axis(x.0 / 1.2, x.1 * 1.2), log_axis(y.0 / 1.5, y.1 * 1.5))
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc("averaging time tau, s")
        .y_desc(format!("Allan deviation, {unit}"))
        .label_style((FONT_FAMILY, TICK_PT))
        .axis_desc_style((FONT_FAMILY, LABEL_PT))
        .x_label_formatter(&log_tick)
        .y_label_formatter(&log_tick)
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()
        .map_err(fail)?;
    for (index, s) in group.iter().enumerate() {
        let style = color(index).stroke_width(2);
        let line = s.curve.iter().filter(|p| p.adev > 0.0).map(|p| (p.tau_s, p.adev * scale));
        // The marker is the curve's floor (its minimum); the legend gives the bias instability
        // read from it, the same number and word as `sinscal noise`'s table.
        let floor = (s.terms.floor_tau_s, s.terms.bias_instability * sinscal::calibration::allan::FLICKER_FLOOR_FACTOR * scale);
        let at = if s.terms.floor_reached { format!("{:.0} s", floor.0) } else { format!(">{:.0} s", floor.0) };
        let label = format!("{} (bias instability {:.4} {unit} at tau {at})", s.sensor, s.terms.bias_instability * scale);
        chart.draw_series(LineSeries::new(line, style)).map_err(fail)?.label(label).legend(move |(x, y)| PathElement::new([(x, y), (x + 30, y)], style));
        chart.draw_series(std::iter::once(Circle::new(floor, 7, color(index).stroke_width(2)))).map_err(fail)?;
    }
    chart
        .configure_series_labels()
        .label_font((FONT_FAMILY, TICK_PT))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(fail)?;
    Ok(())
}
