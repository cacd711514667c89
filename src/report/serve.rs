//! `report --serve PORT`: the report folder over HTTP on localhost, for browsers that refuse
//! videos or scripts from `file://` pages.

use std::path::{Component, Path, PathBuf};

use anyhow::Context;

/// Serves the files under `root` on 127.0.0.1:`port` until the process is interrupted.
pub fn serve(root: &Path, port: u16) -> anyhow::Result<()> {
    let server = tiny_http::Server::http(("127.0.0.1", port))
        .map_err(|e| anyhow::anyhow!("listening on 127.0.0.1:{port}: {e}"))?;
    eprintln!(
        "serving {} on http://127.0.0.1:{port}/ (Ctrl-C stops)",
        root.display()
    );
    for request in server.incoming_requests() {
        let response = match resolve(root, request.url()) {
            Some(path) => match std::fs::File::open(&path) {
                Ok(file) => {
                    let header = tiny_http::Header::from_bytes("Content-Type", content_type(&path))
                        .expect("invariant: static header");
                    request.respond(tiny_http::Response::from_file(file).with_header(header))
                }
                Err(_) => request
                    .respond(tiny_http::Response::from_string("not found").with_status_code(404)),
            },
            None => {
                request.respond(tiny_http::Response::from_string("bad path").with_status_code(400))
            }
        };
        response.context("answering a request")?;
    }
    Ok(())
}

/// The file a URL names under `root` (`/` is index.html); None for paths that leave it.
fn resolve(root: &Path, url: &str) -> Option<PathBuf> {
    let path = url.split(['?', '#']).next().unwrap_or("/");
    let path = percent_decode(path)?;
    let rel = Path::new(path.trim_start_matches('/'));
    if rel.components().any(|c| !matches!(c, Component::Normal(_))) {
        return None;
    }
    let full = root.join(rel);
    Some(if full.is_dir() {
        full.join("index.html")
    } else {
        full
    })
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("png") => "image/png",
        Some("svg") => "image/svg+xml",
        Some("gif") => "image/gif",
        Some("mp4") => "video/mp4",
        Some("json") => "application/json",
        Some("csv") | Some("md") | Some("toml") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_stay_inside_the_report_folder() {
        let root = Path::new("/r");
        assert_eq!(
            resolve(root, "/figures/a%20b.png?x=1"),
            Some(PathBuf::from("/r/figures/a b.png"))
        );
        assert_eq!(resolve(root, "/../etc/passwd"), None);
        assert_eq!(resolve(root, "/runs/%2e%2e/%2e%2e/x"), None);
        assert_eq!(resolve(root, "/bad%zz"), None);
    }
}
