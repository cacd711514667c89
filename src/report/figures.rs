//! The report's figures, as PNG and SVG: performance profiles with bootstrap bands, the aggregate
//! IQM with its interval per method, and learning curves per task (one line per method, mean
//! over seeds with the min–max band).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Found, Report};
use crate::render::plot::{
    plot_runs_styled, read_run, series_colour as colour, write_png_and_svg, CurveStyle, RunCurves,
};
use crate::render::FigureError;

fn profile_panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &Report,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "Performance profile over {} (band: 95% bootstrap CI)",
                r.common_tasks.join(", ")
            ),
            ("sans-serif", 16),
        )
        .margin(12)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..100f64, 0f64..1.02f64)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("score τ")
        .y_desc("fraction of runs with score > τ")
        .light_line_style(TRANSPARENT)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(e)?;
    for (i, (m, points)) in r.profiles.iter().enumerate() {
        let c = colour(i);
        let mut outline: Vec<(f64, f64)> = points.iter().map(|(t, iv)| (*t, iv.high)).collect();
        outline.extend(points.iter().rev().map(|(t, iv)| (*t, iv.low)));
        chart
            .draw_series(std::iter::once(Polygon::new(outline, c.mix(0.18).filled())))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|(t, iv)| (*t, iv.point)),
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(m.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    Ok(())
}

fn aggregate_panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &Report,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let n = r.aggregate.len();
    let mut chart = ChartBuilder::on(root)
        .caption(
            "IQM score across tasks (95% stratified-bootstrap CI)",
            ("sans-serif", 16),
        )
        .margin(12)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(160)
        .build_cartesian_2d(0f64..100f64, -0.5f64..(n as f64 - 0.5))
        .map_err(e)?;
    let names: Vec<String> = r.aggregate.iter().map(|(m, _, _)| m.clone()).collect();
    // Method i sits at y = n − 1 − i, so the first method is on top.
    let name_at = |v: &f64| {
        let i = n as f64 - 1.0 - v;
        if (i - i.round()).abs() < 1e-6 && i >= 0.0 {
            names.get(i.round() as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_desc("IQM score")
        .light_line_style(TRANSPARENT)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&name_at)
        .y_labels(2 * n + 1)
        .disable_y_mesh()
        .draw()
        .map_err(e)?;
    for (i, (_, iv, _)) in r.aggregate.iter().enumerate() {
        let c = colour(i);
        let y = (n - 1 - i) as f64;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(iv.low, y - 0.3), (iv.high.max(iv.low + 0.3), y + 0.3)],
                c.mix(0.45).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(iv.point, y - 0.3), (iv.point, y + 0.3)],
                BLACK.stroke_width(2),
            )))
            .map_err(e)?;
    }
    Ok(())
}

const SUBTASKS: &str = "eval/mean_subtasks";

/// The metric a task's learning curves plot, the one its scores count: the subtasks completed
/// where the runs log them (Kitchen, where whole-task success stays 0 until a policy finishes all
/// four), else the success rate.
fn curve_metric(curves: &[RunCurves]) -> String {
    let logs_subtasks = curves.iter().any(|c| c.series.contains_key(SUBTASKS));
    if logs_subtasks {
        SUBTASKS
    } else {
        "eval/success_rate"
    }
    .to_string()
}

/// Writes every figure of the report into `dir`; returns (caption, file name) of each PNG.
pub fn write_all(
    r: &Report,
    found: &Found,
    dir: &Path,
) -> Result<Vec<(String, PathBuf)>, FigureError> {
    let mut out = Vec::new();
    if !r.aggregate.is_empty() {
        let h = 120 + 60 * r.aggregate.len() as u32;
        write_png_and_svg(
            &dir.join("aggregate"),
            (760, h),
            |a| aggregate_panel(a, r),
            |a| aggregate_panel(a, r),
        )?;
        out.push(("Aggregate IQM".to_string(), PathBuf::from("aggregate.png")));
        write_png_and_svg(
            &dir.join("profile"),
            (760, 480),
            |a| profile_panel(a, r),
            |a| profile_panel(a, r),
        )?;
        out.push((
            "Performance profile".to_string(),
            PathBuf::from("profile.png"),
        ));
    }
    // Learning curves from the evaluations logged during training, one figure per task.
    for (task, runs) in super::runs_by_task(found) {
        let mut curves = Vec::new();
        for run in runs {
            let mut c = read_run(&run.path)?;
            c.label = run.method.clone();
            curves.push(c);
        }
        let metric = curve_metric(&curves);
        let points = curves
            .iter()
            .filter_map(|c| c.series.get(&metric))
            .map(Vec::len)
            .max()
            .unwrap_or(0);
        if points < 2 {
            continue;
        }
        let name = format!("curves-{}", task.replace(['/', ' '], "_"));
        let style = CurveStyle {
            subject: Some(task.clone()),
            order: r.methods.clone(),
        };
        plot_runs_styled(
            &curves,
            std::slice::from_ref(&metric),
            &dir.join(&name),
            &style,
        )?;
        let what = if metric == SUBTASKS {
            ", subtasks completed of 4"
        } else {
            ""
        };
        out.push((
            format!(
                "Learning curves, {task}{what} (evaluations during training, on the runs' own seeds)"
            ),
            PathBuf::from(format!("{name}.png")),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    fn curves(metrics: &[&str]) -> RunCurves {
        let series: BTreeMap<String, Vec<(u64, f64)>> = metrics
            .iter()
            .map(|m| (m.to_string(), vec![(0, 0.0), (10, 1.0)]))
            .collect();
        RunCurves {
            run: PathBuf::from("run"),
            label: "m".to_string(),
            seed: 1,
            series,
        }
    }

    #[test]
    fn kitchen_curves_plot_the_subtasks_their_scores_count() {
        let kitchen = [
            curves(&["eval/success_rate"]),
            curves(&["eval/success_rate", SUBTASKS]),
        ];
        assert_eq!(curve_metric(&kitchen), SUBTASKS);
        let maze = [curves(&["eval/success_rate", "train/actor_loss"])];
        assert_eq!(curve_metric(&maze), "eval/success_rate");
    }
}
