//! The report as a static web page: `index.html` beside the report's figures, with every run's
//! configuration, manifest, evaluation, heatmaps and evaluation videos copied under `runs/`, so
//! the folder opens from disk (no server) and can be moved or published as it is.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{Found, RunResult};

/// Files of a run folder the page links to, when they exist.
const RUN_FILES: [&str; 5] = [
    "config.toml",
    "manifest.json",
    "eval.json",
    "probe.json",
    "metrics.csv",
];
/// Where a run's videos are looked for (`tempdata eval --run R --video R/videos`).
const VIDEO_DIRS: [&str; 2] = ["videos", "video"];

/// Writes `out/index.html` from the report's Markdown and copies each run's artefacts under
/// `out/runs/`. Returns the page's path.
pub fn write_page(
    out: &Path,
    title: &str,
    markdown: &str,
    found: &Found,
) -> anyhow::Result<PathBuf> {
    let mut body = String::new();
    let parser = pulldown_cmark::Parser::new_ext(markdown, pulldown_cmark::Options::ENABLE_TABLES);
    pulldown_cmark::html::push_html(&mut body, parser);

    let mut runs: Vec<&RunResult> = found.runs.iter().collect();
    runs.sort_by(|a, b| (&a.task, &a.method, a.seed).cmp(&(&b.task, &b.method, b.seed)));
    let mut section = String::from("<h2 id=\"runs\">Runs</h2>\n");
    let mut task = None;
    for run in runs {
        if task != Some(&run.task) {
            if task.is_some() {
                section.push_str("</tbody></table>\n");
            }
            task = Some(&run.task);
            let _ = writeln!(
                section,
                "<h3>{}</h3>\n<table class=\"runs\"><thead><tr><th>method</th><th>seed</th><th>score</th><th>updates</th><th>CPU s</th><th>files</th><th>heatmaps and videos</th></tr></thead><tbody>",
                esc(&run.task)
            );
        }
        let rel = Path::new("runs")
            .join(slug(&run.task))
            .join(slug(&run.method))
            .join(format!("seed-{}", run.seed));
        let copied = copy_artefacts(&run.path, &out.join(&rel))
            .with_context(|| format!("copying the files of {}", run.path.display()))?;
        let link = |f: &str| {
            format!(
                "<a href=\"{}\">{}</a>",
                esc(&rel.join(f).display().to_string()),
                esc(f)
            )
        };
        let files: Vec<String> = copied.files.iter().map(|f| link(f)).collect();
        let mut media = String::new();
        for img in &copied.images {
            let _ = write!(media, "<a href=\"{0}\"><img class=\"heatmap\" src=\"{0}\" alt=\"{1}\" loading=\"lazy\"></a>", esc(&rel.join(img).display().to_string()), esc(img));
        }
        for v in &copied.videos {
            let src = esc(&rel.join(v).display().to_string());
            if v.ends_with(".gif") {
                let _ = write!(
                    media,
                    "<img class=\"video\" src=\"{src}\" alt=\"{}\" loading=\"lazy\">",
                    esc(v)
                );
            } else {
                let _ = write!(media, "<figure><video class=\"video\" src=\"{src}\" controls muted loop playsinline preload=\"auto\"></video><figcaption>{}</figcaption></figure>", esc(v));
            }
        }
        let _ = writeln!(
            section,
            "<tr><td>{}</td><td>{}</td><td class=\"num\">{:.1}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td><td class=\"media\">{}</td></tr>",
            esc(&run.method),
            run.seed,
            run.score,
            run.updates,
            run.cpu_s.map_or("-".into(), |s| format!("{s:.0}")),
            files.join(" · "),
            media
        );
    }
    if task.is_some() {
        section.push_str("</tbody></table>\n");
    }
    let page = format!(
        "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<main>\n{body}\n{section}</main>\n<script>{SCRIPT}</script>\n</body>\n</html>\n",
        title = esc(title)
    );
    let path = out.join("index.html");
    crate::fsx::write_bytes(&path, page.as_bytes())?;
    Ok(path)
}

/// What was copied from one run folder, as names relative to its copy.
#[derive(Debug, Default)]
struct Copied {
    files: Vec<String>,
    images: Vec<String>,
    videos: Vec<String>,
}

fn copy_artefacts(run: &Path, to: &Path) -> anyhow::Result<Copied> {
    fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    let mut c = Copied::default();
    let copy = |from: &Path, name: &str| -> anyhow::Result<()> {
        let dest = to.join(name);
        if let Some(parent) = dest.parent() {
            fs::create_dir_all(parent)?;
        }
        fs::copy(from, &dest)
            .with_context(|| format!("copying {} to {}", from.display(), dest.display()))?;
        Ok(())
    };
    for f in RUN_FILES {
        if run.join(f).is_file() {
            copy(&run.join(f), f)?;
            c.files.push(f.to_string());
        }
    }
    for name in sorted_names(run) {
        if name.ends_with(".png") || name.ends_with(".svg") {
            copy(&run.join(&name), &name)?;
            c.images.push(name);
        }
    }
    for dir in VIDEO_DIRS {
        for name in sorted_names(&run.join(dir)) {
            if name.ends_with(".mp4") || name.ends_with(".gif") {
                let rel = format!("{dir}/{name}");
                copy(&run.join(&rel), &rel)?;
                c.videos.push(rel);
            }
        }
    }
    Ok(c)
}

/// File names in `dir`, sorted (none if it is missing).
fn sorted_names(dir: &Path) -> Vec<String> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    names.sort();
    names
}

/// A name usable as one path component.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const STYLE: &str = "body{font:15px/1.5 system-ui,sans-serif;margin:0;color:#222;background:#fafafa}\
main{max-width:1100px;margin:0 auto;padding:1em 2em;background:#fff}\
table{border-collapse:collapse;margin:0.8em 0}th,td{border:1px solid #ddd;padding:0.25em 0.6em;vertical-align:top}\
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}\
img{max-width:100%}img.heatmap{max-height:180px;margin:2px}\
figure{display:inline-block;margin:2px}figcaption{font-size:11px;color:#666}\
video.video,img.video{width:200px;background:#000}video[data-ready]{outline:2px solid #4a4}\
code{background:#f4f4f4;padding:0 0.2em}";

/// Marks each video once it can play through (a green outline), so a reader sees which loaded.
const SCRIPT: &str = "document.querySelectorAll('video').forEach(function(v){\
function mark(){if(v.readyState>=4){v.dataset.ready='1';}}\
v.addEventListener('canplaythrough',mark);mark();});";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_escaped_and_made_safe_for_paths() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
        assert_eq!(slug("pointmaze medium/x"), "pointmaze_medium_x");
    }
}
