//! Learning curves from run folders: success rate and losses over updates, mean and min–max band
//! over the seeds of each configuration, as PNG and SVG.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::FigureError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::run::RunDir;

/// Where a TrueType font is looked for (plotters needs one to lay out text); Debian's
/// `fonts-dejavu-core` provides the first. `TEMPDATA_FONT` overrides.
const FONT_CANDIDATES: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// The font figures are lettered with: `TEMPDATA_FONT`, else the first candidate present.
pub fn find_font() -> Result<PathBuf, String> {
    let candidates: Vec<PathBuf> = std::env::var_os("TEMPDATA_FONT")
        .map(PathBuf::from)
        .into_iter()
        .chain(FONT_CANDIDATES.iter().map(PathBuf::from))
        .collect();
    candidates.iter().find(|p| p.exists()).cloned().ok_or_else(|| {
        format!(
            "no TrueType font found for figure text (looked at {}); install fonts-dejavu-core (`make deps`) or set TEMPDATA_FONT",
            candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// Registers a sans-serif font with plotters once per process.
pub fn ensure_font() -> Result<(), FigureError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let path = &find_font()?;
        let bytes: &'static [u8] = Box::leak(
            fs::read(path)
                .map_err(|e| format!("{}: {e}", path.display()))?
                .into_boxed_slice(),
        );
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{}: not a usable TrueType font", path.display()))?;
        Ok(())
    })
    .clone()
    .map_err(FigureError::Font)
}

/// The logged series of one run: metric name → (step, value) in step order.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCurves {
    pub run: PathBuf,
    /// The configuration apart from its seed (`tempdata pointmaze-umaze`): runs with equal labels
    /// are seeds of one curve.
    pub label: String,
    pub seed: u64,
    pub series: BTreeMap<String, Vec<(u64, f64)>>,
}

/// Reads a run folder's config and metrics.jsonl.
pub fn read_run(path: &Path) -> Result<RunCurves, FigureError> {
    let run = RunDir(path.to_path_buf());
    let cfg = run.read_config().map_err(|e| FigureError::BadInput {
        path: path.to_path_buf(),
        what: format!("not a run folder: {e}"),
    })?;
    let jsonl = run.jsonl();
    let text = fs::read_to_string(&jsonl).map_err(FigureError::io(&jsonl))?;
    let bad = |line: usize, what: &str| FigureError::BadInput {
        path: jsonl.clone(),
        what: format!("line {line}: {what}"),
    };
    let mut series: BTreeMap<String, Vec<(u64, f64)>> = BTreeMap::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| bad(i + 1, &format!("not JSON ({e})")))?;
        let step = v["step"].as_u64().ok_or_else(|| bad(i + 1, "no step"))?;
        for (k, x) in v.as_object().into_iter().flatten() {
            if matches!(k.as_str(), "step" | "phase" | "wall_s") {
                continue;
            }
            if let Some(x) = x.as_f64().filter(|x| x.is_finite()) {
                series.entry(k.clone()).or_default().push((step, x));
            }
        }
    }
    let label = format!("{} {}", cfg.agent.name(), cfg.env);
    Ok(RunCurves {
        run: path.to_path_buf(),
        label,
        seed: cfg.seed,
        series,
    })
}

/// One plotted line: the mean over seeds at each step, with the min and max.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub label: String,
    pub seeds: usize,
    /// (step, mean, min, max)
    pub points: Vec<(u64, f64, f64, f64)>,
}

/// Groups runs by label and aggregates `metric` over each group's seeds at the steps they share
/// (a step logged by only some seeds is left out, so a band never mixes different seed counts).
pub fn bands(runs: &[RunCurves], metric: &str) -> Vec<Band> {
    let mut groups: BTreeMap<&str, Vec<&RunCurves>> = BTreeMap::new();
    for r in runs {
        groups.entry(r.label.as_str()).or_default().push(r);
    }
    groups
        .into_iter()
        .filter_map(|(label, members)| {
            let per_run: Vec<BTreeMap<u64, f64>> = members
                .iter()
                .map(|r| {
                    r.series
                        .get(metric)
                        .map(|s| s.iter().copied().collect())
                        .unwrap_or_default()
                })
                .collect();
            let first = per_run.first()?;
            let points: Vec<(u64, f64, f64, f64)> = first
                .keys()
                .filter_map(|step| {
                    let vals: Vec<f64> = per_run
                        .iter()
                        .map(|m| m.get(step).copied())
                        .collect::<Option<_>>()?;
                    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    Some((*step, mean, lo, hi))
                })
                .collect();
            (!points.is_empty()).then(|| Band {
                label: label.to_string(),
                seeds: members.len(),
                points,
            })
        })
        .collect()
}

/// The metrics worth a panel: the evaluation scores first (the subtasks completed, where logged,
/// and the success rate), then every loss, in name order.
pub fn default_metrics(runs: &[RunCurves]) -> Vec<String> {
    let mut names: Vec<String> = runs.iter().flat_map(|r| r.series.keys().cloned()).collect();
    names.sort();
    names.dedup();
    let mut out: Vec<String> = names
        .iter()
        .filter(|n| matches!(n.as_str(), "eval/success_rate" | "eval/mean_subtasks"))
        .cloned()
        .collect();
    out.extend(names.into_iter().filter(|n| n.ends_with("loss")));
    out
}

/// The colour of the `i`-th series of a figure: Okabe and Ito's eight colours, told apart with
/// every common colour-vision deficiency and all readable on white (their yellow last), then
/// plotters' palette.
pub fn series_colour(i: usize) -> RGBAColor {
    const OKABE_ITO: [(u8, u8, u8); 8] = [
        (0, 114, 178),   // blue
        (213, 94, 0),    // vermillion
        (0, 158, 115),   // bluish green
        (204, 121, 167), // reddish purple
        (230, 159, 0),   // orange
        (86, 180, 233),  // sky blue
        (0, 0, 0),       // black
        (240, 228, 66),  // yellow
    ];
    match OKABE_ITO.get(i) {
        Some(&(r, g, b)) => RGBColor(r, g, b).to_rgba(),
        None => Palette99::pick(i).to_rgba(),
    }
}

/// How a figure of learning curves names and colours its lines.
#[derive(Debug, Clone, Default)]
pub struct CurveStyle {
    /// What the curves are of (a task), put in front of the figure's title.
    pub subject: Option<String>,
    /// Labels in colour order, so that a method has one colour across a report's figures;
    /// labels not listed follow in name order.
    pub order: Vec<String>,
}

/// Writes one figure with a panel per metric to `stem.png` and `stem.svg`. Returns the paths.
pub fn plot_runs(
    runs: &[RunCurves],
    metrics: &[String],
    stem: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    plot_runs_styled(runs, metrics, stem, &CurveStyle::default())
}

/// [`plot_runs`] with the figure's subject and colour order given.
pub fn plot_runs_styled(
    runs: &[RunCurves],
    metrics: &[String],
    stem: &Path,
    style: &CurveStyle,
) -> Result<Vec<PathBuf>, FigureError> {
    if metrics.is_empty() {
        return Err(FigureError::Usage(
            "nothing to plot: the runs logged none of the requested metrics".into(),
        ));
    }
    let cols = metrics.len().min(3);
    let rows = metrics.len().div_ceil(cols);
    // Wide enough for the figure's title over a single panel.
    let heading = figure_title(style, runs.len());
    let size = (
        (420 * cols as u32).max(720).max(title_width(&heading.0)),
        320 * rows as u32 + TITLE_BAND_PX,
    );
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(FigureError::io(dir))?;
    }
    write_png_and_svg(
        stem,
        size,
        |root| draw_panels(root, runs, metrics, (rows, cols), style, &heading),
        |root| draw_panels(root, runs, metrics, (rows, cols), style, &heading),
    )
}

/// The title's font size, and the height of the band the title and its note take at the top.
const TITLE_PX: u32 = 20;
const TITLE_BAND_PX: u32 = 56;

/// A figure's title (what the curves are of) and the note under it (what the lines mean).
fn figure_title(style: &CurveStyle, runs: usize) -> (String, String) {
    let title = match &style.subject {
        Some(subject) => format!("{subject}: learning curves"),
        None => "Learning curves".to_string(),
    };
    (
        title,
        format!("{runs} runs; line = mean over seeds, band = min-max"),
    )
}

/// A width in pixels that holds `title` at [`TITLE_PX`] with a margin: DejaVu Sans averages
/// under 0.6 em a character, so 0.65 em errs wide.
fn title_width(title: &str) -> u32 {
    (title.chars().count() as f64 * 0.65 * TITLE_PX as f64).ceil() as u32 + 40
}

/// Draws one figure into `stem.png` and `stem.svg` (each written whole, then renamed): `draw`
/// and `draw_svg` are the same drawing for the two backends. Returns the paths.
pub fn write_png_and_svg(
    stem: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, FigureError> {
    ensure_font()?;
    let png = stem.with_extension("png");
    let bitmap = |tmp: &Path| -> Result<(), FigureError> {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        draw(&root).map_err(|e| FigureError::draw(&png, e))?;
        root.present().map_err(|e| FigureError::draw(&png, e))
    };
    crate::fsx::write_file(&png, bitmap, FigureError::io(&png))?;
    let svg = stem.with_extension("svg");
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw_svg(&root).map_err(|e| FigureError::draw(&svg, e))?;
        root.present().map_err(|e| FigureError::draw(&svg, e))?;
    }
    crate::fsx::write_bytes(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

/// The runs' labels in colour order: those of `order` first, as given, then the others by name.
fn colour_order<'a>(runs: &'a [RunCurves], order: &'a [String]) -> Vec<&'a str> {
    let mut rest: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
    rest.sort();
    rest.dedup();
    let mut labels: Vec<&str> = order
        .iter()
        .map(String::as_str)
        .filter(|l| rest.contains(l))
        .collect();
    labels.extend(rest.into_iter().filter(|l| !order.iter().any(|o| o == l)));
    labels
}

/// An update count as a tick label: whole thousands as "150k", so that six-digit budgets stay
/// short; anything else as it is.
fn update_label(update: &u64) -> String {
    match update {
        0 => "0".to_string(),
        u if u % 1000 == 0 => format!("{}k", u / 1000),
        u => u.to_string(),
    }
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    runs: &[RunCurves],
    metrics: &[String],
    (rows, cols): (usize, usize),
    style: &CurveStyle,
    (title, note): &(String, String),
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let labels = colour_order(runs, &style.order);
    // Two centred lines, the explanation under the subject, so that neither is wider than the
    // figure (`plot_runs_styled` sizes it for the title).
    let (width, _) = root.dim_in_pixel();
    let centre = |size: u32| {
        TextStyle::from(("sans-serif", size).into_font()).pos(Pos::new(HPos::Center, VPos::Top))
    };
    root.draw(&Text::new(
        title.as_str(),
        (width as i32 / 2, 6),
        centre(TITLE_PX),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        note.as_str(),
        (width as i32 / 2, 32),
        centre(14),
    ))
    .map_err(e)?;
    let (_, root) = root.split_vertically(TITLE_BAND_PX);
    for (panel, metric) in root.split_evenly((rows, cols)).iter().zip(metrics) {
        let mut bands = bands(runs, metric);
        bands.sort_by_key(|b| labels.iter().position(|l| *l == b.label));
        let (mut x_max, mut y_lo, mut y_hi) = (1u64, f64::INFINITY, f64::NEG_INFINITY);
        for b in &bands {
            for &(s, _, lo, hi) in &b.points {
                x_max = x_max.max(s);
                y_lo = y_lo.min(lo);
                y_hi = y_hi.max(hi);
            }
        }
        match metric.as_str() {
            "eval/success_rate" => (y_lo, y_hi) = (0.0, 1.0),
            "eval/mean_subtasks" => (y_lo, y_hi) = (0.0, 4.0),
            _ => {}
        }
        if !y_lo.is_finite() {
            (y_lo, y_hi) = (0.0, 1.0);
        }
        let pad = ((y_hi - y_lo) * 0.05).max(1e-6);
        let mut chart = ChartBuilder::on(panel)
            .caption(metric, ("sans-serif", 16))
            .margin(8)
            // Room for the last update label, which centres on the axis' right end.
            .margin_right(28)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0u64..x_max, (y_lo - pad)..(y_hi + pad))
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("update")
            .light_line_style(TRANSPARENT)
            .y_desc(metric.rsplit('/').next().unwrap_or(metric))
            .x_labels(5)
            .x_label_formatter(&update_label)
            .y_labels(5)
            .draw()
            .map_err(e)?;
        for b in &bands {
            let colour = series_colour(labels.iter().position(|l| *l == b.label).unwrap_or(0));
            let mut outline: Vec<(u64, f64)> = b.points.iter().map(|p| (p.0, p.3)).collect();
            outline.extend(b.points.iter().rev().map(|p| (p.0, p.2)));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    colour.mix(0.2).filled(),
                )))
                .map_err(e)?;
            chart
                .draw_series(LineSeries::new(
                    b.points.iter().map(|p| (p.0, p.1)),
                    colour.stroke_width(2),
                ))
                .map_err(e)?
                .label(format!("{} (n={})", b.label, b.seeds))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            // Markers too: an evaluation logged once is a point, not a line.
            chart
                .draw_series(
                    b.points
                        .iter()
                        .map(|p| Circle::new((p.0, p.1), 3, colour.filled())),
                )
                .map_err(e)?;
        }
        if !bands.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(e)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(label: &str, seed: u64, pts: &[(u64, f64)]) -> RunCurves {
        let mut series = BTreeMap::new();
        series.insert("eval/success_rate".to_string(), pts.to_vec());
        RunCurves {
            run: PathBuf::from(format!("r{seed}")),
            label: label.into(),
            seed,
            series,
        }
    }

    /// A report gives its method order, so a method keeps its colour across the figures.
    #[test]
    fn colours_follow_the_given_order_then_names() {
        let runs = [
            run("gcbc", 0, &[]),
            run("tempdata", 0, &[]),
            run("hiql", 0, &[]),
            run("gcbc", 1, &[]),
        ];
        let order = [
            "tempdata".to_string(),
            "absent".to_string(),
            "gcbc".to_string(),
        ];
        assert_eq!(colour_order(&runs, &order), ["tempdata", "gcbc", "hiql"]);
        assert_eq!(colour_order(&runs, &[]), ["gcbc", "hiql", "tempdata"]);
        let first: Vec<RGBAColor> = (0..8).map(series_colour).collect();
        for (i, c) in first.iter().enumerate() {
            assert!(!first[..i].contains(c), "colour {i} repeats");
        }
    }

    #[test]
    fn bands_average_seeds_at_shared_steps_only() {
        let runs = [
            run("a", 0, &[(0, 0.0), (10, 0.5), (20, 1.0)]),
            run("a", 1, &[(0, 0.2), (10, 0.7)]),
            run("b", 0, &[(0, 0.1)]),
        ];
        let b = bands(&runs, "eval/success_rate");
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].label, "a");
        assert_eq!(b[0].seeds, 2);
        assert_eq!(b[0].points.len(), 2, "step 20 has one seed only");
        let (s, mean, lo, hi) = b[0].points[1];
        assert_eq!(s, 10);
        assert!((mean - 0.6).abs() < 1e-12 && (lo - 0.5).abs() < 1e-12 && (hi - 0.7).abs() < 1e-12);
        assert_eq!(b[1].points, vec![(0, 0.1, 0.1, 0.1)]);
    }

    #[test]
    fn update_labels_count_whole_thousands() {
        let labels: Vec<String> = [0, 50_000, 150_000, 2_500, 1_000_000]
            .iter()
            .map(update_label)
            .collect();
        assert_eq!(labels, ["0", "50k", "150k", "2500", "1000k"]);
    }

    /// Reads a PNG the figure code wrote: width, height and a test for dark ink at (x, y).
    fn inked_png(path: &Path) -> (usize, usize, impl Fn(usize, usize) -> bool) {
        let decoder = png::Decoder::new(std::io::BufReader::new(fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let (w, h) = (info.width as usize, info.height as usize);
        let channels = info.color_type.samples();
        (w, h, move |x: usize, y: usize| {
            let at = (y * w + x) * channels;
            buf[at..at + 3].iter().any(|&v| v < 128)
        })
    }

    /// The axis' last label sits under its right end; it once ran off the figure ("15000" of
    /// a 150000-update run).
    #[test]
    fn the_last_update_label_stays_inside_the_figure() {
        let dir = tempfile::tempdir().unwrap();
        let runs = [run("gcbc", 0, &[(25_000, 0.1), (150_000, 0.5)])];
        let metric = ["eval/success_rate".to_string()];
        plot_runs(&runs, &metric, &dir.path().join("c")).unwrap();
        let (w, h, dark) = inked_png(&dir.path().join("c.png"));
        let edge: Vec<(usize, usize)> = (w - 6..w)
            .flat_map(|x| (0..h).map(move |y| (x, y)))
            .filter(|&(x, y)| dark(x, y))
            .collect();
        assert!(
            edge.is_empty(),
            "ink within 6 px of the right edge at {:?}",
            &edge[..edge.len().min(5)]
        );
    }

    /// A long task name widens the figure instead of running its title off both edges.
    #[test]
    fn a_long_title_stays_inside_the_figure() {
        let dir = tempfile::tempdir().unwrap();
        let runs = [run("gcbc", 0, &[(0, 0.0), (10, 0.5)])];
        let style = CurveStyle {
            subject: Some("antmaze-medium-diverse-with-a-name-longer-than-a-panel".into()),
            order: vec![],
        };
        let metric = ["eval/success_rate".to_string()];
        plot_runs_styled(&runs, &metric, &dir.path().join("c"), &style).unwrap();
        let (w, _, dark) = inked_png(&dir.path().join("c.png"));
        assert!(w > 720, "the figure was not widened for its title ({w} px)");
        let band = 0..TITLE_BAND_PX as usize;
        let inked: Vec<usize> = (0..w)
            .filter(|&x| band.clone().any(|y| dark(x, y)))
            .collect();
        let (first, last) = (inked[0], *inked.last().unwrap());
        assert!(
            first >= 8 && last + 8 < w,
            "the title reaches the figure's edge: ink from x = {first} to {last} of {w}"
        );
    }
}
