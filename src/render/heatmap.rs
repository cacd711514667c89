//! The paper's latent-distance figure: the learned distance from every point of a quantised maze
//! grid to a goal, walls masked, one panel per goal.

use std::fs;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plot::ensure_font;
use super::FigureError;
use crate::envs::Cell;
pub use crate::eval::distances::DistanceGrid;

/// One panel of a value map: a regular grid of values (`None` = wall) with an optional marker.
#[derive(Debug, Clone, PartialEq)]
pub struct ValuePanel {
    pub caption: String,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    pub values: Vec<Option<f32>>,
    pub marker: Option<[f64; 2]>,
    /// Colour the largest values brightest (else the smallest, as for distances).
    pub high_is_bright: bool,
}

/// Draws the distance panels side by side into `path` (`.png` or `.svg`), written atomically.
pub fn draw_heatmaps(path: &Path, grids: &[DistanceGrid], title: &str) -> Result<(), FigureError> {
    let panels: Vec<ValuePanel> = grids
        .iter()
        .map(|g| {
            let (lo, hi) = g.range();
            ValuePanel {
                caption: format!(
                    "goal ({:.1}, {:.1}): d in [{lo:.1}, {hi:.1}]",
                    g.goal[0], g.goal[1]
                ),
                xs: g.xs.clone(),
                ys: g.ys.clone(),
                values: g.values.clone(),
                marker: Some(g.goal),
                high_is_bright: false,
            }
        })
        .collect();
    draw_value_maps(path, &panels, title)
}

/// Draws value-map panels side by side into `path` (`.png` or `.svg`), written atomically.
pub fn draw_value_maps(path: &Path, grids: &[ValuePanel], title: &str) -> Result<(), FigureError> {
    ensure_font()?;
    let Some(first) = grids.first() else {
        return Err(FigureError::Usage(format!(
            "{}: nothing to draw",
            path.display()
        )));
    };
    let aspect = first.ys.len() as f64 / first.xs.len().max(1) as f64;
    let panel_w = 360u32;
    let size = (
        (panel_w * grids.len() as u32).max(720),
        (panel_w as f64 * aspect) as u32 + 90,
    );
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(FigureError::io(dir))?;
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => {
            let mut text = String::new();
            {
                let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
                draw(&root, grids, title).map_err(|e| FigureError::draw(path, e))?;
                root.present().map_err(|e| FigureError::draw(path, e))?;
            }
            crate::fsx::write_bytes(path, text.as_bytes())?;
        }
        Some("png") => {
            let bitmap = |tmp: &Path| -> Result<(), FigureError> {
                let root = BitMapBackend::new(tmp, size).into_drawing_area();
                draw(&root, grids, title).map_err(|e| FigureError::draw(path, e))?;
                root.present().map_err(|e| FigureError::draw(path, e))
            };
            crate::fsx::write_file(path, bitmap, FigureError::io(path))?;
        }
        _ => {
            return Err(FigureError::Usage(format!(
                "{}: the figure name must end in .png or .svg",
                path.display()
            )))
        }
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    grids: &[ValuePanel],
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 16)).map_err(e)?;
    for (panel, g) in root.split_evenly((1, grids.len())).iter().zip(grids) {
        let (lo, hi) = g
            .values
            .iter()
            .flatten()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let span = (hi - lo).max(1e-6);
        let dx = g.xs.get(1).map_or(1.0, |x1| x1 - g.xs[0]);
        let x_range = (g.xs[0] - dx / 2.0)..(g.xs[g.xs.len() - 1] + dx / 2.0);
        let y_range = (g.ys[0] - dx / 2.0)..(g.ys[g.ys.len() - 1] + dx / 2.0);
        let mut chart = ChartBuilder::on(panel)
            .caption(&g.caption, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(30)
            .y_label_area_size(36)
            .build_cartesian_2d(x_range, y_range)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x")
            .y_desc("y")
            .x_labels(5)
            .y_labels(5)
            .draw()
            .map_err(e)?;
        let nx = g.xs.len();
        let cells = g.values.iter().enumerate().map(|(k, v)| {
            let (x, y) = (g.xs[k % nx], g.ys[k / nx]);
            let colour = match v {
                // Near = bright: the figure reads as "how close the agent thinks it is".
                Some(d) if g.high_is_bright => {
                    ViridisRGB::get_color_normalized(d - lo, 0.0, span).to_rgba()
                }
                Some(d) => ViridisRGB::get_color_normalized(hi - d, 0.0, span).to_rgba(),
                None => RGBColor(90, 90, 90).to_rgba(),
            };
            Rectangle::new(
                [(x - dx / 2.0, y - dx / 2.0), (x + dx / 2.0, y + dx / 2.0)],
                colour.filled(),
            )
        });
        chart.draw_series(cells).map_err(e)?;
        if let Some(m) = g.marker {
            let m = (m[0], m[1]);
            chart
                .draw_series(std::iter::once(Circle::new(m, 7, RED.stroke_width(3))))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Cross::new(m, 4, RED.stroke_width(2))))
                .map_err(e)?;
        }
    }
    Ok(())
}

/// Where a dataset went: log(1 + rows) per `per_cell`² bin of every maze cell, walls masked.
pub fn coverage_panel(
    maze: &crate::envs::Maze,
    xy: impl Iterator<Item = [f64; 2]>,
    per_cell: usize,
    caption: String,
) -> ValuePanel {
    let (lo, hi) = maze.bounds();
    let step = maze.cell_size() / per_cell.max(1) as f64;
    let axis = |a: f64, b: f64| -> Vec<f64> {
        (0..((b - a) / step).round() as usize)
            .map(|i| a + (i as f64 + 0.5) * step)
            .collect()
    };
    let (xs, ys) = (axis(lo[0], hi[0]), axis(lo[1], hi[1]));
    let mut counts = vec![0u32; xs.len() * ys.len()];
    for p in xy {
        let (ix, iy) = (
            ((p[0] - lo[0]) / step).floor(),
            ((p[1] - lo[1]) / step).floor(),
        );
        if ix >= 0.0 && iy >= 0.0 && (ix as usize) < xs.len() && (iy as usize) < ys.len() {
            counts[iy as usize * xs.len() + ix as usize] += 1;
        }
    }
    let values = counts
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let (x, y) = (xs[k % xs.len()], ys[k / xs.len()]);
            let open = maze
                .cell_at([x, y])
                .is_some_and(|(r, c)| maze.grid.get(r as i64, c as i64) != Cell::Wall);
            open.then(|| (1.0 + c as f32).ln())
        })
        .collect();
    ValuePanel {
        caption,
        xs,
        ys,
        values,
        marker: None,
        high_is_bright: true,
    }
}

/// Parses `x,y;x,y;...`.
pub fn parse_goals(text: &str) -> Result<Vec<[f64; 2]>, String> {
    text.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let v: Vec<&str> = p.split(',').map(str::trim).collect();
            match v.as_slice() {
                [x, y] => Ok([
                    x.parse()
                        .map_err(|_| format!("goal {p:?}: {x:?} is not a number"))?,
                    y.parse()
                        .map_err(|_| format!("goal {p:?}: {y:?} is not a number"))?,
                ]),
                _ => Err(format!("goal {p:?}: expected x,y")),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::parse_goals;

    #[test]
    fn goals_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_goals("1,2; 3.5,-4").unwrap(),
            vec![[1.0, 2.0], [3.5, -4.0]]
        );
        assert!(parse_goals("1;2").unwrap_err().contains("\"1\""));
        assert!(parse_goals("1,a").unwrap_err().contains("\"a\""));
    }
}
