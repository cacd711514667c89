//! The report as a static web page: `index.html` beside the report's figures, with every run's
//! configuration, manifest, evaluation, heatmaps and evaluation videos copied under `runs/` (or
//! linked where they are, when they lie in the report's folder; copies then go to `copies/`), so
//! the folder opens from disk (no server) and can be moved or published as it is.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use super::{url_path, Found, ReportError, RunResult};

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
/// `out/runs/` (or `out/copies/`, [`copy_root`]). Returns the page's path.
pub fn write_page(
    out: &Path,
    title: &str,
    markdown: &str,
    found: &Found,
) -> Result<PathBuf, ReportError> {
    let body = markdown_html(markdown);

    let mut runs: Vec<&RunResult> = found.runs.iter().collect();
    runs.sort_by(|a, b| (&a.task, &a.method, a.seed).cmp(&(&b.task, &b.method, b.seed)));
    let mut section = String::from("<h2 id=\"runs\">Runs</h2>\n");
    let mut task = None;
    // Distinct names can share a slug (`a/b`, `a_b`): each run gets a folder of its own.
    let mut used = std::collections::BTreeSet::new();
    let copies = copy_root(out, found);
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
        // A run already under `out` (a suite's records beside its report) is linked where it
        // is; any other run is copied to a folder of its own under the copy root.
        let rel = match relative_inside(&run.path, out) {
            Some(rel) => rel,
            None => {
                let base = Path::new(copies)
                    .join(slug(&run.task))
                    .join(slug(&run.method));
                let mut rel = base.join(format!("seed-{}", run.seed));
                for i in 2.. {
                    if used.insert(rel.clone()) {
                        break;
                    }
                    rel = base.join(format!("seed-{}-{i}", run.seed));
                }
                rel
            }
        };
        let copied = copy_artefacts(&run.path, out, &rel)?;
        let link = |f: &str| format!("<a href=\"{}\">{}</a>", url_path(&rel.join(f)), esc(f));
        let files: Vec<String> = copied.files.iter().map(|f| link(f)).collect();
        let mut media = String::new();
        for img in &copied.images {
            let _ = write!(media, "<a href=\"{0}\"><img class=\"heatmap\" src=\"{0}\" alt=\"{1}\" loading=\"lazy\"></a>", url_path(&rel.join(img)), esc(img));
        }
        for v in &copied.videos {
            let src = url_path(&rel.join(v));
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

/// The folder under `out` that copies of runs from elsewhere go to: `runs/`, unless some of the
/// report's runs already live under `out` (a suite's records in `out/runs/`, with a cell read
/// from another suite's records): then `copies/`, so that no copy lands among the records.
fn copy_root(out: &Path, found: &Found) -> &'static str {
    if found
        .runs
        .iter()
        .any(|r| relative_inside(&r.path, out).is_some())
    {
        "copies"
    } else {
        "runs"
    }
}

/// `run`'s path relative to `out` when it lies inside it, both resolved first.
fn relative_inside(run: &Path, out: &Path) -> Option<PathBuf> {
    let (run, out) = (fs::canonicalize(run).ok()?, fs::canonicalize(out).ok()?);
    let rel = run.strip_prefix(&out).ok()?;
    (!rel.as_os_str().is_empty()).then(|| rel.to_path_buf())
}

/// What was copied from one run folder, as names relative to its copy.
#[derive(Debug, Default)]
struct Copied {
    files: Vec<String>,
    images: Vec<String>,
    videos: Vec<String>,
}

/// Copies the page's files of `run` to `out/rel`, and marks the copy as one
/// ([`super::COPY_MARKER`]) so that no later report counts it as a run. Symbolic links are
/// never followed: one in a stranger's run folder could name any file of the reader's (skipped,
/// and said so), one in the output folder would have the copy written elsewhere (refused).
fn copy_artefacts(run: &Path, out: &Path, rel: &Path) -> Result<Copied, ReportError> {
    let to = out.join(rel);
    // With `--out` above the runs a run can be its own copy: nothing to copy, or to mark.
    let itself = fs::canonicalize(run)
        .ok()
        .is_some_and(|r| fs::canonicalize(&to).is_ok_and(|t| t == r));
    if !itself {
        // A run folder of someone's own at the copy's place (an unfinished run, or another run
        // whose names clean to the same folder) is never written over.
        if to.join("config.toml").exists() && !to.join(super::COPY_MARKER).exists() {
            return Err(ReportError::BadInput(format!(
                "the page's copy of {} would overwrite the run folder {}: give --out a folder outside the runs",
                run.display(),
                to.display()
            )));
        }
        no_link_below(out, &rel.join(super::COPY_MARKER))?;
        fs::create_dir_all(&to).map_err(ReportError::io(&to))?;
        crate::fsx::write_bytes(
            &to.join(super::COPY_MARKER),
            b"A copy of a run folder for the report's index.html; not a run.\n",
        )?;
    }
    let mut c = Copied::default();
    let copy = |name: &str| -> Result<(), ReportError> {
        if itself {
            return Ok(());
        }
        let (from, dest) = (run.join(name), to.join(name));
        no_link_below(out, &rel.join(name))?;
        if let Some(parent) = dest.parent() {
            fs::create_dir_all(parent).map_err(ReportError::io(parent))?;
        }
        // Through a temporary beside it, never following a link planted in the run folder.
        let err = |source| ReportError::Copy {
            from: from.clone(),
            to: dest.clone(),
            source,
        };
        crate::fsx::write_file(
            &dest,
            |tmp| crate::fsx::copy_plain(&from, tmp).map(drop).map_err(err),
            err,
        )?;
        Ok(())
    };
    for f in RUN_FILES {
        if let Entry::File = entry(&run.join(f)) {
            copy(f)?;
            c.files.push(f.to_string());
        }
    }
    for name in file_names(run) {
        // PNG only: an SVG from a stranger's folder can carry script that runs when it is
        // opened from the page.
        if name.ends_with(".png") {
            copy(&name)?;
            c.images.push(name);
        }
    }
    for dir in VIDEO_DIRS {
        if let Entry::Folder = entry(&run.join(dir)) {
            for name in file_names(&run.join(dir)) {
                if name.ends_with(".mp4") || name.ends_with(".gif") {
                    let rel = format!("{dir}/{name}");
                    copy(&rel)?;
                    c.videos.push(rel);
                }
            }
        }
    }
    Ok(c)
}

/// Refuses to write `out/rel` when a part of it below `out` is a symbolic link.
fn no_link_below(out: &Path, rel: &Path) -> Result<(), ReportError> {
    let mut below = out.to_path_buf();
    for part in rel.components() {
        below.push(part);
        if fs::symlink_metadata(&below).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err(ReportError::BadInput(format!(
                "{}: a symbolic link in the report's folder; not writing through it",
                below.display()
            )));
        }
    }
    Ok(())
}

/// What a path is, without following a link.
enum Entry {
    File,
    Folder,
    /// Missing, or something else (a device, a socket).
    Other,
}

/// What `path` is; a symbolic link is reported on stderr and counts as [`Entry::Other`].
fn entry(path: &Path) -> Entry {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            eprintln!(
                "{}: a symbolic link, not copied into the report",
                path.display()
            );
            Entry::Other
        }
        Ok(m) if m.is_file() => Entry::File,
        Ok(m) if m.is_dir() => Entry::Folder,
        _ => Entry::Other,
    }
}

/// Names of the regular files in `dir`, sorted (none if it is missing); links are skipped and
/// reported by [`entry`].
fn file_names(dir: &Path) -> Vec<String> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter(|e| matches!(entry(&e.path()), Entry::File))
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    names.sort();
    names
}

/// The report's Markdown as HTML in which nothing can run: raw HTML in it becomes text (the
/// names it holds come from run folders, possibly a stranger's), and a link or image whose
/// target has a scheme other than http(s) (`javascript:`, `data:`) points nowhere.
fn markdown_html(markdown: &str) -> String {
    use pulldown_cmark::{Event, Tag};
    let events = pulldown_cmark::Parser::new_ext(markdown, pulldown_cmark::Options::ENABLE_TABLES)
        .map(|event| match event {
            Event::Html(s) | Event::InlineHtml(s) => Event::Text(s),
            Event::Start(Tag::Link {
                link_type,
                dest_url,
                title,
                id,
            }) => Event::Start(Tag::Link {
                link_type,
                dest_url: safe_url(dest_url),
                title,
                id,
            }),
            Event::Start(Tag::Image {
                link_type,
                dest_url,
                title,
                id,
            }) => Event::Start(Tag::Image {
                link_type,
                dest_url: safe_url(dest_url),
                title,
                id,
            }),
            e => e,
        });
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, events);
    body
}

/// `url` if a page may link to it: http(s), or no scheme (a file beside the page); `#` if not.
fn safe_url(url: pulldown_cmark::CowStr<'_>) -> pulldown_cmark::CowStr<'_> {
    // Browsers drop tabs, newlines and leading controls before they read the scheme
    // (`java\tscript:`), so those go before the scheme is read here too.
    let s: String = url
        .chars()
        .filter(|c| !c.is_ascii_whitespace() && !c.is_ascii_control())
        .collect::<String>()
        .to_ascii_lowercase();
    let allowed = match s.find([':', '/', '?', '#']) {
        Some(i) if s[i..].starts_with(':') => matches!(&s[..i], "http" | "https"),
        _ => true,
    };
    if allowed {
        url
    } else {
        "#".into()
    }
}

/// A name usable as one path component: never empty, `.` or `..`, nor hidden.
fn slug(s: &str) -> String {
    let s: String = s
        .chars()
        .enumerate()
        .map(|(i, c)| {
            if c.is_ascii_alphanumeric() || "-_".contains(c) || (c == '.' && i > 0) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "_".into()
    } else {
        s
    }
}

/// `s` as HTML text or a double- or single-quoted attribute value: every string this file
/// puts into the page goes through here (the Markdown part is escaped by pulldown-cmark).
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

const STYLE: &str =
    "body{font:15px/1.5 system-ui,sans-serif;margin:0;color:#222;background:#fafafa}\
main{max-width:1100px;margin:0 auto;padding:1em 2em;background:#fff}\
table{border-collapse:collapse;margin:0.8em 0;display:block;max-width:100%;overflow-x:auto}\
th,td{border:1px solid #ddd;padding:0.25em 0.6em;vertical-align:top;white-space:nowrap}\
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}\
img{max-width:100%}img.heatmap{max-height:180px;margin:2px}\
figure{display:inline-block;margin:2px}figcaption{font-size:11px;color:#666}\
video.video,img.video{width:200px;background:#000}video[data-ready]{outline:2px solid #4a4}\
code{background:#f4f4f4;padding:0 0.2em}li{overflow-wrap:anywhere}\
@media (max-width:640px){body{font-size:14px}main{padding:0.5em 0.8em}th,td{padding:0.2em 0.4em}}";

/// Marks each video once it can play through (a green outline), so a reader sees which loaded.
const SCRIPT: &str = "document.querySelectorAll('video').forEach(function(v){\
function mark(){if(v.readyState>=4){v.dataset.ready='1';}}\
v.addEventListener('canplaythrough',mark);mark();});";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_escaped_and_made_safe_for_paths() {
        assert_eq!(
            esc("a<b & \"c\" 'd'>"),
            "a&lt;b &amp; &quot;c&quot; &#39;d&#39;&gt;"
        );
        assert_eq!(slug("pointmaze medium/x"), "pointmaze_medium_x");
        assert_eq!(slug("gciql/v1.2"), "gciql_v1.2");
        for up in ["..", ".", "", "../.."] {
            assert!(!slug(up).starts_with('.') && !slug(up).is_empty(), "{up}");
        }
    }

    /// Markdown from a stranger's names: raw HTML is shown as text, and links and images lead
    /// only to http(s) or to files beside the page.
    #[test]
    fn markdown_can_hold_no_script() {
        let md = "# <script>alert(1)</script>\n\n<div onclick=\"x()\">block</div>\n\n\
                  a <img src=x onerror=alert(1)> b\n\n\
                  [j](javascript:alert(1)) [J](JaVa%09ScRiPt:x) [t](<java\tscript:alert(1)>) \
                  [e](&#106;avascript:alert(1)) <javascript:alert(1)> [v](vbscript:x) \
                  ![d](data:image/svg+xml,<svg/onload=alert(1)>) \
                  [ok](https://example.org/a) ![fig](profile.png) [rel](runs/a:b.csv)\n";
        let html = markdown_html(md);
        let lower = html.to_ascii_lowercase();
        assert!(
            !lower.contains("<script") && !lower.contains("<img src=x"),
            "{html}"
        );
        assert!(!lower.contains("<div"), "{html}");
        assert!(
            html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
            "{html}"
        );
        for bad in ["javascript:", "java%09script", "vbscript:", "data:"] {
            assert!(!lower.contains(&format!("=\"{bad}")), "{bad}: {html}");
        }
        assert!(!lower.contains("href=\"java"), "{html}");
        assert!(html.contains("href=\"https://example.org/a\""), "{html}");
        assert!(html.contains("src=\"profile.png\""), "{html}");
        assert!(html.contains("href=\"runs/a:b.csv\""), "{html}");
    }

    #[test]
    fn only_http_and_relative_targets_are_kept() {
        for ok in [
            "https://x/y",
            "HTTP://x",
            "figures/a.png",
            "a.png#top",
            "./x:y",
            "?q=a:b",
            "",
        ] {
            assert_eq!(&*safe_url(ok.into()), ok);
        }
        for bad in [
            "javascript:x",
            " JavaScript:x",
            "java\tscript:x",
            "\u{1}javascript:x",
            "data:,x",
            "file:///etc/passwd",
            "vbscript:x",
        ] {
            assert_eq!(&*safe_url(bad.into()), "#", "{bad:?}");
        }
    }
}
