//! SVG versions of the paper's Figures 4–7 (Noordin et al., Drones 2022): states against
//! time, the xy path and the control inputs of each controller, without (Figs. 4, 5) and
//! with (Figs. 6, 7) the §4.2 perturbation.
//!
//! Files written into the output folder, for each perturbation state that has runs:
//!
//! | unperturbed | perturbed | content |
//! |---|---|---|
//! | `fig4a_states.svg` | `fig6a_states.svg` | x, y, altitude, roll, pitch, yaw against time |
//! | `fig4b_xy.svg` | `fig6b_xy.svg` | path in the horizontal plane |
//! | `fig5_inputs_<c>.svg` | `fig7_inputs_<c>.svg` | U1…U4 of controller `<c>` against time |
//!
//! Series are decimated to at most [`MAX_POINTS_PER_SERIES`] points; samples that are not
//! finite are left out (the line is broken there). Each panel's legend goes into the corner
//! where it hides the fewest points, and a reference path flown several times (laps of the
//! circle) is drawn once in the xy figure so that its dashes stay visible.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::ReportError;
use crate::trace::{RunTrace, TraceSample};

/// Largest number of points drawn for one series of one panel.
pub const MAX_POINTS_PER_SERIES: usize = 2000;

/// Size in pixels of the states figures (3 rows × 2 columns of panels).
const STATES_SIZE: (u32, u32) = (1200, 1050);
/// Size in pixels of the xy figures.
const XY_SIZE: (u32, u32) = (820, 860);
/// Size in pixels of the control input figures (4 stacked panels).
const INPUTS_SIZE: (u32, u32) = (1000, 1100);

/// Black, for the reference.
const REFERENCE_COLOUR: RGBColor = RGBColor(0, 0, 0);
/// Colours for controllers other than "sta", "tanh" and "apid", in order of appearance.
const OTHER_COLOURS: [RGBColor; 5] = [
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
pub(crate) type DrawError = DrawingAreaErrorKind<std::io::Error>;

/// Writes the SVG figures for `runs` into the existing folder `dir` and returns the paths of
/// the files written, in the order written.
///
/// `runs` may hold any subset of the six runs (controllers "sta", "tanh", "apid", each with
/// `perturbed` false and true); a figure whose runs are all absent is skipped, and if a
/// controller appears twice with the same `perturbed`, only its first run is drawn. Each
/// controller has a fixed colour (sta blue, tanh green, apid red; other names get further
/// colours). In the states and xy figures the position and yaw reference, taken from the
/// `*_ref` fields of the first run of that perturbation state, is drawn dashed black; the
/// roll and pitch references differ per law (each law's Eq. 12), so each is drawn dashed in
/// its law's colour. Altitude is shown as
/// height up, −z of NED; everything else is in NED and angles are in rad.
///
/// Files written, unperturbed / perturbed: `fig4a_states.svg` / `fig6a_states.svg`,
/// `fig4b_xy.svg` / `fig6b_xy.svg` and, per controller `c`, `fig5_inputs_<c>.svg` /
/// `fig7_inputs_<c>.svg` (characters of `c` other than ASCII letters, digits, `-` and `_`
/// become `_`).
///
/// Errors: [`ReportError::Plot`] if plotters fails on a figure, [`ReportError::Io`] if a
/// file cannot be written (for instance because `dir` does not exist).
pub fn write_figures(dir: &Path, runs: &[RunTrace]) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    for perturbed in [false, true] {
        let group = runs_of(runs, perturbed);
        if group.is_empty() {
            continue;
        }
        let styled: Vec<(&RunTrace, RGBColor)> = with_colours(&group);
        let (states, xy, inputs, state_name) = if perturbed {
            ("fig6a", "fig6b", "fig7", "perturbed")
        } else {
            ("fig4a", "fig4b", "fig5", "unperturbed")
        };
        let inputs_of = |controller: &str| {
            (
                format!("{inputs}_inputs_{}.svg", file_safe(controller)),
                format!(
                    "Control inputs of {controller}, {state_name} (cf. paper {})",
                    fig(inputs)
                ),
            )
        };
        let figures = GroupFigures {
            states: (
                format!("{states}_states.svg"),
                format!(
                    "States against time, {state_name} (cf. paper {})",
                    fig(states)
                ),
            ),
            xy: (
                format!("{xy}_xy.svg"),
                format!("Path in the xy plane, {state_name} (cf. paper {})", fig(xy)),
            ),
            inputs: &inputs_of,
        };
        written.extend(write_group(dir, &styled, &figures)?);
    }
    Ok(written)
}

/// Writes the figures of one SITL mission flight `run` (`mission` is "orbit" or "square")
/// into the existing folder `dir`, numbered as our Figures `path_figure` (the xy path) and
/// `path_figure + 1` (the states against time), and returns the files written: the states,
/// the path, then the control inputs.
///
/// Files: `fig<N+1>_<mission>_states.svg`, `fig<N>_<mission>_path.svg` and
/// `<mission>_inputs.svg`; titles such as "Figure 8: orbit path (SITL)". Errors as
/// [`write_figures`].
pub fn write_mission_figures(
    dir: &Path,
    run: &RunTrace,
    mission: &str,
    path_figure: u32,
) -> Result<Vec<PathBuf>, ReportError> {
    let states_figure = path_figure + 1;
    let styled = with_colours(&[run]);
    let inputs_of = |controller: &str| {
        (
            format!("{mission}_inputs.svg"),
            format!("Control inputs of {controller}, {mission} (SITL)"),
        )
    };
    let figures = GroupFigures {
        states: (
            format!("fig{states_figure}_{mission}_states.svg"),
            format!("Figure {states_figure}: {mission} states against time (SITL)"),
        ),
        xy: (
            format!("fig{path_figure}_{mission}_path.svg"),
            format!("Figure {path_figure}: {mission} path (SITL)"),
        ),
        inputs: &inputs_of,
    };
    write_group(dir, &styled, &figures)
}

/// Writes the figures of one SITL flight `run` that is not one of the paper's (`name`, e.g.
/// "offboard") into the existing folder `dir`: `<name>_states.svg`, `<name>_path.svg` and
/// `<name>_inputs.svg`, in that order. Errors as [`write_figures`].
pub fn write_flight_figures(
    dir: &Path,
    run: &RunTrace,
    name: &str,
) -> Result<Vec<PathBuf>, ReportError> {
    let styled = with_colours(&[run]);
    let inputs_of = |controller: &str| {
        (
            format!("{name}_inputs.svg"),
            format!("Control inputs of {controller}, {name} (SITL)"),
        )
    };
    let figures = GroupFigures {
        states: (
            format!("{name}_states.svg"),
            format!("{name}: states against time (SITL)"),
        ),
        xy: (format!("{name}_path.svg"), format!("{name}: path (SITL)")),
        inputs: &inputs_of,
    };
    write_group(dir, &styled, &figures)
}

/// File names and titles of one group's figures: (file, title) of the states and of the xy
/// path, and of one inputs figure per controller.
struct GroupFigures<'a> {
    states: (String, String),
    xy: (String, String),
    inputs: &'a dyn Fn(&str) -> (String, String),
}

/// Writes the states, xy and per-law inputs figures of `styled` into `dir`, in that order.
fn write_group(
    dir: &Path,
    styled: &[(&RunTrace, RGBColor)],
    figures: &GroupFigures<'_>,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    let (file, title) = &figures.states;
    let path = dir.join(file);
    write_svg(&path, STATES_SIZE, |root| draw_states(root, title, styled))?;
    written.push(path);

    let (file, title) = &figures.xy;
    let path = dir.join(file);
    write_svg(&path, XY_SIZE, |root| draw_xy(root, title, styled))?;
    written.push(path);

    for &(run, colour) in styled {
        let (file, title) = (figures.inputs)(&run.controller);
        let path = dir.join(file);
        write_svg(&path, INPUTS_SIZE, |root| {
            draw_inputs(root, &title, run, colour)
        })?;
        written.push(path);
    }
    Ok(written)
}

/// "fig4a" → "Fig. 4a".
fn fig(stem: &str) -> String {
    format!("Fig. {}", stem.trim_start_matches("fig"))
}

/// The runs with the given `perturbed`, first occurrence of each controller only.
fn runs_of(runs: &[RunTrace], perturbed: bool) -> Vec<&RunTrace> {
    let mut group: Vec<&RunTrace> = Vec::new();
    for run in runs.iter().filter(|r| r.perturbed == perturbed) {
        if !group.iter().any(|g| g.controller == run.controller) {
            group.push(run);
        }
    }
    group
}

/// Pairs each run with its controller's colour.
fn with_colours<'r>(group: &[&'r RunTrace]) -> Vec<(&'r RunTrace, RGBColor)> {
    let mut others = OTHER_COLOURS.iter().cycle();
    group
        .iter()
        .map(|&run| {
            let colour = law_colour(&run.controller)
                .unwrap_or_else(|| others.next().copied().unwrap_or(REFERENCE_COLOUR));
            (run, colour)
        })
        .collect()
}

/// The fixed colour of the paper's three laws: sta blue, tanh green, apid red.
pub(crate) fn law_colour(name: &str) -> Option<RGBColor> {
    match name {
        "sta" => Some(RGBColor(31, 119, 180)),
        "tanh" => Some(RGBColor(44, 160, 44)),
        "apid" => Some(RGBColor(214, 39, 40)),
        _ => None,
    }
}

/// `name` with everything but ASCII letters, digits, `-` and `_` replaced by `_`.
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Renders a figure into memory with `draw`, then writes it to `path`.
pub(crate) fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), DrawError>,
) -> Result<(), ReportError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present())
            .map_err(|e| ReportError::Plot {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    }
    std::fs::write(path, svg).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// One line of a panel: a label for the legend, a style and the finite, decimated points,
/// split where the data had non-finite samples.
struct Line {
    label: String,
    colour: RGBColor,
    dashed: bool,
    segments: Vec<Vec<(f64, f64)>>,
}

impl Line {
    /// A line of `value` against time over `samples`.
    fn over_time(
        label: &str,
        colour: RGBColor,
        dashed: bool,
        samples: &[TraceSample],
        value: impl Fn(&TraceSample) -> f64,
    ) -> Self {
        let points: Vec<(f64, f64)> = samples.iter().map(|s| (s.t_s, value(s))).collect();
        Self {
            label: label.to_owned(),
            colour,
            dashed,
            segments: decimate_min_max(&points, MAX_POINTS_PER_SERIES),
        }
    }

    /// A path of `(x, y)` points over `samples`.
    fn path(
        label: &str,
        colour: RGBColor,
        dashed: bool,
        samples: &[TraceSample],
        point: impl Fn(&TraceSample) -> (f64, f64),
    ) -> Self {
        let points: Vec<(f64, f64)> = samples.iter().map(point).collect();
        Self {
            label: label.to_owned(),
            colour,
            dashed,
            segments: decimate_stride(&points, MAX_POINTS_PER_SERIES),
        }
    }

    fn points(&self) -> impl Iterator<Item = &(f64, f64)> {
        self.segments.iter().flatten()
    }
}

/// One chart: a title, axis descriptions, its ranges and lines.
struct Panel {
    title: String,
    x_desc: String,
    y_desc: String,
    x_range: Range<f64>,
    y_range: Range<f64>,
    lines: Vec<Line>,
}

impl Panel {
    /// A panel of lines against time: tight time range, value range with a margin.
    fn over_time(title: &str, y_desc: &str, lines: Vec<Line>) -> Self {
        let x_range = data_range(lines.iter().flat_map(Line::points).map(|p| p.0), 0.0);
        let y_range = data_range(lines.iter().flat_map(Line::points).map(|p| p.1), 0.05);
        Self {
            title: title.to_owned(),
            x_desc: "time [s]".to_owned(),
            y_desc: y_desc.to_owned(),
            x_range,
            y_range,
            lines,
        }
    }
}

/// Figure 4a / 6a: x, y, altitude (left column) and roll, pitch, yaw (right column).
fn draw_states(
    root: &Area<'_>,
    title: &str,
    runs: &[(&RunTrace, RGBColor)],
) -> Result<(), DrawError> {
    let reference = runs.first().map(|(run, _)| run.samples.as_slice());
    type Pick = fn(&TraceSample) -> f64;
    // Roll and pitch references come from each law's own Eq. 12, so each law's reference is
    // drawn dashed in its colour; the other references are the same for every law.
    let own_reference = |name: &str| name.starts_with("roll") || name.starts_with("pitch");
    let panels: [(&str, &str, Pick, Pick); 6] = [
        (
            "x position (north)",
            "x [m]",
            |s| s.pos_ned_m[0],
            |s| s.pos_ref_ned_m[0],
        ),
        (
            "roll angle φ",
            "roll [rad]",
            |s| s.att_rad[0],
            |s| s.att_ref_rad[0],
        ),
        (
            "y position (east)",
            "y [m]",
            |s| s.pos_ned_m[1],
            |s| s.pos_ref_ned_m[1],
        ),
        (
            "pitch angle θ",
            "pitch [rad]",
            |s| s.att_rad[1],
            |s| s.att_ref_rad[1],
        ),
        (
            "altitude (height up = −z)",
            "altitude [m]",
            |s| -s.pos_ned_m[2],
            |s| -s.pos_ref_ned_m[2],
        ),
        (
            "yaw angle ψ",
            "yaw [rad]",
            |s| s.att_rad[2],
            |s| s.att_ref_rad[2],
        ),
    ];
    let body = root.titled(title, ("sans-serif", 24))?;
    for (area, (name, y_desc, measured, wanted)) in body.split_evenly((3, 2)).iter().zip(panels) {
        let mut lines: Vec<Line> = runs
            .iter()
            .map(|(run, colour)| {
                Line::over_time(&run.controller, *colour, false, &run.samples, measured)
            })
            .collect();
        if own_reference(name) {
            for (run, colour) in runs {
                let label = format!("{} reference", run.controller);
                lines.push(Line::over_time(&label, *colour, true, &run.samples, wanted));
            }
        } else if let Some(samples) = reference {
            lines.push(Line::over_time(
                "reference",
                REFERENCE_COLOUR,
                true,
                samples,
                wanted,
            ));
        }
        draw_panel(area, &Panel::over_time(name, y_desc, lines))?;
    }
    Ok(())
}

/// Figure 4b / 6b: the path in the horizontal plane, both axes with the same span.
fn draw_xy(root: &Area<'_>, title: &str, runs: &[(&RunTrace, RGBColor)]) -> Result<(), DrawError> {
    let mut lines: Vec<Line> = runs
        .iter()
        .map(|(run, colour)| {
            Line::path(&run.controller, *colour, false, &run.samples, |s| {
                (s.pos_ned_m[0], s.pos_ned_m[1])
            })
        })
        .collect();
    if let Some((run, _)) = runs.first() {
        lines.push(Line::path(
            "reference",
            REFERENCE_COLOUR,
            true,
            &run.samples,
            |s| (s.pos_ref_ned_m[0], s.pos_ref_ned_m[1]),
        ));
    }
    let x = data_range(lines.iter().flat_map(Line::points).map(|p| p.0), 0.05);
    let y = data_range(lines.iter().flat_map(Line::points).map(|p| p.1), 0.05);
    let half = ((x.end - x.start) / 2.0).max((y.end - y.start) / 2.0);
    let centred = |r: &Range<f64>| {
        let mid = r.start / 2.0 + r.end / 2.0;
        (mid - half)..(mid + half)
    };
    let (x_range, y_range) = (centred(&x), centred(&y));
    // A reference flown several times would otherwise overlay its dashes out of phase and
    // look solid: draw each stretch of it once.
    if let Some(reference) = lines.last_mut().filter(|_| !runs.is_empty()) {
        reference.segments = drop_retraced(&reference.segments, &x_range, &y_range);
    }
    let panel = Panel {
        title: "xy path (NED, seen from above with x to the right)".to_owned(),
        x_desc: "x (north) [m]".to_owned(),
        y_desc: "y (east) [m]".to_owned(),
        x_range,
        y_range,
        lines,
    };
    let body = root.titled(title, ("sans-serif", 22))?;
    draw_panel(&body, &panel)
}

/// Figure 5 / 7: U1…U4 of one controller, stacked.
fn draw_inputs(
    root: &Area<'_>,
    title: &str,
    run: &RunTrace,
    colour: RGBColor,
) -> Result<(), DrawError> {
    let body = root.titled(title, ("sans-serif", 24))?;
    let names = [
        ("U1, total thrust", "U1 [N]"),
        ("U2, roll input", "U2 [N]"),
        ("U3, pitch input", "U3 [N]"),
        ("U4, yaw torque", "U4 [N·m]"),
    ];
    for (i, (area, (name, y_desc))) in body.split_evenly((4, 1)).iter().zip(names).enumerate() {
        let line = Line::over_time(&run.controller, colour, false, &run.samples, |s| s.u[i]);
        draw_panel(area, &Panel::over_time(name, y_desc, vec![line]))?;
    }
    Ok(())
}

/// Draws one chart with its mesh, lines and legend into `area`.
fn draw_panel(area: &Area<'_>, panel: &Panel) -> Result<(), DrawError> {
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 18))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(42)
        .y_label_area_size(78)
        .build_cartesian_2d(panel.x_range.clone(), panel.y_range.clone())?;
    let x_fmt = |v: &f64| tick_label(*v, &panel.x_range);
    let y_fmt = |v: &f64| tick_label(*v, &panel.y_range);
    chart
        .configure_mesh()
        .x_desc(panel.x_desc.as_str())
        .y_desc(panel.y_desc.as_str())
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()?;

    for line in &panel.lines {
        let style = ShapeStyle {
            color: line.colour.to_rgba(),
            filled: false,
            stroke_width: 2,
        };
        let mut segments = line.segments.iter();
        // The first segment (possibly empty) carries the legend entry.
        let first = segments.next().cloned().unwrap_or_default();
        if line.dashed {
            chart
                .draw_series(DashedLineSeries::new(first, 7, 5, style))?
                .label(line.label.as_str())
                .legend(move |(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 24, y)], 7, 5, style)
                });
            for segment in segments {
                chart.draw_series(DashedLineSeries::new(segment.clone(), 7, 5, style))?;
            }
        } else {
            chart
                .draw_series(LineSeries::new(first, style))?
                .label(line.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            for segment in segments {
                chart.draw_series(LineSeries::new(segment.iter().copied(), style))?;
            }
        }
    }

    let corner = legend_corner(panel, chart.plotting_area().dim_in_pixel());
    chart
        .configure_series_labels()
        .position(corner)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 13))
        .draw()
}

/// The corner of the plotting area (of `plot_px` pixels) where the legend covers the fewest
/// points of the panel's lines; upper right on ties.
fn legend_corner(panel: &Panel, plot_px: (u32, u32)) -> SeriesLabelPosition {
    // Rough legend size in pixels, as plotters lays it out with a 13 px font.
    let longest = panel
        .lines
        .iter()
        .map(|l| l.label.chars().count())
        .max()
        .unwrap_or(0);
    let width_px = 70.0 + 7.0 * longest as f64;
    let height_px = 30.0 + 17.0 * panel.lines.len() as f64;
    let fx = (width_px / f64::from(plot_px.0.max(1))).min(1.0);
    let fy = (height_px / f64::from(plot_px.1.max(1))).min(1.0);
    let (x, y) = (&panel.x_range, &panel.y_range);
    let left = x.start + fx * (x.end - x.start);
    let right = x.end - fx * (x.end - x.start);
    let bottom = y.start + fy * (y.end - y.start);
    let top = y.end - fy * (y.end - y.start);
    // Upper right, upper left, lower right, lower left.
    let mut counts = [0_usize; 4];
    for &(px, py) in panel.lines.iter().flat_map(Line::points) {
        let (is_left, is_right) = (px <= left, px >= right);
        let (is_low, is_high) = (py <= bottom, py >= top);
        counts[0] += usize::from(is_high && is_right);
        counts[1] += usize::from(is_high && is_left);
        counts[2] += usize::from(is_low && is_right);
        counts[3] += usize::from(is_low && is_left);
    }
    let mut best = 0;
    for (i, &count) in counts.iter().enumerate() {
        if count < counts[best] {
            best = i;
        }
    }
    match best {
        0 => SeriesLabelPosition::UpperRight,
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        _ => SeriesLabelPosition::LowerLeft,
    }
}

/// Range of the finite `values`, widened by `margin` times its span on each side. A range
/// of zero (or nearly zero) width is padded to a visible one; no finite value gives −1..1.
fn data_range(values: impl Iterator<Item = f64>, margin: f64) -> Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return -1.0..1.0;
    }
    // Halves first so that huge values cannot overflow.
    let mid = lo / 2.0 + hi / 2.0;
    let mut half = hi / 2.0 - lo / 2.0;
    if half <= 1e-9 * mid.abs().max(1.0) {
        half = (0.1 * mid.abs()).max(0.05);
    } else {
        half *= 1.0 + 2.0 * margin;
    }
    (mid - half)..(mid + half)
}

/// Tick label for `v` on an axis showing `range`: fixed decimals suited to the span, or
/// scientific notation if the axis only holds very large or very small magnitudes.
fn tick_label(v: f64, range: &Range<f64>) -> String {
    let span = range.end - range.start;
    // Ticks computed as tiny float noise around zero are zero.
    let v = if v.abs() <= span.abs() * 1e-9 { 0.0 } else { v };
    if v == 0.0 {
        return "0".to_owned();
    }
    let magnitude = range.start.abs().max(range.end.abs());
    if !(1e-3..1e5).contains(&magnitude) {
        return format!("{v:.2e}");
    }
    let step = span / 6.0;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 8.0) as usize
    } else {
        2
    };
    let text = format!("{v:.decimals$}");
    // Avoid "-0.00" for values that round to zero.
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".to_owned()
    } else {
        text
    }
}

/// Splits `points` at non-finite entries and keeps, of each bucket of consecutive points,
/// the first, last, lowest and highest (second coordinate), in their original order, so
/// that the drawn line keeps its ends, peaks and chattering. At most about `max_points`
/// points are returned.
fn decimate_min_max(points: &[(f64, f64)], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    let buckets = (max_points / 4).max(1);
    let bucket_len = points.len().div_ceil(buckets).max(1);
    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for bucket in points.chunks(bucket_len) {
        // Indices of first, last, min and max of the finite run inside the bucket.
        let mut run: Option<[usize; 4]> = None;
        for (i, p) in bucket.iter().enumerate() {
            if p.0.is_finite() && p.1.is_finite() {
                run = Some(match run {
                    None => [i; 4],
                    Some([first, _, lo, hi]) => [
                        first,
                        i,
                        if p.1 < bucket[lo].1 { i } else { lo },
                        if p.1 > bucket[hi].1 { i } else { hi },
                    ],
                });
            } else {
                push_run(&mut current, bucket, run.take());
                if !current.is_empty() {
                    segments.push(std::mem::take(&mut current));
                }
            }
        }
        push_run(&mut current, bucket, run);
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// Appends the points of `bucket` at the indices of `run`, in index order, each once.
fn push_run(out: &mut Vec<(f64, f64)>, bucket: &[(f64, f64)], run: Option<[usize; 4]>) {
    if let Some(mut indices) = run {
        indices.sort_unstable();
        let mut previous = None;
        for i in indices {
            if previous != Some(i) {
                out.push(bucket[i]);
                previous = Some(i);
            }
        }
    }
}

/// Removes the parts of a path that run over parts drawn earlier, so that a dashed path
/// flown several times (laps of a circle) keeps visible dashes. The plane is cut into cells
/// of 1/200 of each axis range; a point is dropped when its cell or a neighbour was last
/// visited more than a few cells of path length ago.
fn drop_retraced(
    segments: &[Vec<(f64, f64)>],
    x_range: &Range<f64>,
    y_range: &Range<f64>,
) -> Vec<Vec<(f64, f64)>> {
    const CELLS: f64 = 200.0;
    const RECENT_CELLS: f64 = 4.0;
    let cell_x = (x_range.end - x_range.start) / CELLS;
    let cell_y = (y_range.end - y_range.start) / CELLS;
    if !(cell_x > 0.0 && cell_y > 0.0 && cell_x.is_finite() && cell_y.is_finite()) {
        return segments.to_vec();
    }
    let cell_of = |p: (f64, f64)| {
        (
            ((p.0 - x_range.start) / cell_x).floor() as i64,
            ((p.1 - y_range.start) / cell_y).floor() as i64,
        )
    };
    // Path length, in cells, at the last visit of each cell.
    let mut visited: std::collections::HashMap<(i64, i64), f64> = std::collections::HashMap::new();
    let mut length = 0.0;
    let mut previous: Option<(f64, f64)> = None;
    let mut kept: Vec<Vec<(f64, f64)>> = Vec::new();
    for segment in segments {
        let mut current: Vec<(f64, f64)> = Vec::new();
        for &p in segment {
            if let Some(q) = previous {
                length += ((p.0 - q.0) / cell_x).hypot((p.1 - q.1) / cell_y);
            }
            previous = Some(p);
            let (cx, cy) = cell_of(p);
            let retraced = (-1..=1).any(|dx| {
                (-1..=1).any(|dy| {
                    visited
                        .get(&(cx + dx, cy + dy))
                        .is_some_and(|&at| length - at > RECENT_CELLS)
                })
            });
            visited.insert((cx, cy), length);
            if retraced {
                if !current.is_empty() {
                    kept.push(std::mem::take(&mut current));
                }
            } else {
                current.push(p);
            }
        }
        if !current.is_empty() {
            kept.push(current);
        }
    }
    kept
}

/// Splits `points` at non-finite entries and keeps every k-th point, plus the first and
/// last of each segment, so that at most about `max_points` points are returned.
fn decimate_stride(points: &[(f64, f64)], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    let stride = points.len().div_ceil(max_points.max(1)).max(1);
    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut since_kept = 0;
    let mut last_skipped: Option<(f64, f64)> = None;
    for &p in points {
        if p.0.is_finite() && p.1.is_finite() {
            if current.is_empty() || since_kept + 1 >= stride {
                current.push(p);
                since_kept = 0;
                last_skipped = None;
            } else {
                since_kept += 1;
                last_skipped = Some(p);
            }
        } else {
            current.extend(last_skipped.take());
            if !current.is_empty() {
                segments.push(std::mem::take(&mut current));
            }
        }
    }
    current.extend(last_skipped);
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unique_dir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        std::env::temp_dir().join(format!("sitl-plots-{tag}-{}-{nanos}", std::process::id()))
    }

    /// A circle of radius 1 m at 1 m altitude, each controller a little off.
    fn circle_run(controller: &str, perturbed: bool, n: usize) -> RunTrace {
        let offset = match controller {
            "sta" => 0.03,
            "tanh" => -0.02,
            _ => 0.01,
        } + if perturbed { 0.05 } else { 0.0 };
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * 0.05;
                let w = 2.0 * std::f64::consts::PI / 10.0;
                let (s, c) = (w * t).sin_cos();
                TraceSample {
                    t_s: t,
                    pos_ned_m: [(1.0 + offset) * c, (1.0 + offset) * s, -1.0 - offset * s],
                    pos_ref_ned_m: [c, s, -1.0],
                    att_rad: [0.05 * s + offset, -0.05 * c, 0.0],
                    att_ref_rad: [0.05 * s, -0.05 * c, 0.0],
                    u: [0.62 + 0.01 * s, 1e-3 * c, -1e-3 * s, 0.0],
                }
            })
            .collect();
        RunTrace {
            controller: controller.to_owned(),
            perturbed,
            samples,
        }
    }

    fn check_svg(path: &Path, must_contain: &[&str]) -> Result<(), Box<dyn std::error::Error>> {
        let text = std::fs::read_to_string(path)?;
        assert!(!text.is_empty(), "{} is empty", path.display());
        assert!(
            text.starts_with("<svg"),
            "{} does not start with <svg",
            path.display()
        );
        assert!(
            text.trim_end().ends_with("</svg>"),
            "{} is not closed",
            path.display()
        );
        for needle in must_contain {
            assert!(text.contains(needle), "{} lacks {needle:?}", path.display());
        }
        Ok(())
    }

    #[test]
    fn six_runs_give_ten_figures() -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("six");
        std::fs::create_dir_all(&dir)?;
        let runs: Vec<RunTrace> = [false, true]
            .into_iter()
            .flat_map(|p| ["sta", "tanh", "apid"].map(|c| circle_run(c, p, 300)))
            .collect();
        let written = write_figures(&dir, &runs)?;
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .collect();
        let expected = [
            "fig4a_states.svg",
            "fig4b_xy.svg",
            "fig5_inputs_sta.svg",
            "fig5_inputs_tanh.svg",
            "fig5_inputs_apid.svg",
            "fig6a_states.svg",
            "fig6b_xy.svg",
            "fig7_inputs_sta.svg",
            "fig7_inputs_tanh.svg",
            "fig7_inputs_apid.svg",
        ];
        assert_eq!(names, expected);
        for path in &written {
            assert_eq!(path.parent(), Some(dir.as_path()));
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if name.contains("_inputs_") {
                let controller = name
                    .trim_end_matches(".svg")
                    .rsplit('_')
                    .next()
                    .unwrap_or_default();
                check_svg(path, &[controller, "U1 [N]", "U4 [N·m]", "time [s]"])?;
            } else if name.contains("states") {
                check_svg(
                    path,
                    &[
                        "apid",
                        "sta",
                        "tanh",
                        "reference",
                        "altitude [m]",
                        "yaw [rad]",
                    ],
                )?;
            } else {
                check_svg(path, &["apid", "sta", "tanh", "reference", "x (north) [m]"])?;
            }
        }
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn mission_figures_are_numbered_and_titled_as_our_figures_8_to_11()
    -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("mission");
        std::fs::create_dir_all(&dir)?;
        let run = circle_run("apid", false, 50);
        for (mission, path_figure, names) in [
            (
                "orbit",
                8,
                [
                    "fig9_orbit_states.svg",
                    "fig8_orbit_path.svg",
                    "orbit_inputs.svg",
                ],
            ),
            (
                "square",
                10,
                [
                    "fig11_square_states.svg",
                    "fig10_square_path.svg",
                    "square_inputs.svg",
                ],
            ),
        ] {
            let written = write_mission_figures(&dir, &run, mission, path_figure)?;
            let got: Vec<_> = written.iter().filter_map(|p| p.file_name()).collect();
            assert_eq!(got, names);
            let states = format!(
                "Figure {}: {mission} states against time (SITL)",
                path_figure + 1
            );
            let path = format!("Figure {path_figure}: {mission} path (SITL)");
            let inputs = format!("Control inputs of apid, {mission} (SITL)");
            for (file, title) in written.iter().zip([states, path, inputs]) {
                check_svg(file, &[&title])?;
                let text = std::fs::read_to_string(file)?;
                assert!(!text.contains("cf. paper"), "{}", file.display());
            }
        }
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn subset_of_runs_skips_absent_figures() -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("subset");
        std::fs::create_dir_all(&dir)?;
        let written = write_figures(&dir, &[circle_run("apid", true, 50)])?;
        let names: Vec<_> = written.iter().filter_map(|p| p.file_name()).collect();
        assert_eq!(
            names,
            ["fig6a_states.svg", "fig6b_xy.svg", "fig7_inputs_apid.svg"]
        );
        for path in &written {
            check_svg(path, &["apid"])?;
        }
        assert!(write_figures(&dir, &[])?.is_empty());
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn nan_and_constant_series_still_draw() -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("nan");
        std::fs::create_dir_all(&dir)?;
        let mut run = circle_run("apid", false, 200);
        run.samples[10].pos_ned_m[0] = f64::NAN;
        run.samples[11].att_rad[1] = f64::INFINITY;
        run.samples[12].u[0] = f64::NEG_INFINITY;
        run.samples[13].t_s = f64::NAN;
        // Yaw, its reference and U4 are exactly 0 throughout; make altitude constant too.
        for s in &mut run.samples {
            s.pos_ned_m[2] = -1.0;
        }
        let mut all_nan = circle_run("sta", false, 20);
        for s in &mut all_nan.samples {
            s.pos_ned_m = [f64::NAN; 3];
            s.u = [f64::NAN; 4];
        }
        let empty = RunTrace {
            controller: "tanh".to_owned(),
            perturbed: false,
            samples: Vec::new(),
        };
        let written = write_figures(&dir, &[run, all_nan, empty])?;
        assert_eq!(written.len(), 5);
        for path in &written {
            check_svg(path, &[])?;
            let text = std::fs::read_to_string(path)?;
            assert!(
                !text.contains("NaN"),
                "{} has NaN coordinates",
                path.display()
            );
        }
        check_svg(&dir.join("fig4a_states.svg"), &["apid", "sta", "tanh"])?;
        check_svg(&dir.join("fig4b_xy.svg"), &["apid", "sta", "tanh"])?;
        check_svg(&dir.join("fig5_inputs_apid.svg"), &["apid"])?;
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn missing_directory_is_io_error() {
        let dir = unique_dir("missing").join("nope");
        match write_figures(&dir, &[circle_run("sta", false, 10)]) {
            Err(ReportError::Io { path, .. }) => assert_eq!(path, dir.join("fig4a_states.svg")),
            other => panic!("expected ReportError::Io, got {other:?}"),
        }
    }

    #[test]
    fn ranges_are_padded_and_finite() {
        let r = data_range([0.0, 0.0, f64::NAN].into_iter(), 0.05);
        assert!(r.start < 0.0 && r.end > 0.0);
        let r = data_range([1.0; 4].into_iter(), 0.05);
        assert!(r.start < 1.0 && r.end > 1.0);
        assert_eq!(
            data_range([f64::NAN, f64::INFINITY].into_iter(), 0.05),
            -1.0..1.0
        );
        let r = data_range([0.0, 10.0].into_iter(), 0.05);
        assert!((r.start + 0.5).abs() < 1e-12 && (r.end - 10.5).abs() < 1e-12);
        let r = data_range([-f64::MAX, f64::MAX].into_iter(), 0.0);
        assert!(r.start.is_finite() && r.end.is_finite());
        let r = data_range([2.0e-5, 3.0e-5].into_iter(), 0.05);
        assert!(r.start > 1.9e-5 && r.end < 3.1e-5);
    }

    #[test]
    fn decimation_bounds_points_and_keeps_peaks() {
        let points: Vec<(f64, f64)> = (0..12_001)
            .map(|k| {
                (
                    k as f64 * 0.005,
                    if k == 6_000 { 5.0 } else { (k as f64).sin() },
                )
            })
            .collect();
        let segments = decimate_min_max(&points, MAX_POINTS_PER_SERIES);
        let kept: Vec<(f64, f64)> = segments.concat();
        assert_eq!(segments.len(), 1);
        assert!(kept.len() <= MAX_POINTS_PER_SERIES, "{} points", kept.len());
        assert!(kept.contains(&points[6_000]));
        assert!(kept.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(kept.first(), points.first());
        assert_eq!(kept.last(), points.last());

        let stride = decimate_stride(&points, MAX_POINTS_PER_SERIES).concat();
        assert!(
            stride.len() <= MAX_POINTS_PER_SERIES + 1,
            "{} points",
            stride.len()
        );
        assert_eq!(stride.first(), points.first());
        assert_eq!(stride.last(), points.last());

        let mut broken = points.clone();
        broken[100].1 = f64::NAN;
        broken[5_000].0 = f64::INFINITY;
        for segments in [
            decimate_min_max(&broken, MAX_POINTS_PER_SERIES),
            decimate_stride(&broken, MAX_POINTS_PER_SERIES),
        ] {
            assert_eq!(segments.len(), 3);
            assert!(
                segments
                    .iter()
                    .flatten()
                    .all(|p| p.0.is_finite() && p.1.is_finite())
            );
        }
        let short = [(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)];
        assert_eq!(decimate_min_max(&short, 2000), vec![short.to_vec()]);
        assert_eq!(decimate_stride(&short, 2000), vec![short.to_vec()]);
    }

    #[test]
    fn retraced_laps_are_dropped() {
        let lap = |k: usize| {
            let a = k as f64 * 2.0 * std::f64::consts::PI / 500.0;
            (a.cos(), a.sin())
        };
        let three_laps: Vec<(f64, f64)> = (0..1500).map(lap).collect();
        let range = -1.1..1.1;
        let kept = drop_retraced(&[three_laps], &range, &range);
        let n: usize = kept.iter().map(Vec::len).sum();
        assert!((480..=520).contains(&n), "{n} points kept");
        let once: Vec<(f64, f64)> = (0..500).map(lap).collect();
        assert_eq!(
            drop_retraced(std::slice::from_ref(&once), &range, &range),
            vec![once]
        );
        let still = vec![(0.0, 0.0); 50];
        assert_eq!(
            drop_retraced(std::slice::from_ref(&still), &range, &range),
            vec![still]
        );
    }

    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(0.5, &(-1.0..1.0)), "0.5");
        assert_eq!(tick_label(-0.0001, &(-1.0..1.0)), "0");
        assert_eq!(tick_label(-1.69e-21, &(-1e-5..1e-5)), "0");
        assert_eq!(tick_label(10.0, &(0.0..60.0)), "10");
        assert_eq!(tick_label(0.001, &(-0.002..0.002)), "0.0010");
        assert_eq!(tick_label(2.5e-5, &(2e-5..3e-5)), "2.50e-5");
        assert_eq!(tick_label(2.0e5, &(0.0..3e5)), "2.00e5");
    }
}
