//! A campaign's figures: box plots of the position IAE per law and error level
//! (`campaign_iae_box.svg`), and the position error against time of each law's worst flight
//! per level (`campaign_worst_traces.svg`).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::{Campaign, Summary};
use crate::report::ReportError;
use crate::report::plots::{Area, DrawError, law_colour, write_svg};
use crate::trace::RunTrace;

const GREY: RGBColor = RGBColor(120, 120, 120);

fn colour(name: &str) -> RGBColor {
    law_colour(name).unwrap_or(GREY)
}

/// Write both figures into the existing folder `dir`; flies each worst flight again with its
/// trace (a flight is a pure function of its index, so it is the same flight).
pub fn write_figures(
    dir: &Path,
    campaign: &Campaign,
    summary: &Summary,
) -> Result<Vec<PathBuf>, ReportError> {
    let box_path = dir.join("campaign_iae_box.svg");
    let panels = summary.levels.len().max(1) as u32;
    write_svg(&box_path, (420 * panels + 60, 520), |root| {
        draw_boxes(root, summary)
    })?;
    let mut worst: Vec<WorstRuns> = Vec::new();
    for level in &summary.levels {
        let mut runs = Vec::new();
        for law in &level.laws {
            let (which, index) = match (law.first_diverged, law.worst_flight) {
                (Some(i), _) => ("first diverged", i),
                (None, Some(i)) => ("largest IAE", i),
                (None, None) => continue,
            };
            let (_, run) = campaign.fly(index, true);
            runs.push((
                law.controller.name().to_string(),
                format!("{} #{index} ({which})", law.controller.name()),
                run.trace,
            ));
        }
        worst.push((level.mass_inertia_level, runs));
    }
    let trace_path = dir.join("campaign_worst_traces.svg");
    write_svg(&trace_path, (1000, 330 * panels + 40), |root| {
        draw_worst(root, &worst)
    })?;
    Ok(vec![box_path, trace_path])
}

fn draw_boxes(root: &Area<'_>, s: &Summary) -> Result<(), DrawError> {
    let root = root.titled(
        "Position IAE (x + y + z) of the flights that did not diverge",
        ("sans-serif", 20),
    )?;
    let panels = root.split_evenly((1, s.levels.len().max(1)));
    for (area, level) in panels.iter().zip(&s.levels) {
        let values: Vec<f64> = level
            .laws
            .iter()
            .filter_map(|l| l.iae_pos)
            .flat_map(|d| [d.min, d.max])
            .filter(|v| *v > 0.0 && v.is_finite())
            .collect();
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(0.0, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo / 1.5, hi * 1.5)
        } else {
            (1e-3, 1.0)
        };
        let n = level.laws.len();
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("mass/inertia ±{:.0} %", level.mass_inertia_level * 100.0),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo..hi).log_scale())?;
        let names: Vec<String> = level
            .laws
            .iter()
            .map(|l| {
                format!(
                    "{} ({:.0}% div.)",
                    l.controller.name(),
                    l.diverged_fraction * 100.0
                )
            })
            .collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc("IAE, m s")
            .draw()?;
        for (j, law) in level.laws.iter().enumerate() {
            let Some(d) = law.iae_pos else { continue };
            let c = colour(law.controller.name());
            let x = j as f64;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.3, d.p25), (x + 0.3, d.p75)],
                c.mix(0.3).filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.3, d.p25), (x + 0.3, d.p75)],
                c.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.3, d.median), (x + 0.3, d.median)],
                c.stroke_width(3),
            )))?;
            for (a, b) in [(d.min, d.p25), (d.p75, d.p95)] {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, a), (x, b)],
                    c.stroke_width(1),
                )))?;
            }
            chart.draw_series(std::iter::once(Cross::new((x, d.max), 5, c)))?;
        }
    }
    Ok(())
}

/// Per level: (level, [(law, label, trace)]).
type WorstRuns = (f64, Vec<(String, String, RunTrace)>);

/// A line: colour, label, (t, error) points.
type Line<'a> = (RGBColor, &'a str, Vec<(f64, f64)>);

fn draw_worst(root: &Area<'_>, levels: &[WorstRuns]) -> Result<(), DrawError> {
    let root = root.titled(
        "Position error |p_ref - p| of each law's worst flight",
        ("sans-serif", 20),
    )?;
    let panels = root.split_evenly((levels.len().max(1), 1));
    for (area, (level, runs)) in panels.iter().zip(levels) {
        let lines: Vec<Line<'_>> = runs
            .iter()
            .map(|(law, label, trace)| {
                let step = (trace.samples.len() / 2000).max(1);
                let pts = trace
                    .samples
                    .iter()
                    .step_by(step)
                    .map(|s| {
                        let e: f64 = (0..3)
                            .map(|i| (s.pos_ref_ned_m[i] - s.pos_ned_m[i]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        (s.t_s, e)
                    })
                    .filter(|(_, e)| e.is_finite())
                    .collect();
                (colour(law), label.as_str(), pts)
            })
            .collect();
        let t_max = lines
            .iter()
            .flat_map(|l| l.2.last().map(|p| p.0))
            .fold(1.0, f64::max);
        let e_max = lines
            .iter()
            .flat_map(|l| l.2.iter().map(|p| p.1))
            .fold(0.01, f64::max)
            .min(20.0);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("mass/inertia ±{:.0} %", level * 100.0),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..e_max * 1.05)?;
        chart
            .configure_mesh()
            .x_desc("t, s")
            .y_desc("error, m")
            .draw()?;
        for (c, label, pts) in lines {
            chart
                .draw_series(LineSeries::new(
                    pts.into_iter().map(|(t, e)| (t, e.min(e_max * 1.05))),
                    c.stroke_width(2),
                ))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}
